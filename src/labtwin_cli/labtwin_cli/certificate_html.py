"""The certificate as one self-contained HTML page: inline CSS, figures as data: URIs, no
script and no network. Every value a reader (or a test) checks has an id or data-*
attributes with the SI number beside the text in display units (docs/certificates.md)."""

from __future__ import annotations

import base64
import math
from html import escape

from labtwin_cli.certificate import DISPLAY, Certificate, K, Row

NOT_STATED = "not stated"
STYLE = """
body { font-family: DejaVu Sans, Arial, sans-serif; font-size: 10pt; margin: 1.5em; }
h1 { font-size: 16pt; margin-bottom: 0; } h2 { font-size: 12pt; margin-top: 1.4em; }
table { border-collapse: collapse; margin: 0.4em 0; }
td, th { border: 1px solid #999; padding: 2px 6px; text-align: left; }
td.num { text-align: right; font-family: DejaVu Sans Mono, monospace; }
.pass { color: #15711f; } .fail { color: #b00020; font-weight: bold; }
.conditional { color: #a35a00; } .hash { font-family: monospace; font-size: 8pt; }
img { max-width: 100%; page-break-inside: avoid; }
@page { size: A4; margin: 15mm; }
"""


def rounded(value: float, uncertainty: float) -> tuple[str, str]:
    """(value, U) as a certificate writes them: U to two significant digits, the value to
    the same decimal place (GUM 7.2.6); with U = 0 the value to six digits."""
    if not uncertainty or not math.isfinite(uncertainty):
        return f"{value:.6g}", f"{uncertainty:.2g}"
    decimals = 1 - math.floor(math.log10(abs(uncertainty)))
    if decimals <= 0:
        return f"{round(value, decimals):.0f}", f"{round(uncertainty, decimals):.0f}"
    return f"{value:.{decimals}f}", f"{uncertainty:.{decimals}f}"


def _cell(text: object, id_: str = "", cls: str = "") -> str:
    attrs = (f' id="{escape(id_)}"' if id_ else "") + (f' class="{cls}"' if cls else "")
    return f"<td{attrs}>{escape(str(text))}</td>"


def _pairs(items: list[tuple[str, object, str]]) -> str:
    """A two-column table: (label, value, id) per row."""
    rows = "".join(f"<tr><th>{escape(label)}</th>{_cell(value, id_)}</tr>"
                   for label, value, id_ in items)
    return f"<table>{rows}</table>"


def _estimate_row(row: Row) -> str:
    factor, unit = DISPLAY[row.term]
    value, u = rounded(row.value * factor, row.expanded * factor)
    limit = "-" if row.limit is None else f"{row.limit * factor:.6g}"
    attrs = (f'class="estimate" data-term="{row.term}" data-component="{row.component}" '
             f'data-value="{row.value!r}" data-u="{row.expanded!r}" '
             f'data-verdict="{row.verdict}"')
    return (f"<tr {attrs}><td>{row.term}</td><td>{row.component}</td>"
            f'<td class="num value">{value}</td><td class="num u">{u}</td><td>{unit}</td>'
            f'<td class="num limit">{limit}</td>'
            f'<td class="verdict {row.verdict}">{row.verdict}</td></tr>')


def _identity(cert: Certificate) -> list[str]:
    doc, run = cert.doc, cert.doc["run"]
    uut, lab = doc.get("uut", {}), doc.get("lab", {})
    return ["<h2>Unit under test</h2>", _pairs([
                ("Model", uut.get("model") or NOT_STATED, "uut-model"),
                ("Serial number", uut.get("serial") or NOT_STATED, "uut-serial")]),
            "<h2>Laboratory</h2>", _pairs([
                ("Motion simulator", lab.get("table", NOT_STATED), "lab-table"),
                ("Controller", lab.get("controller", NOT_STATED), "lab-controller"),
                ("Latitude (surveyed)", f"{lab['latitude_deg']} deg" if lab else NOT_STATED,
                 "site-latitude"),
                ("Local gravity (surveyed)", f"{lab['gravity']} m/s^2" if lab else NOT_STATED,
                 "site-gravity"),
                ("Date of calibration (UTC)", run.get("date", NOT_STATED), "run-date"),
                ("Duration", f"{run.get('duration_s', 0.0):.1f} s", "run-duration"),
                ("Run status", run.get("status"), "run-status")])]


