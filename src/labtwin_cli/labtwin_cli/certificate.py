"""What a calibration certificate states (docs/certificates.md), gathered from a run
directory: the unit, the lab and site, the date, the method (schedule and its SHA-256, the
windows), every estimate with its expanded uncertainty U = k * sigma (k = 2) and its verdict
against a spec (labtwin_cli.spec), the software version and the SHA-256 of the bag and of
results.yaml. Pure data here; certificate_html and certificate_pdf lay it out.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labtwin import results_schema
from labtwin.estimation import BLOCKS, SENSORS
from labtwin.params import ParameterError, load_scenario, load_yaml
from labtwin_cli import spec
from labtwin_cli.influence import UNITS
from labtwin_cli.report import components

K = 2.0  # coverage factor of the expanded uncertainty (about 95 % for a normal estimate)
# term -> (factor from SI, unit) as the certificate shows it: the report's units, and deg/h/g
DISPLAY = {**{f"{s}.{b}": UNITS[(s, b)] for s in SENSORS for b in BLOCKS},
           "gyro.g_sensitivity": (1.0 / spec.G_SENSITIVITY["deg/h/g"], "deg/h/g")}
HASH_CHUNK = 1 << 20


@dataclass(frozen=True)
class Row:
    """One estimated component: SI values (`value`, `expanded`, `limit`) and its verdict."""

    term: str
    component: str
    value: float
    expanded: float
    limit: float | None
    verdict: str


@dataclass
class Certificate:
    """Everything the certificate states, read from one run directory."""

    run_dir: Path
    doc: dict
    rows: list[Row]
    verdicts: dict[str, str]  # term -> its worst component's verdict
    spec_source: str
    schedule_sha256: str
    bag_files: list[tuple[str, str]]  # (relative path, SHA-256), sorted by path
    bag_sha256: str
    results_sha256: str
    software: str
    figures: list[Path] = field(default_factory=list)

    @property
    def overall(self) -> str:
        return spec.worst(list(self.verdicts.values()))


def expanded(sigma: float) -> float:
    """U = k * sigma, k = 2."""
    return K * float(sigma)


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def bag_manifest(bag_dir: Path) -> list[tuple[str, str]]:
    """(path relative to the bag, SHA-256) of every regular file, sorted bytewise by path."""
    files = sorted((p for p in bag_dir.rglob("*") if p.is_file()),
                   key=lambda p: p.relative_to(bag_dir).as_posix().encode())
    return [(p.relative_to(bag_dir).as_posix(), sha256_file(p)) for p in files]


def manifest_sha256(manifest: list[tuple[str, str]]) -> str:
    """The bag's SHA-256: of its manifest in `sha256sum`'s format, '<hex>  <path>\\n' per file
    in manifest order (`find . -type f -printf '%P\\n' | LC_ALL=C sort | xargs sha256sum |
    sha256sum` inside the bag gives the same)."""
    text = "".join(f"{digest}  {path}\n" for path, digest in manifest)
    return hashlib.sha256(text.encode()).hexdigest()


def software_version() -> str:
    """labtwin_cli's package version and the git commit of the checkout it runs from
    ('+modified' when tracked files differ from it), where there is one."""
    version = f"labtwin {importlib.metadata.version('labtwin_cli')}"
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], text=True,
                                capture_output=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain",
                                "--untracked-files=no"], text=True, capture_output=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return version
    return f"{version}, commit {commit}{'+modified' if dirty else ''}"


def scenario_of(run_dir: Path, doc: dict) -> Path | None:
    """The scenario the run read: RUN/scenario.yaml, else the copy beside the replayed bag
    (a `labtwin calibrate` output), else None (the calibration_node defaults)."""
    for candidate in (run_dir / "scenario.yaml",
                      Path(str(doc.get("run", {}).get("bag", ""))).parent / "scenario.yaml"):
        if candidate.is_file():
            return candidate
    return None


def schedule_sha256(scenario: Path | None) -> str:
    """SHA-256 of the schedule: a schedule file's bytes; a built-in schedule's steps as the
    calibration resolved them (their repr, one line per step)."""
    from calibration_node.offline import calibration_params
    from calibration_node.plan import steps_from_params

    try:
        params = calibration_params(scenario)
        if params["schedule_file"]:
            return sha256_file(Path(params["schedule_file"]))
        text = "".join(f"{step!r}\n" for step in steps_from_params(params))
    except (ParameterError, OSError) as exc:
        return f"unavailable ({exc})"
    return hashlib.sha256(text.encode()).hexdigest()


def default_spec(scenario: Path | None) -> tuple[dict[str, spec.Limit], str]:
    """The grade's data-sheet limits (spec.grade_spec) where the scenario names a grade."""
    from imu_node.schema import OPEN_PREFIXES, SCHEMA, model_params
    from labtwin.params import validate

    if scenario is None:
        return {}, "none (no scenario names a grade)"
    blocks = load_scenario(scenario)
    if "imu_node" not in blocks:
        return {}, "none (the scenario has no imu_node: give --spec)"
    values = validate("imu_node", SCHEMA, blocks["imu_node"], OPEN_PREFIXES)
    params = model_params(values)
    if params is None:
        return {}, "none (grade ideal: give --spec)"
    return (spec.grade_spec(params, DISPLAY),
            f"data sheet of grade {values['grade']} (rule: docs/certificates.md)")


