"""The history of a unit (docs/certificates.md): several calibrations of one serial, twin or
real lab, each term over time with its uncertainty, the repeatability (standard deviation
between calibrations) beside the mean in-run sigma, and a flag where a term moved between
consecutive calibrations by more than its combined expanded uncertainty
U_c = k * sqrt(sigma_1^2 + sigma_2^2), k = 2."""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from html import escape
from pathlib import Path

import numpy as np

from labtwin import results_schema
from labtwin.params import ParameterError, load_yaml
from labtwin_cli.certificate import DISPLAY, K, estimate_rows
from labtwin_cli.certificate_html import STYLE


class HistoryError(ParameterError):
    """Runs that cannot make one history (none, unreadable, or of several serials)."""


@dataclass(frozen=True)
class Calibration:
    """One run's results: where, when, which unit, and (term, component) -> (value, sigma)."""

    run_dir: Path
    date: str
    serial: str
    values: dict[tuple[str, str], tuple[float, float]]


@dataclass(frozen=True)
class TermHistory:
    """One component over the calibrations (SI), its statistics and its flagged moves."""

    term: str
    component: str
    values: list[float]
    sigmas: list[float]
    mean: float
    repeatability: float  # standard deviation between calibrations (ddof 1; 0 for one)
    mean_sigma: float  # mean in-run 1-sigma
    moved: list[int]  # i: calibration i moved from i - 1 by more than U_c


def run_date(run_dir: Path, doc: dict) -> str:
    """results `run.date`; for runs older than it, status.yaml's time, else the file's."""
    date = doc.get("run", {}).get("date")
    if date:
        return str(date)
    status = run_dir / "status.yaml"
    if status.is_file():
        time = (load_yaml(status, "status file") or {}).get("time")
        if time:
            return str(time)
    mtime = (run_dir / results_schema.RESULTS_FILE).stat().st_mtime
    return datetime.fromtimestamp(mtime, UTC).isoformat(timespec="seconds")


def load(run_dir: Path) -> Calibration:
    doc = load_yaml(run_dir / results_schema.RESULTS_FILE, "results file")
    if not isinstance(doc, dict) or "sigma" not in doc:
        raise HistoryError(f"{run_dir}: results.yaml has no estimates with sigma")
    values = {(r.term, r.component): (r.value, r.expanded / K) for r in estimate_rows(doc, {})}
    return Calibration(run_dir, run_date(run_dir, doc), doc.get("uut", {}).get("serial", ""),
                       values)


def select(calibrations: list[Calibration], serial: str | None) -> list[Calibration]:
    """The calibrations of one serial, oldest first: `serial`, else the only one there is."""
    serials = sorted({c.serial for c in calibrations})
    if serial is None and len(serials) > 1:
        raise HistoryError("the runs are of several serials (" +
                           ", ".join(repr(s) for s in serials) +
                           "): pick one with --serial")
    chosen = [c for c in calibrations if serial is None or c.serial == serial]
    if not chosen:
        raise HistoryError(f"no run of serial {serial!r}; the runs have " +
                           ", ".join(repr(s) for s in serials))
    return sorted(chosen, key=lambda c: (c.date, str(c.run_dir)))


def moved(values: list[float], sigmas: list[float]) -> list[int]:
    """i where |x_i - x_(i-1)| > k sqrt(sigma_(i-1)^2 + sigma_i^2), k = 2."""
    return [i for i in range(1, len(values))
            if abs(values[i] - values[i - 1]) > K * math.hypot(sigmas[i - 1], sigmas[i])]


def histories(calibrations: list[Calibration]) -> list[TermHistory]:
    """Every component all the calibrations have, in the certificate's order."""
    keys = [k for k in calibrations[0].values if all(k in c.values for c in calibrations)]
    out = []
    for term, component in keys:
        values = [c.values[(term, component)][0] for c in calibrations]
        sigmas = [c.values[(term, component)][1] for c in calibrations]
        spread = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
        out.append(TermHistory(term, component, values, sigmas, float(np.mean(values)),
                               spread, float(np.mean(sigmas)), moved(values, sigmas)))
    return out


