"""Command-line options that several `labtwin` commands share, declared once. Light on
purpose: the parser is built before any command's own (lazy) imports."""

from __future__ import annotations

import argparse


def add_spec_argument(parser: argparse.ArgumentParser, writes: str) -> None:
    """The one `--spec SPEC` option of `labtwin run`, `calibrate` and `report`
    (labtwin_cli.spec reads the file)."""
    parser.add_argument("--spec", metavar="SPEC",
                        help=f"spec YAML file, a limit per term (docs/certificates.md): {writes}")
