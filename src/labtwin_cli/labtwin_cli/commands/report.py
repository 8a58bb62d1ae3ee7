"""`labtwin report RUN [--certificate] [--spec SPEC.yaml]`: report.md of a finished run
again (from its results.yaml, scenario.yaml and bag), and with --certificate (implied by
--spec) its calibration certificate, RUN/certificate.html and RUN/certificate.pdf
(docs/certificates.md). A `labtwin calibrate` output has no bag of its own: only its
certificate is written. Exit 0, or 2 with one line for bad input."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from labtwin_cli.options import add_spec_argument

NAME = "report"
HELP = "(re)write a run's report.md and, with --certificate, its calibration certificate"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """RUN, --certificate, --spec SPEC."""
    parser.add_argument("run", metavar="RUN", help="run directory with a results.yaml")
    parser.add_argument("--certificate", action="store_true",
                        help="also write RUN/certificate.html and RUN/certificate.pdf")
    add_spec_argument(parser, "implies --certificate (default: the scenario's grade's data "
                              "sheet)")


def main(args: argparse.Namespace) -> int:
    from labtwin import results_schema
    from labtwin.params import ParameterError, load_scenario, load_yaml
    from labtwin_cli import certificate_files, report

    run = Path(args.run)
    try:
        doc = load_yaml(run / results_schema.RESULTS_FILE, "results file")
        scenario = run / "scenario.yaml"
        if (run / "bag").is_dir() and scenario.is_file():
            name = Path(doc.get("run", {}).get("scenario") or scenario).name
            print(f"report: {report.write(run, doc, name, load_scenario(scenario))}")
        if args.certificate or args.spec:
            html, pdf = certificate_files.write(run, args.spec)
            print(f"certificate: {html}, {pdf}")
    except ParameterError as exc:
        print(f"labtwin report: {exc}", file=sys.stderr)
        return 2
    return 0
