"""The lines a node prints to its log for the runner (labtwin_cli.supervise) and the benches:
formatted and parsed here, one home for both ends, so a change to a line changes its reader.

PROGRESS (calibration_node, each phase change): step, steps, sim_time (s on the streams'
clock since the first joint state), phase, label. RESOURCES (every node, last line before
its exit; labtwin.ros_common.run_node): CPU, peak RSS, scheduling policy and exit code."""

from __future__ import annotations

import re

_PROGRESS = re.compile(r"PROGRESS step=(\d+) steps=(\d+) sim_time=([\d.]+) phase=(\w+) "
                       r"label=(.*)")
_FINISHED = re.compile(r"^RESOURCES .* exit=0\s*$", re.MULTILINE)


def progress_line(step: int, steps: int, sim_time: float, phase: str, label: str) -> str:
    return f"PROGRESS step={step} steps={steps} sim_time={sim_time:.3f} phase={phase} label={label}"


def parse_progress(line: str) -> dict | None:
    """A PROGRESS line's fields ({step, steps, sim_time, phase, label}), or None."""
    match = _PROGRESS.search(line)
    if match is None:
        return None
    step, steps, sim_time, phase, label = match.groups()
    return {"step": int(step), "steps": int(steps), "sim_time": float(sim_time),
            "phase": phase, "label": label}


def resources_line(cpu_user_s: float, cpu_sys_s: float, peak_rss_mb: float, sched: str,
                   code: int) -> str:
    return (f"RESOURCES cpu_user_s={cpu_user_s:.3f} cpu_sys_s={cpu_sys_s:.3f} "
            f"peak_rss_mb={peak_rss_mb:.1f} sched={sched} exit={code}")


def resources_fields(text: str) -> dict[str, str] | None:
    """The `k=v` fields of the first RESOURCES line in `text` (strings: `sched` is a
    name), or None when there is none."""
    for line in text.splitlines():
        if line.startswith("RESOURCES "):
            return dict(f.split("=", 1) for f in line.split()[1:] if "=" in f)
    return None


def finished_cleanly(text: str) -> bool:
    """`text` (a log's tail) holds a `RESOURCES ... exit=0` line: the node's work is done."""
    return _FINISHED.search(text) is not None
