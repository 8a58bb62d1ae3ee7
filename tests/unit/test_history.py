"""labtwin_cli.history's rules with hand numbers: the move flag (U_c = 2 sqrt(s1^2 + s2^2)),
the repeatability and mean in-run sigma, and the refusal of mixed serials."""

from __future__ import annotations

from pathlib import Path

import pytest

from labtwin_cli import history


def test_a_move_beyond_the_combined_expanded_uncertainty_is_flagged():
    # 0 -> 1: |1.0| vs 2 sqrt(0.3^2 + 0.4^2) = 1.0: not flagged (not more than U_c)
    # 1 -> 2: |1.1| vs 2 sqrt(0.4^2 + 0.3^2) = 1.0: flagged; 2 -> 3: |0.5| vs 1.0: not
    assert history.moved([0.0, 1.0, 2.1, 1.6], [0.3, 0.4, 0.3, 0.4]) == [2]
    assert history.moved([5.0], [1.0]) == []


def calibration(serial: str, date: str, value: float, sigma: float) -> history.Calibration:
    return history.Calibration(Path(f"/runs/{date}"), date, serial,
                               {("gyro.bias", "x"): (value, sigma)})


def test_statistics_of_a_term_over_calibrations_oldest_first():
    runs = [calibration("A1", "2026-03-01", 3.0, 0.5), calibration("A1", "2026-01-01", 1.0, 0.1),
            calibration("A1", "2026-02-01", 2.0, 0.3)]
    chosen = history.select(runs, None)
    assert [c.date for c in chosen] == ["2026-01-01", "2026-02-01", "2026-03-01"]
    (row,) = history.histories(chosen)
    assert row.values == [1.0, 2.0, 3.0] and row.mean == 2.0
    assert row.repeatability == pytest.approx(1.0)  # sqrt(((-1)^2 + 0 + 1^2) / 2)
    assert row.mean_sigma == pytest.approx(0.3)  # (0.1 + 0.3 + 0.5) / 3
    assert row.moved == [1]  # 1.0 > 2 sqrt(0.01 + 0.09) = 0.632; then 1.0 < 1.166


def test_mixed_serials_are_refused_unless_one_is_picked():
    runs = [calibration("A1", "2026-01-01", 1.0, 0.1), calibration("B7", "2026-01-02", 1.0, 0.1)]
    with pytest.raises(history.HistoryError, match="several serials.*'A1', 'B7'.*--serial"):
        history.select(runs, None)
    assert [c.serial for c in history.select(runs, "B7")] == ["B7"]
    with pytest.raises(history.HistoryError, match="no run of serial 'C3'"):
        history.select(runs, "C3")
