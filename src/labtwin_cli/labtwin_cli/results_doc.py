"""docs/results.md, generated from labtwin.results_schema.KEYS (every results.yaml key
documented once; tests/unit/test_results_doc.py checks the page against it).

    make docs    (python -m labtwin_cli.results_doc > docs/results.md)
"""

from __future__ import annotations

import sys

from labtwin.results_schema import KEYS

INTRO = """# results.yaml

What a calibration writes (`labtwin run`: RUN/results.yaml; `labtwin calibrate`: OUT/results.yaml).
This page is generated from `labtwin/results_schema.py` (`make docs`): the keys are defined
there once."""

CONVENTION = """Convention (eq (7)/(8), errors on the true side):
`measured = bias + (I + S + M) @ true`, S = diag(scale_factor), M = misalignment
(`M[i][j]` couples true axis j into measured axis i).

`status.yaml` beside it, and how a run ends: [runs.md](runs.md). The windows behind `poses` and
`run`: [schedules.md](schedules.md), [streams.md](streams.md)."""


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render() -> str:
    """The whole page."""
    rows = [f"| {', '.join(f'`{k.strip()}`' for k in names.split(','))} | {_cell(text)} |"
            for names, text in KEYS]
    return "\n".join([INTRO, "", "| key | content |", "| --- | --- |", *rows, "",
                      CONVENTION, ""])


if __name__ == "__main__":
    sys.stdout.write(render())
