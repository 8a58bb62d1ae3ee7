"""Imports a node needs only when its run ends, done in a thread while it starts.

A calibration's results need scipy (the Student t quantile of every sigma, the linear
program of the clock-drift envelope: labtwin.estimation, labtwin.streams). Imported where
they are used, they took 0.3 s of the executor at the end of every run here, 2-3 s on a
loaded 2-core host, long enough to miss the runner's heartbeat lease (supervise.Liveness)
while the node was doing its job. Imported at module level they would add that time to
every node's start before it can join the graph. In a thread at start-up they overlap with
the wait for the graph (discovery, the table, the first samples). No rclpy here.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Sequence

REPORT_MODULES = ("scipy.special", "scipy.optimize")  # results.yaml's heavy imports


def in_background(modules: Sequence[str] = REPORT_MODULES) -> threading.Thread:
    """Start importing `modules` in a thread; the thread (not a daemon: an interpreter that
    exits waits for an import under way instead of freezing it half done)."""

    def load() -> None:
        for name in modules:
            importlib.import_module(name)

    thread = threading.Thread(target=load, name="preload", daemon=False)
    thread.start()
    return thread
