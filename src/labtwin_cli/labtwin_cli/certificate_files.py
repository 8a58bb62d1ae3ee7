"""RUN/certificate.html and RUN/certificate.pdf (docs/certificates.md): what
`labtwin report --certificate`, and `labtwin run` / `labtwin calibrate` given `--spec`, write."""

from __future__ import annotations

from pathlib import Path

from labtwin_cli import certificate, certificate_html, certificate_pdf
from labtwin_cli.certificate_figures import figure_pngs

HTML_FILE, PDF_FILE = "certificate.html", "certificate.pdf"


def write(run_dir: Path, spec_path: str | Path | None = None,
          scenario: Path | None = None) -> tuple[Path, Path]:
    """The certificate of a run directory with a results.yaml, against `spec_path` (else
    the grade's data sheet), for `scenario` (default certificate.scenario_of); SpecError /
    ParameterError in one line for bad input."""
    cert = certificate.gather(run_dir, spec_path, scenario)
    figures = figure_pngs(cert)
    html = run_dir / HTML_FILE
    html.write_text(certificate_html.build(cert, figures), encoding="utf-8")
    return html, certificate_pdf.write(cert, figures, run_dir / PDF_FILE)