def estimate_rows(doc: dict, limits: dict[str, spec.Limit]) -> list[Row]:
    """Every estimated component with U (k = 2) and its verdict, in the report's order."""
    rows = []
    for sensor in SENSORS:
        for block in (*BLOCKS, "g_sensitivity"):
            if block not in doc.get(sensor, {}):
                continue
            term = f"{sensor}.{block}"
            limit = limits.get(term)
            values = components(block, doc[sensor][block]) if block != "g_sensitivity" else \
                _matrix(doc[sensor][block])
            sigmas = components(block, doc["sigma"][sensor][block]) \
                if block != "g_sensitivity" else _matrix(doc["sigma"][sensor][block])
            for (label, value), (_, sigma) in zip(values, sigmas):
                u = expanded(sigma)
                rows.append(Row(term, label, value, u, None if limit is None else limit.limit,
                                spec.verdict(value, u, limit)))
    return rows


def _matrix(value: object) -> list[tuple[str, float]]:
    m = np.asarray(value, dtype=float)
    return [(f"{'xyz'[i]}{'xyz'[j]}", float(m[i, j])) for i in range(3) for j in range(3)]


def gather(run_dir: Path, spec_path: str | Path | None = None,
           scenario: Path | None = None) -> Certificate:
    """The certificate of RUN (its results.yaml) against `spec_path`, else the grade's
    data sheet; `scenario` (default scenario_of) gives the schedule and the grade.
    SpecError for a bad spec; ParameterError for results that cannot be read."""
    results = run_dir / results_schema.RESULTS_FILE
    doc = load_yaml(results, "results file")
    if not isinstance(doc, dict) or "run" not in doc:
        raise ParameterError(f"{results}: not a labtwin results.yaml (no `run` block)")
    scenario = scenario or scenario_of(run_dir, doc)
    if spec_path is not None:
        limits, source = spec.load_spec(spec_path), f"spec file {spec_path}"
    else:
        limits, source = default_spec(scenario)
    rows = estimate_rows(doc, limits)
    verdicts: dict[str, list[str]] = {}
    for row in rows:
        verdicts.setdefault(row.term, []).append(row.verdict)
    bag = run_dir / "bag" if (run_dir / "bag").is_dir() else Path(str(doc["run"].get("bag", "")))
    manifest = bag_manifest(bag) if str(bag) and bag.is_dir() else []
    return Certificate(run_dir, doc, rows, {t: spec.worst(v) for t, v in verdicts.items()},
                       source, schedule_sha256(scenario), manifest,
                       manifest_sha256(manifest) if manifest else "unavailable (no bag)",
                       sha256_file(results), software_version())
