"""labtwin.log_lines: what the nodes print is what the runner and the benches read."""

from __future__ import annotations

from labtwin import log_lines


def test_a_progress_line_as_the_calibration_node_prints_it_is_read_back():
    line = log_lines.progress_line(3, 12, 41.25, "window", "+y rate")
    assert line == "PROGRESS step=3 steps=12 sim_time=41.250 phase=window label=+y rate"
    assert log_lines.parse_progress("[calibration_node] " + line) == {
        "step": 3, "steps": 12, "sim_time": 41.25, "phase": "window", "label": "+y rate"}
    assert log_lines.parse_progress("[INFO] PROGRESS of nothing") is None


def test_the_resources_line_is_read_back_and_only_exit_0_is_finished():
    line = log_lines.resources_line(1.23456, 0.5, 88.04, "batch", 0)
    assert line == ("RESOURCES cpu_user_s=1.235 cpu_sys_s=0.500 peak_rss_mb=88.0 sched=batch "
                    "exit=0")
    assert log_lines.resources_fields("x\n" + line + "\n") == {
        "cpu_user_s": "1.235", "cpu_sys_s": "0.500", "peak_rss_mb": "88.0", "sched": "batch",
        "exit": "0"}
    assert log_lines.resources_fields("no such line") is None
    assert log_lines.finished_cleanly("log\n" + line + "\n")
    assert not log_lines.finished_cleanly(log_lines.resources_line(1, 0, 1, "other", 1))
    assert not log_lines.finished_cleanly("RESOURCES exit=0 was said in passing: not a line")
