"""The runner's part of results.yaml (labtwin.results_schema documents every key): what
only the twin knows, read back from the recorded bag: the UUT's injected errors (`truth`),
estimate minus truth (`error`), the sample counts of every stream (`run.samples`,
`run.lost_samples`) and the lab environment's effect (`environment`), in one pass over the
bag (its true motion kept for the report: labtwin_cli.true_motion).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from labtwin import results_schema
from labtwin.bag_source import BagSource, decoded_batches
from labtwin.bag_types import imu_errors_block
from labtwin.cdr import parse_batch_header
from labtwin.estimation import BLOCKS, SENSORS
from labtwin.sampling import IndexCount
from labtwin.topics import BATCH_TOPICS, IMU_INJECTED_ERRORS, SAMPLE_TOPICS, TRUE_UUT_MOTION
from labtwin_cli import environment_report
from labtwin_cli.true_motion import MotionCollector, TrueMotion


class ResultsError(RuntimeError):
    """The run left no valid calibration to report."""


def injected_errors(source: BagSource) -> dict | None:
    """truth block from the first /imu/injected_errors message, or None if not recorded."""
    for _, _, raw in source.messages([IMU_INJECTED_ERRORS]):
        return imu_errors_block(raw)
    return None


def stream_counts(source: BagSource, rate_hz: float, motion: MotionCollector | None = None
                  ) -> tuple[dict, dict]:
    """Samples per stream and `run.lost_samples` by sample
    index (labtwin.sampling.IndexCount over the whole bag: a reordered sample fills its
    hole, none is late; read by chunks: labtwin.bag_source.BagSource.batches); the true
    motion's batches also go to `motion`, in the same pass."""
    counts = {t: IndexCount() for t in SAMPLE_TOPICS + BATCH_TOPICS}
    for batch in source.batches(list(counts)):
        if batch.topic in SAMPLE_TOPICS:
            counts[batch.topic].add_many(batch.sample_indices(rate_hz))
        elif batch.topic == TRUE_UUT_MOTION and motion is not None:
            for first, batch_rate_hz, channels in decoded_batches(batch):
                count = motion.add(first, batch_rate_hz, channels)
                counts[batch.topic].add_run(first, first + count - 1)
        else:
            for raw in batch.raws():
                first, count = parse_batch_header(raw)
                if count:
                    counts[batch.topic].add_run(first, first + count - 1)
    return ({t: c.samples for t, c in counts.items()},
            {t: c.lost for t, c in counts.items()})


def assemble(calibration_yaml: Path, bag_dir: Path, scenario: Path, seed: int | None
             ) -> tuple[dict, TrueMotion | None]:
    """results.yaml's document of a run whose calibration node wrote `calibration_yaml` and
    whose recorder wrote `bag_dir`, and the run's true motion (None: not recorded)."""
    if not calibration_yaml.is_file():
        raise ResultsError(f"the calibration node wrote no {calibration_yaml.name}")
    doc = yaml.safe_load(calibration_yaml.read_text())
    source, collector = BagSource(bag_dir), MotionCollector()
    try:
        truth = injected_errors(source)
        samples, lost = stream_counts(source, doc["run"]["sample_rate_hz"], collector)
    finally:
        source.close()
    results_schema.add_truth(doc, truth)
    results_schema.twin_run(doc, scenario, seed, samples, lost)
    motion = collector.result()
    environment = environment_report.report(motion, calibration_yaml.parent, scenario.stem)
    if environment is not None:
        doc["environment"] = environment
    calibration_yaml.unlink()
    return doc, motion


def summary(doc: dict, out: Path) -> str:
    """A few lines for the terminal: max |error| per block and the sample accounting."""
    lines = [f"results: {out / 'results.yaml'}   bag: {out / 'bag'}"]
    for name in SENSORS:
        if name in doc.get("error", {}):
            worst = {b: float(np.abs(doc["error"][name][b]).max()) for b in BLOCKS}
            lines.append(f"  {name:5s} max |estimate - truth|: "
                         + ", ".join(f"{b} {v:.3g}" for b, v in worst.items()))
    lost = sum(doc["run"]["lost_samples"].values())
    lines.append(f"  samples: {doc['run']['samples']}  lost: {lost}")
    return "\n".join(lines)
