"""`labtwin verify BAG_DIR [--results FILE]`: apply a calibration to a bag's IMU data and
calibrate again (issue 16): what errors the correction leaves.

The bag's /imu/data, corrected sample by sample by the results (labtwin.correction, the
inverse of eq (7)/(8), what the imu_corrector node publishes), goes through the same offline
calibration as `labtwin calibrate` (calibration_node.offline.calibrate_bag with the correction
hook). Its estimate is the `residual`: the errors left after correction, ideally zero. With
the bag's /imu/injected_errors, `truth_residual` is what the correction really leaves of the
injected errors (closed form: labtwin.correction.residual_errors), and both are put against
the re-calibration's 1-sigma and the injected errors (`summary`).

On the calibration's own bag the residual estimate is zero to rounding for ANY sensor: the
least-squares residuals are orthogonal to the design, and the correction is affine. There the
informative number is the truth residual (the first calibration's error: float precision for
the ideal lab, a few sigma for a noisy sensor); on another bag of the same sensor the residual
estimate shows what changed (e.g. a turn-on bias).

--results defaults to the run's results.yaml next to the bag; without one the bag is
calibrated first (OUT/calibration.yaml). Writes OUT/verify.yaml; exit 0 with a verification,
1 when the bag gives no calibration, 2 for bad input (one line naming it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from labtwin import results_schema
from labtwin.estimation import SENSORS, student_t_factor
from labtwin.params import dump_yaml
from labtwin_cli.commands.calibrate import out_dir, replay, scenario_path

if TYPE_CHECKING:
    from labtwin.correction import ImuCorrection

NAME = "verify"
HELP = ("apply a calibration to a bag's IMU data and calibrate again: the residual errors "
        "(ideally zero)")
COVERAGE = 0.9973  # the probability of 3 sigma of a normal


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """BAG_DIR, --results FILE, --out DIR, --scenario FILE, --schedule FILE|NAME."""
    parser.add_argument("bag", metavar="BAG_DIR", help="rosbag2 MCAP bag directory")
    parser.add_argument("--results", metavar="FILE",
                        help="results.yaml to apply (default BAG_DIR/../results.yaml, else "
                             "the bag is calibrated first)")
    parser.add_argument("--out", metavar="DIR",
                        help="output directory (default runs/verify-<bag>-<time>)")
    parser.add_argument("--schedule", metavar="FILE|NAME",
                        help="schedule YAML file or built-in name (as labtwin calibrate)")
    parser.add_argument("--scenario", metavar="FILE",
                        help="scenario with the calibration_node parameters (default "
                             "BAG_DIR/../scenario.yaml if it exists, else defaults)")


def applied_results(args: argparse.Namespace, params: Mapping, out: Path) -> tuple[Path, dict]:
    """(path, document) of the calibration to apply: --results, the run's results.yaml next
    to the bag, else the bag's own offline calibration (written to OUT/calibration.yaml)."""
    from calibration_node import offline
    from labtwin.correction import CorrectionError

    path = Path(args.results) if args.results else Path(args.bag).resolve().parent / "results.yaml"
    if args.results or path.is_file():
        if not path.is_file():
            raise CorrectionError(f"results file {path} does not exist: expected a results.yaml")
        from labtwin.params import ParameterError, load_yaml

        try:
            return path, load_yaml(path, "results file")  # bounded, UTF-8, one line
        except ParameterError as exc:
            raise CorrectionError(str(exc)) from None
    doc, _, _ = offline.calibrate_bag(args.bag, params)
    return results_schema.write(doc, out / results_schema.CALIBRATION_FILE), doc


def ratio(value: object, sigma: object) -> list:
    """value / sigma elementwise (nested lists), None where sigma is zero or not finite."""
    v, s = np.asarray(value, dtype=float), np.asarray(sigma, dtype=float)
    ok = np.isfinite(s) & (s > 0.0)
    return np.where(ok, v / np.where(ok, s, 1.0), None).tolist()


def max_abs(values: object) -> float | None:
    """Largest magnitude, ignoring None entries (None if there are none)."""
    flat = [abs(float(x)) for x in np.asarray(values, dtype=object).ravel() if x is not None]
    return max(flat) if flat else None


def per_block(f: Callable[..., object], *docs: Mapping) -> dict:
    """{sensor: {block: f(doc_1[sensor][block], ...)}} over the blocks of the first doc."""
    return {s: {b: f(*(d[s][b] for d in docs)) for b in docs[0][s] if all(b in d[s] for d in docs)}
            for s in docs[0] if all(s in d for d in docs)}


