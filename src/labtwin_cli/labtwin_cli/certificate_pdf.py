"""The certificate as a PDF (matplotlib's PdfPages: no browser, no system library): the
HTML page's statements as monospaced text pages (A4), then one page per figure."""

from __future__ import annotations

import io
from pathlib import Path

from labtwin_cli.certificate import DISPLAY, Certificate, K
from labtwin_cli.certificate_html import NOT_STATED, rounded

A4_IN = (8.27, 11.69)
LINES_PER_PAGE = 70


def text_lines(cert: Certificate) -> list[str]:
    """The statements of the certificate, one line each."""
    doc, run = cert.doc, cert.doc["run"]
    uut, lab, poses = doc.get("uut", {}), doc.get("lab", {}), doc.get("poses", [])
    lines = ["CALIBRATION CERTIFICATE", "",
             f"UUT model: {uut.get('model') or NOT_STATED}   "
             f"serial: {uut.get('serial') or NOT_STATED}",
             f"Motion simulator: {lab.get('table', NOT_STATED)}   "
             f"controller: {lab.get('controller', NOT_STATED)}",
             f"Site: latitude {lab.get('latitude_deg')} deg, gravity {lab.get('gravity')} m/s^2",
             f"Date (UTC): {run.get('date', NOT_STATED)}   duration: "
             f"{run.get('duration_s', 0.0):.1f} s   status: {run.get('status')}"]
    env = doc.get("environment")
    lines.append(f"Environment: peak {env['peak_angular_rate_dph']:.3g} deg/h, "
                 f"{env['peak_acceleration_mg']:.3g} mg" if env else
                 "Environment: no disturbance channels recorded")
    lines += ["", f"Method: schedule {run.get('schedule')}",
              f"  schedule SHA-256 {cert.schedule_sha256}",
              f"  {len(poses)} poses, {sum(p['samples'] for p in poses)} samples, "
              f"{sum(p['duration_s'] for p in poses):.1f} s averaged"]
    lines += [f"    {p['label']:<24} {p['kind']:<7} {p['samples']:>8} samples "
              f"{p['duration_s']:9.3f} s" for p in poses]
    lines += ["", f"Results: U = k sigma, k = {K:g}; spec: {cert.spec_source}",
              f"Overall verdict: {cert.overall}", "",
              f"  {'term':<20} {'comp':<4} {'estimate':>13} {'U':>10} {'unit':<8} "
              f"{'limit':>10}  verdict"]
    for row in cert.rows:
        factor, unit = DISPLAY[row.term]
        value, u = rounded(row.value * factor, row.expanded * factor)
        limit = "-" if row.limit is None else f"{row.limit * factor:.6g}"
        lines.append(f"  {row.term:<20} {row.component:<4} {value:>13} {u:>10} {unit:<8} "
                     f"{limit:>10}  {row.verdict}")
    lines += ["", *(f"  {t:<20} {v}" for t, v in cert.verdicts.items()), "",
              f"Software: {cert.software}", f"results.yaml SHA-256: {cert.results_sha256}",
              f"Bag SHA-256 (of its manifest): {cert.bag_sha256}",
              *(f"  {digest}  {path}" for path, digest in cert.bag_files)]
    return lines


def write(cert: Certificate, figures: list[tuple[str, bytes]], path: Path) -> Path:
    """certificate.pdf: text pages, then the figures."""
    import matplotlib.image
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

    lines = text_lines(cert)
    with PdfPages(path, metadata={"Title": "Calibration certificate",
                                  "Creator": cert.software}) as pdf:
        for start in range(0, len(lines), LINES_PER_PAGE):
            fig = Figure(figsize=A4_IN)
            fig.text(0.06, 0.96, "\n".join(lines[start:start + LINES_PER_PAGE]),
                     family="monospace", fontsize=6.5, va="top")
            pdf.savefig(fig)
        for title, png in figures:
            fig = Figure(figsize=A4_IN)
            ax = fig.add_axes((0.05, 0.05, 0.9, 0.85))
            ax.imshow(matplotlib.image.imread(io.BytesIO(png), format="png"))
            ax.set_axis_off()
            fig.suptitle(title)
            pdf.savefig(fig)
    return path
