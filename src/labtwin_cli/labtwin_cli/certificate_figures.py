"""The certificate's figures as PNG bytes (embedded in its HTML and PDF): every component's
|estimate| with its U (k = 2) against its limit, the residuals per pose (the report's), and
the run's own figures where the run directory has them (report.md's)."""

from __future__ import annotations

import io

import numpy as np

from labtwin_cli import report
from labtwin_cli.certificate import Certificate
from labtwin_cli.spec import CONDITIONAL, FAIL, PASS

RUN_FIGURES = (("True UUT motion", "uut_motion.png"), ("Lab environment", "environment.png"),
               ("Allan deviation, gyro", "allan_gyro.png"),
               ("Allan deviation, accelerometer", "allan_accel.png"))
RATIO_AXIS = 3.0  # the figure's x range in limits
COLOURS = {PASS: "tab:green", CONDITIONAL: "tab:orange", FAIL: "tab:red"}


def conformity_png(cert: Certificate) -> bytes | None:
    """(|estimate| +- U) / limit per component with a limit; 1 = the limit."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = [r for r in cert.rows if r.limit]
    if not rows:
        return None
    fig = Figure(figsize=(10, 0.8 + 0.22 * len(rows)), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    y = np.arange(len(rows))[::-1]
    ratio = np.array([abs(r.value) / r.limit for r in rows])
    half = np.array([r.expanded / r.limit for r in rows])
    shown = np.minimum(ratio, RATIO_AXIS)  # far beyond the limit: drawn at the axis' end
    ax.errorbar(shown, y, xerr=np.where(ratio > RATIO_AXIS, 0.0, half), fmt="none",
                ecolor="0.4", capsize=2)
    ax.scatter(shown, y, c=[COLOURS.get(r.verdict, "0.3") for r in rows], zorder=3, s=18,
               marker="o")
    ax.axvline(1.0, color="tab:red", lw=1)
    ax.set_yticks(y, [f"{r.term} {r.component}" for r in rows], fontsize=7)
    ax.set_xlabel(f"|estimate| / limit (bars: expanded uncertainty U, k = 2; beyond "
                  f"{RATIO_AXIS:g} drawn at {RATIO_AXIS:g})")
    ax.set_xlim(0, RATIO_AXIS * 1.05)
    ax.grid(True, axis="x", alpha=0.3)
    fig.suptitle("Estimates against the spec")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def residuals_png(cert: Certificate) -> bytes | None:
    buf = io.BytesIO()
    if report.plot_residuals(cert.doc, buf) is None:  # type: ignore[arg-type]
        return None
    return buf.getvalue()


def figure_pngs(cert: Certificate) -> list[tuple[str, bytes]]:
    """(title, PNG) of every figure the certificate shows, in order."""
    made = [("Estimates against the spec", conformity_png(cert)),
            ("Least-squares residual per pose", residuals_png(cert))]
    found = [(title, (cert.run_dir / name).read_bytes()) for title, name in RUN_FIGURES
             if (cert.run_dir / name).is_file()]
    return [(title, png) for title, png in [*made, *found] if png]
