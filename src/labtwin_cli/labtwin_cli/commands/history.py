"""`labtwin history DIR... [--serial S] [--out DIR]`: the history of a unit over several
calibrations (results.yaml of `labtwin run` or `labtwin calibrate` directories):
OUT/history.md, history.html, history.png and history.yaml (labtwin_cli.history;
docs/certificates.md). Runs of several serials are refused unless --serial picks one.
Exit 0, or 2 with one line for bad input."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

NAME = "history"
HELP = "a unit's calibrations over time: repeatability, in-run sigma, terms that moved"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """DIR..., --serial, --out."""
    parser.add_argument("runs", nargs="+", metavar="DIR", help="run directories (results.yaml)")
    parser.add_argument("--serial", help="the UUT serial to follow (uut.serial)")
    parser.add_argument("--out", metavar="DIR", help="output directory (default "
                        "runs/history-<serial>-<time>)")


def main(args: argparse.Namespace) -> int:
    from labtwin.params import ParameterError, dump_yaml
    from labtwin_cli import history

    try:
        calibrations = history.select([history.load(Path(d)) for d in args.runs], args.serial)
    except ParameterError as exc:
        print(f"labtwin history: {exc}", file=sys.stderr)
        return 2
    rows = history.histories(calibrations)
    serial = calibrations[0].serial
    out = Path(args.out or Path("runs") / f"history-{serial or 'unknown'}-"
               f"{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    png = history.plot(calibrations, rows, out / "history.png")
    (out / "history.md").write_text(history.markdown(calibrations, rows, png.name))
    (out / "history.html").write_text(history.html(calibrations, rows, png.read_bytes()))
    dump_yaml({"serial": serial, "runs": [str(c.run_dir) for c in calibrations],
               "dates": [c.date for c in calibrations],
               "terms": [{"term": r.term, "component": r.component, "mean": r.mean,
                          "repeatability": r.repeatability, "mean_sigma": r.mean_sigma,
                          "moved": r.moved} for r in rows]}, out / "history.yaml")
    flagged = [f"{r.term} {r.component}" for r in rows if r.moved]
    print(f"history: {out / 'history.md'} ({len(calibrations)} calibrations of serial "
          f"{serial or 'not stated'}; moved by more than U_c: {', '.join(flagged) or 'none'})")
    return 0
