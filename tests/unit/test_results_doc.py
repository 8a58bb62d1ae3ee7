"""results.yaml's keys are documented once (labtwin.results_schema.KEYS): docs/results.md is
generated from them, and a document the offline calibration writes has no key they miss."""

from __future__ import annotations

from pathlib import Path

from bag_inputs import params, write_bag

from calibration_node import offline
from labtwin import results_schema
from labtwin_cli import results_doc

PAGE = Path(__file__).parents[2] / "docs" / "results.md"


def test_the_page_is_the_schema():
    assert PAGE.read_text() == results_doc.render(), "stale: run `make docs`"


def test_an_offline_document_has_only_documented_keys(tmp_path):
    write_bag(tmp_path / "bag")
    doc, warnings, _ = offline.calibrate_bag(tmp_path / "bag", params())
    assert warnings == [] and "run" in doc and "truth" in doc
    assert results_schema.undocumented(doc) == []


def test_an_undocumented_key_is_found():
    """The positive control of the check above."""
    assert results_schema.undocumented({"gyro": {}, "run": {"status": "ok", "speed": 1},
                                        "extra": 0}) == ["extra", "run.speed"]


def test_lost_samples_is_missing_plus_repeats_plus_late():
    """Two holes of one and three samples, one repeat, two out of order: 4 + 1 + 2."""
    assert results_schema.lost_samples(missing=1 + 3, repeats=1, late=2) == 7
