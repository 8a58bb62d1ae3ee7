"""results.yaml: the calibration node's estimate, plus what only the twin knows, read back
from the recorded bag: the UUT's injected errors (`truth`), estimate minus truth (`error`),
and the sample counts of every stream (`run.samples`, `run.lost_samples`).

Schema (later issues add keys, never rename): gyro / accel each with bias (3; rad/s resp.
m/s^2), scale_factor (3, -), misalignment (3x3, zero diagonal, -); sigma (same shape, 1-sigma);
truth and error (same shape); poses; run; environment (peak UUT disturbance, see
environment_report).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from labtwin import bag as bagio
from labtwin.cdr import header_stamp_ns, parse_batch_header
from labtwin.sampling import sample_index
from labtwin.topics import BATCH_TOPICS, IMU_INJECTED_ERRORS, SAMPLE_TOPICS
from labtwin_cli import environment_report

BLOCKS = ("bias", "scale_factor", "misalignment")


class ResultsError(RuntimeError):
    """The run left no valid calibration to report."""


def injected_errors(reader) -> dict | None:
    """truth block from the first /imu/injected_errors message, or None if not recorded."""
    store = bagio.typestore()
    for _, _, raw in bagio.iter_raw(reader, [IMU_INJECTED_ERRORS]):
        msg = store.deserialize_cdr(raw, "lab_interfaces/msg/ImuErrors")
        return {name: {"bias": getattr(msg, name).bias.tolist(),
                       "scale_factor": getattr(msg, name).scale_factor.tolist(),
                       "misalignment": getattr(msg, name).misalignment.reshape(3, 3).tolist()}
                for name in ("gyro", "accel")}
    return None


def stream_counts(reader, rate_hz: float) -> tuple[dict, dict]:
    """Samples per stream and how many are missing or repeated between the first and last."""
    indices: dict[str, list[int]] = {t: [] for t in SAMPLE_TOPICS + BATCH_TOPICS}
    for topic, _, raw in bagio.iter_raw(reader, list(indices)):
        if topic in SAMPLE_TOPICS:
            indices[topic].append(sample_index(header_stamp_ns(raw), rate_hz))
        else:
            first, count = parse_batch_header(raw)
            indices[topic].extend(range(first, first + count))
    samples, lost = {}, {}
    for topic, idx in indices.items():
        samples[topic] = len(idx)
        span = (max(idx) - min(idx) + 1) if idx else 0
        lost[topic] = int(span - len(set(idx)) + (len(idx) - len(set(idx))))
    return samples, lost


def error_block(estimate: dict, truth: dict) -> dict:
    return {name: {b: (np.array(estimate[name][b]) - np.array(truth[name][b])).tolist()
                   for b in BLOCKS} for name in truth if name in estimate}


def assemble(calibration_yaml: Path, bag_dir: Path, scenario: Path, seed: int | None) -> dict:
    if not calibration_yaml.is_file():
        raise ResultsError(f"the calibration node wrote no {calibration_yaml.name}")
    doc = yaml.safe_load(calibration_yaml.read_text())
    reader = bagio.open_bag(bag_dir)
    try:
        truth = injected_errors(reader)
        samples, lost = stream_counts(reader, doc["run"]["sample_rate_hz"])
    finally:
        reader.close()
    if truth is not None:
        doc["truth"] = truth
        doc["error"] = error_block(doc, truth)
    doc["run"].update({"scenario": str(scenario), "seed": seed, "samples": samples,
                       "lost_samples": lost})
    environment = environment_report.report(bag_dir, calibration_yaml.parent, scenario.stem)
    if environment is not None:
        doc["environment"] = environment
    calibration_yaml.unlink()
    return doc


def summary(doc: dict, out: Path) -> str:
    """A few lines for the terminal: max |error| per block and the sample accounting."""
    lines = [f"results: {out / 'results.yaml'}   bag: {out / 'bag'}"]
    for name in ("gyro", "accel"):
        if name in doc.get("error", {}):
            worst = {b: float(np.abs(doc["error"][name][b]).max()) for b in BLOCKS}
            lines.append(f"  {name:5s} max |estimate - truth|: "
                         + ", ".join(f"{b} {v:.3g}" for b, v in worst.items()))
    lost = sum(doc["run"]["lost_samples"].values())
    lines.append(f"  samples: {doc['run']['samples']}  lost: {lost}")
    return "\n".join(lines)