def table(calibrations: list[Calibration], rows: list[TermHistory]) -> list[list[str]]:
    """The history table, header first: per component its values +- U in display units,
    mean, repeatability, mean in-run sigma and where it moved."""
    out = [["term", "unit", *(f"#{i}" for i in range(len(calibrations))), "mean",
            "repeatability", "mean in-run sigma", "moved at"]]
    for row in rows:
        factor, unit = DISPLAY[row.term]
        out.append([f"{row.term} {row.component}", unit,
                    *(f"{v * factor:.4g} +- {K * s * factor:.2g}"
                      for v, s in zip(row.values, row.sigmas)),
                    f"{row.mean * factor:.4g}", f"{row.repeatability * factor:.3g}",
                    f"{row.mean_sigma * factor:.3g}",
                    ", ".join(f"#{i}" for i in row.moved) or "-"])
    return out


def _intro(calibrations: list[Calibration]) -> tuple[str, str, list[list[str]]]:
    serial = calibrations[0].serial or "not stated"
    note = (f"{len(calibrations)} calibrations; U = {K:g} sigma; 'moved' marks a change from "
            f"the calibration before by more than U_c = {K:g} sqrt(s1^2 + s2^2).")
    runs = [["#", "date (UTC)", "run"],
            *([str(i), c.date, str(c.run_dir)] for i, c in enumerate(calibrations))]
    return f"History of serial {serial}", note, runs


def markdown(calibrations: list[Calibration], rows: list[TermHistory], figure: str) -> str:
    """history.md: the runs, the table and the figure."""
    title, note, runs = _intro(calibrations)

    def md(cells: list[list[str]]) -> list[str]:
        return ["| " + " | ".join(cells[0]) + " |", "|---" * len(cells[0]) + "|",
                *("| " + " | ".join(r) + " |" for r in cells[1:])]

    return "\n".join([f"# {title}", "", note, "", *md(runs), "", *md(table(calibrations, rows)),
                      "", f"![history]({figure})", ""])


def html(calibrations: list[Calibration], rows: list[TermHistory], png: bytes) -> str:
    """history.html: the same, self-contained (the figure as a data: URI)."""
    title, note, runs = _intro(calibrations)

    def tab(cells: list[list[str]]) -> str:
        head = "".join(f"<th>{escape(c)}</th>" for c in cells[0])
        body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in r) + "</tr>"
                       for r in cells[1:])
        return f"<table><tr>{head}</tr>{body}</table>"

    image = base64.b64encode(png).decode()
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>"
            f"{escape(title)}</title><style>{STYLE}</style></head><body><h1>{escape(title)}"
            f"</h1><p>{escape(note)}</p>{tab(runs)}<h2>Terms</h2>"
            f"{tab(table(calibrations, rows))}<h2>Figure</h2><img alt=\"history\" "
            f"src=\"data:image/png;base64,{image}\"></body></html>\n")


def plot(calibrations: list[Calibration], rows: list[TermHistory], path: Path) -> Path:
    """history.png: per term its components over the calibrations with U (k = 2) bars, a
    moved value circled."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    terms = list(dict.fromkeys(r.term for r in rows))
    fig = Figure(figsize=(11, 2.4 * len(terms)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(len(terms), 1, sharex=True))
    x = np.arange(len(calibrations))
    for ax, term in zip(axes, terms):
        factor, unit = DISPLAY[term]
        for row in (r for r in rows if r.term == term):
            y, u = np.array(row.values) * factor, K * np.array(row.sigmas) * factor
            ax.errorbar(x, y, yerr=u, capsize=2, marker="o", ms=3, lw=0.8,
                        label=row.component)
            ax.scatter(x[row.moved], y[row.moved], s=90, facecolors="none",
                       edgecolors="tab:red", zorder=3)
        ax.set_ylabel(f"{term}\n({unit})", fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(ncols=6, fontsize=7, loc="upper right")
    axes[-1].set_xticks(x, [c.date[:19] for c in calibrations], rotation=30, fontsize=7,
                        ha="right")
    fig.suptitle(f"Calibration history of serial {calibrations[0].serial or 'not stated'} "
                 f"(bars: U, k = {K:g}; circled: moved by more than U_c)")
    fig.savefig(path, dpi=90)
    return path