def _environment(doc: dict) -> list[str]:
    env = doc.get("environment")
    if not env:
        return ["<h2>Environment</h2>", "<p>No disturbance channels recorded.</p>"]
    return ["<h2>Environment</h2>", _pairs([
        ("Peak angular rate at the UUT", f"{env['peak_angular_rate_dph']:.3g} deg/h",
         "env-rate"),
        ("Peak acceleration at the UUT", f"{env['peak_acceleration_mg']:.3g} mg",
         "env-acceleration")])]


def _method(cert: Certificate) -> list[str]:
    poses = cert.doc.get("poses", [])
    rows = "".join(f"<tr><td>{escape(p['label'])}</td><td>{p['kind']}</td>"
                   f'<td class="num">{p["samples"]}</td>'
                   f'<td class="num">{p["duration_s"]:.3f}</td></tr>' for p in poses)
    total = sum(p["duration_s"] for p in poses)
    return ["<h2>Method</h2>", _pairs([
                ("Schedule", cert.doc["run"].get("schedule"), "schedule"),
                ("Schedule SHA-256", cert.schedule_sha256, "schedule-sha256"),
                ("Windows", f"{len(poses)} poses, {sum(p['samples'] for p in poses)} "
                 f"samples, {total:.1f} s averaged", "windows")]),
            "<table><tr><th>pose</th><th>kind</th><th>samples</th><th>window (s)</th></tr>"
            f"{rows}</table>"]


def _results(cert: Certificate) -> list[str]:
    header = ("<tr><th>term</th><th>component</th><th>estimate</th><th>U (k = 2)</th>"
              "<th>unit</th><th>limit</th><th>verdict</th></tr>")
    terms = "".join(f'<tr class="term" data-term="{t}" data-verdict="{v}"><td>{t}</td>'
                    f'<td class="verdict {v}">{v}</td></tr>' for t, v in cert.verdicts.items())
    return ["<h2>Results</h2>",
            f"<p>Expanded uncertainty U = k &middot; sigma with k = {K:g} (about 95 % "
            "coverage). Verdict per component (ILAC-G8 guarded acceptance, guard band U): "
            "pass when |estimate| + U &le; limit, fail when |estimate| &minus; U &gt; limit, "
            "else conditional.</p>",
            _pairs([("Spec", cert.spec_source, "spec-source"),
                    ("Overall verdict", cert.overall, "overall")]),
            f"<table>{header}{''.join(_estimate_row(r) for r in cert.rows)}</table>",
            "<table><tr><th>term</th><th>verdict</th></tr>" + terms + "</table>"]


def _traceability(cert: Certificate) -> list[str]:
    files = "".join(f'<tr><td>{escape(path)}</td><td class="hash">{digest}</td></tr>'
                    for path, digest in cert.bag_files)
    return ["<h2>Software and data</h2>", _pairs([
                ("Software", cert.software, "software"),
                ("results.yaml SHA-256", cert.results_sha256, "results-sha256"),
                ("Bag SHA-256 (of its manifest)", cert.bag_sha256, "bag-sha256")]),
            f"<table><tr><th>bag file</th><th>SHA-256</th></tr>{files}</table>"]


def build(cert: Certificate, figures: list[tuple[str, bytes]]) -> str:
    """The certificate page (UTF-8 text)."""
    images = "".join(
        f'<figure><img alt="{escape(title)}" src="data:image/png;base64,'
        f'{base64.b64encode(png).decode()}"><figcaption>{escape(title)}</figcaption></figure>'
        for title, png in figures)
    body = ["<h1>Calibration certificate</h1>",
            f"<p>Inertial measurement unit, calibrated on a three-axis motion simulator "
            f"(run {escape(cert.run_dir.name)}).</p>", *_identity(cert),
            *_environment(cert.doc), *_method(cert), *_results(cert), *_traceability(cert),
            "<h2>Figures</h2>", images]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>Calibration certificate</title>"
            f"<style>{STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
