"""`labtwin study montecarlo` (issue 7): runs spread by dask.distributed through the graph."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from harness import DATA
from labtwin_cli.cli import main
from labtwin_cli.montecarlo import LAB_ERRORS, draw_lab_errors


def test_lab_errors_are_a_function_of_the_seed_within_their_bounds():
    assert draw_lab_errors(3) == draw_lab_errors(3) != draw_lab_errors(4)
    for seed in range(50):
        for name, value in draw_lab_errors(seed).items():
            bound = LAB_ERRORS[name][1]
            assert np.all(np.abs(value) <= bound), (name, value)


@pytest.mark.graph
def test_the_statistics_do_not_depend_on_the_number_of_workers(tmp_path, capsys):
    """Seeds 0 and 1 side by side on two workers, then seed 1 again alone on one worker
    (--first-seed 1): a run's numbers are its seed's however many workers there are and
    whatever runs beside it, and the statistics are those of the runs in seed order (hand
    formulas for two runs and for one)."""
    two, one = tmp_path / "w2", tmp_path / "w1"
    scenario = str(DATA / "tiny_tactical.yaml")
    assert main(["study", "montecarlo", scenario, "--runs", "2", "--workers", "2",
                 "--out", str(two)]) == 0
    assert main(["study", "montecarlo", scenario, "--runs", "1", "--first-seed", "1",
                 "--workers", "1", "--out", str(one)]) == 0
    docs = []
    for out in (two, one):
        docs.append(yaml.safe_load((out / "montecarlo.yaml").read_text()))
        assert (out / "montecarlo.png").read_bytes()[:4] == b"\x89PNG"
        assert "max 95% of abs(error)" in (out / "report.md").read_text()
        run_report = (out / "run_0000" / "report.md").read_text()  # a graded sensor's run
        for figure in ("allan_gyro.png", "allan_accel.png"):  # has its Allan deviation
            assert f"({figure})" in run_report and (out / "run_0000" / figure).is_file()
    errors = [yaml.safe_load((two / f"run_{i:04d}" / "results.yaml").read_text())["error"]
              for i in (0, 1)]
    alone = yaml.safe_load((one / "run_0000" / "results.yaml").read_text())["error"]
    assert alone == errors[1]  # seed 1: the same numbers on 1 worker as beside seed 0 on 2
    assert docs[0]["lab_errors"] == [draw_lab_errors(0), draw_lab_errors(1)]
    assert docs[1]["lab_errors"] == [draw_lab_errors(1)]
    assert (docs[0]["first_seed"], docs[1]["first_seed"]) == (0, 1)
    for sensor in ("gyro", "accel"):
        for block in ("bias", "scale_factor", "misalignment"):
            a, b = (np.ravel(e[sensor][block]) for e in errors)
            two_runs, one_run = docs[0]["statistics"][sensor][block], \
                docs[1]["statistics"][sensor][block]
            # two runs: mean (a + b) / 2, std (ddof 1) |a - b| / sqrt 2, and the 95% quantile
            # of |a|, |b| interpolated 95% of the way from the smaller to the larger
            lo, hi = np.minimum(abs(a), abs(b)), np.maximum(abs(a), abs(b))
            np.testing.assert_allclose(two_runs["mean"], (a + b) / 2, rtol=1e-12, atol=0)
            np.testing.assert_allclose(two_runs["std"], abs(a - b) / np.sqrt(2), rtol=1e-12,
                                       atol=0)
            np.testing.assert_allclose(two_runs["abs_95"], lo + 0.95 * (hi - lo), rtol=1e-12,
                                       atol=0)
            # one run: its own error, no spread
            np.testing.assert_array_equal(one_run["mean"], b)
            np.testing.assert_array_equal(one_run["std"], np.zeros_like(b))
            np.testing.assert_array_equal(one_run["abs_95"], abs(b))
    stats = docs[0]["statistics"]
    assert np.all(np.array(stats["gyro"]["bias"]["std"]) > 0.0)  # noise and lab errors vary
    assert main(["study", "montecarlo", str(tmp_path / "missing.yaml")]) == 2


@pytest.fixture
def dask_cluster(tmp_path, host_slowness):
    """A dask cluster started apart, as on other machines: `dask scheduler` and two
    `dask worker` processes of this venv on 127.0.0.1; its scheduler's address."""
    import socket
    import subprocess
    import sys
    from pathlib import Path

    from dask.distributed import Client

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).parent / "dask")
    logs = [open(tmp_path / f"dask_{name}.log", "w")  # noqa: SIM115
            for name in ("scheduler", "worker1", "worker2")]
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=logs[0], stderr=subprocess.STDOUT)]
    procs += [subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--no-dashboard"],
                               stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
              for log in logs[1:]]
    try:
        with Client(address, timeout=30 * host_slowness) as client:
            client.wait_for_workers(2, timeout=60 * host_slowness)
        yield address
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.wait(timeout=30)
        for log in logs:
            log.close()


@pytest.mark.graph
def test_a_cluster_started_apart_gives_the_local_clusters_numbers(tmp_path, dask_cluster):
    """`--scheduler ADDRESS`: the runs go to a dask cluster started apart (scheduler and two
    workers as their own processes); the results come back by value, each run's directory is
    written where --out says (a path the workers share), and the numbers are those of the
    same seeds on this machine's own LocalCluster."""
    scenario = str(DATA / "tiny_tactical.yaml")
    apart, local = tmp_path / "apart", tmp_path / "local"
    assert main(["study", "montecarlo", scenario, "--runs", "2", "--scheduler", dask_cluster,
                 "--engine", "process", "--out", str(apart)]) == 0
    assert main(["study", "montecarlo", scenario, "--runs", "2", "--workers", "1",
                 "--engine", "process", "--out", str(local)]) == 0
    docs = [yaml.safe_load((out / "montecarlo.yaml").read_text()) for out in (apart, local)]
    assert docs[0]["statistics"] == docs[1]["statistics"]
    for i in (0, 1):
        run = apart / f"run_{i:04d}"
        assert yaml.safe_load((run / "results.yaml").read_text())["run"]["seed"] == i
        assert (run / "report.md").is_file()