def verification(recal: dict, applied: ImuCorrection, applied_path: Path) -> dict:
    """verify.yaml: the re-calibration of the corrected data against its sigma and, with the
    bag's truth, the closed-form residual of the injected errors (module docstring)."""
    from labtwin.correction import residual_errors

    residual = {s: recal[s] for s in SENSORS if s in recal}
    sigma = recal["sigma"]
    doc = {"applied": str(applied_path), "bag": recal["run"]["bag"], "residual": residual,
           "sigma": sigma, "residual_over_sigma": per_block(ratio, residual, sigma)}
    if "truth" in recal:
        truth_residual = residual_errors(recal["truth"], applied)
        truth_residual = {s: truth_residual[s] for s in residual}
        difference = per_block(lambda a, b: (np.asarray(a) - np.asarray(b)).tolist(),
                               residual, truth_residual)
        doc.update({"truth": recal["truth"], "truth_residual": truth_residual,
                    "truth_residual_over_sigma": per_block(ratio, truth_residual, sigma),
                    "residual_error_over_sigma": per_block(ratio, difference, sigma)})
    doc["summary"] = summary(doc)
    doc["statistics"] = {s: statistics(recal, s) for s in residual}
    doc["poses"], doc["run"] = recal["poses"], recal["run"]
    return doc


def statistics(recal: dict, sensor: str) -> dict:
    """The re-calibration's degrees of freedom 3 (n - p) (labtwin.estimation) and the Student t
    factor k with P(|x| < k sigma) = 99.73%: the bound that means "3 sigma" with a sigma from
    few residuals (4.90 for the 6 dof of six poses; a normal's 3 as dof grows)."""
    poses = sum(1 for p in recal["poses"] if f"{sensor}_residual" in p)
    dof = 3 * (poses - (7 if "g_sensitivity" in recal[sensor] else 4))
    return {"dof": dof, "coverage_factor_3_sigma": (student_t_factor(dof, COVERAGE)
                                                    if dof > 0 else None)}


def summary(doc: dict) -> dict:
    """Per sensor and block: the largest magnitudes, relative to the injected errors and in
    sigma (None where not defined)."""
    out = per_block(lambda r, q: {"max_abs_residual": max_abs(r),
                                  "max_abs_residual_over_sigma": max_abs(q)},
                    doc["residual"], doc["residual_over_sigma"])
    if "truth" not in doc:
        return out
    for sensor, blocks in out.items():
        for block, row in blocks.items():
            if block not in doc["truth_residual"][sensor]:
                continue
            injected = max_abs(doc["truth"][sensor][block])
            truth_res = max_abs(doc["truth_residual"][sensor][block])
            row.update({"max_abs_injected": injected, "max_abs_truth_residual": truth_res,
                        "residual_relative_to_injected": _relative(row["max_abs_residual"],
                                                                   injected),
                        "truth_residual_relative_to_injected": _relative(truth_res, injected),
                        "max_abs_truth_residual_over_sigma":
                            max_abs(doc["truth_residual_over_sigma"][sensor][block]),
                        "max_abs_residual_error_over_sigma":
                            max_abs(doc["residual_error_over_sigma"][sensor][block])})
    return out


def _relative(value: float | None, injected: float | None) -> float | None:
    return None if value is None or not injected else value / injected


def _g(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


def print_summary(doc: dict) -> None:
    keys = ("max_abs_residual", "max_abs_residual_over_sigma", "max_abs_truth_residual",
            "truth_residual_relative_to_injected", "max_abs_truth_residual_over_sigma")
    print("residual errors after correction (SI; max |.| per block): residual, residual/sigma, "
          "truth residual, truth residual/injected, truth residual/sigma")
    for sensor, blocks in doc["summary"].items():
        for block, row in blocks.items():
            print(f"  {sensor:5s} {block:13s} " + "  ".join(f"{_g(row.get(k)):>9s}"
                                                         for k in keys))
    for sensor, row in doc["statistics"].items():
        print(f"  {sensor}: {row['dof']} dof, 3 sigma of a normal <-> "
              f"{_g(row['coverage_factor_3_sigma'])} sigma")


def main(args: argparse.Namespace) -> int:
    from calibration_node import offline
    from labtwin.correction import CorrectionError, from_results

    out = out_dir(args, NAME)
    if (out / "verify.yaml").exists():
        print(f"labtwin verify: {out / 'verify.yaml'} exists already: expected a new output "
              "directory", file=sys.stderr)
        return 2
    given: dict = {}

    def recalibrate() -> tuple:
        params = offline.calibration_params(scenario_path(args), args.schedule)
        given["path"], applied_doc = applied_results(args, params, out)
        given["applied"] = from_results(applied_doc, str(given["path"]))
        return offline.calibrate_bag(args.bag, params, given["applied"].apply)

    replayed = replay(NAME, recalibrate, (CorrectionError,))
    if isinstance(replayed, int):
        return replayed
    recal, _ = replayed
    applied, applied_path = given["applied"], given["path"]
    doc = verification(recal, applied, applied_path)
    path = dump_yaml(doc, out / "verify.yaml")
    print_summary(doc)
    print(f"verify: {path}  (applied {applied_path}, status {doc['run']['status']})")
    return 0
