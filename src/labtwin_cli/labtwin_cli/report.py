"""report.md of a run (issue 7 "Report"): the scenario, the lab (true and as surveyed), the
sensor, the schedule, every estimate beside its truth, error and 1-sigma in the units an
inertial engineer reads (deg/h, ug, ppm, arcsec), and the figures that apply: residuals per
pose (`residuals.png`), the UUT's true motion over the run (`uut_motion.png`), the Allan
deviation of a graded sensor over the longest static pose (`allan_gyro.png`,
`allan_accel.png`) and the lab environment's disturbance (`environment.png`, written by
environment_report).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from labtwin.bag_source import BagSource
from labtwin.estimation import BLOCKS, SENSORS
from labtwin_cli.influence import UNITS
from labtwin_cli.true_motion import TrueMotion, read_true_motion

MOTION_POINTS = 4000  # samples drawn of the UUT motion (the run is decimated to this many)


def components(block: str, value: object) -> list[tuple[str, float]]:
    """(label, value) per component; misalignment without its zero diagonal."""
    if block == "misalignment":
        m = np.asarray(value, dtype=float)
        return [(f"{'xyz'[i]}{'xyz'[j]}", float(m[i, j]))
                for i in range(3) for j in range(3) if i != j]
    return [("xyz"[i], float(v)) for i, v in enumerate(value)]  # type: ignore[arg-type]


def estimate_table(doc: dict) -> str:
    """Markdown table: estimate, truth, error and 1-sigma of every parameter."""
    lines = ["| parameter | unit | estimate | truth | error | 1-sigma |",
             "|---|---|---|---|---|---|"]
    for sensor in SENSORS:
        if sensor not in doc:
            continue
        for block in BLOCKS:
            factor, unit = UNITS[(sensor, block)]
            columns = [doc[sensor][block], doc.get("truth", {}).get(sensor, {}).get(block),
                       doc.get("error", {}).get(sensor, {}).get(block),
                       doc.get("sigma", {}).get(sensor, {}).get(block)]
            parts = [components(block, c) if c is not None else None for c in columns]
            for k, (label, _) in enumerate(parts[0]):
                cells = ["-" if p is None else f"{p[k][1] * factor:.6g}" for p in parts]
                lines.append(f"| {sensor} {block} {label} | {unit} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_axes_table(doc: dict, blocks: dict[str, dict]) -> str:
    """Markdown table of results.yaml `table` (estimate_table_axes): the non-orthogonality
    per axis pair beside the twin's true value (turntable_node gimbals.non_orthogonality_arcsec,
    0 by default; '-' on a real lab, whose scenario has no turntable_node), error and 1-sigma."""
    table = doc["table"]
    truth = None
    if "turntable_node" in blocks:
        truth = blocks["turntable_node"].get("gimbals.non_orthogonality_arcsec", [0.0] * 3)
    lines = ["| axis pair | unit | estimate | truth | error | 1-sigma |",
             "|---|---|---|---|---|---|"]
    for k, pair in enumerate(table["pairs"]):
        estimate = table["non_orthogonality_arcsec"][k]
        sigma = table["non_orthogonality_sigma_arcsec"][k]
        cells = [f"{estimate:.6g}", "-", "-", f"{sigma:.3g}"]
        if truth is not None:
            cells[1:3] = [f"{float(truth[k]):.6g}", f"{estimate - float(truth[k]):.3g}"]
        lines.append(f"| {pair} non-orthogonality | arcsec | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_residuals(doc: dict, path: Path) -> Path | None:
    """Residual per pose and axis (deg/h for gyro poses, ug for static poses)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = [(s, k, [p for p in doc.get("poses", []) if f"{s}_residual" in p])
              for s, k in (("gyro", "bias"), ("accel", "bias"))]
    panels = [p for p in panels if p[2]]
    if not panels:
        return None
    fig = Figure(figsize=(10, 3.2 * len(panels)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(len(panels), 1))
    for ax, (sensor, block, poses) in zip(axes, panels):
        factor, unit = UNITS[(sensor, block)]
        res = np.array([p[f"{sensor}_residual"] for p in poses]) * factor
        x = np.arange(len(poses))
        for i in range(3):
            ax.bar(x + (i - 1) * 0.27, res[:, i], width=0.27, label="xyz"[i])
        ax.set_xticks(x, [p["label"] for p in poses], fontsize=8)
        ax.set_ylabel(f"{sensor} residual ({unit})")
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(ncols=3, fontsize=8)
    fig.suptitle("Least-squares residual per pose")
    fig.savefig(path, dpi=110)
    return path


def plot_uut_motion(motion: TrueMotion | None, path: Path) -> Path | None:
    """The UUT's true angular rate (deg/s) and specific force (m/s^2) over the run; None
    without a true motion (a real lab's bag)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if motion is None:
        return None
    t, rate, force = motion.time_s, motion.angular_rate, motion.specific_force
    step = max(1, len(t) // MOTION_POINTS)
    fig = Figure(figsize=(10, 6), layout="constrained")
    FigureCanvasAgg(fig)
    ax_rate, ax_force = fig.subplots(2, 1, sharex=True)
    for i in range(3):
        ax_rate.plot(t[::step], np.degrees(rate[::step, i]), lw=0.8, label=f"$\\omega_{'xyz'[i]}$")
        ax_force.plot(t[::step], force[::step, i], lw=0.8, label=f"$f_{'xyz'[i]}$")
    ax_rate.set_ylabel("angular rate (deg/s)")
    ax_force.set_ylabel("specific force (m/s$^2$)")
    ax_force.set_xlabel("sim time (s)")
    for ax in (ax_rate, ax_force):
        ax.grid(True, alpha=0.3)
        ax.legend(ncols=3, fontsize=8, loc="upper right")
    fig.suptitle("True UUT motion over the calibration (UUT frame)")
    fig.savefig(path, dpi=110)
    return path


def plot_allan(doc: dict, blocks: dict[str, dict], bag_dir: Path, out: Path) -> list[Path]:
    """Allan deviation (Figure 10 analogue) of a graded sensor over the run's longest static
    pose, beside its noise model: allan_gyro.png and allan_accel.png (none for grade ideal)."""
    from imu_node.schema import OPEN_PREFIXES, SCHEMA, model_params
    from labtwin.cdr import parse_imu
    from labtwin.params import validate
    from labtwin.topics import IMU_DATA
    from labtwin_cli.commands.allan import AllanError
    from labtwin_cli.commands.allan.deviation import sensor_block, tau_grid
    from labtwin_cli.commands.allan.plots import plot

    params = model_params(validate("imu_node", SCHEMA, blocks.get("imu_node", blocks["/**"]),
                                   OPEN_PREFIXES))
    static = [p for p in doc.get("poses", []) if p["kind"] == "static"]
    if params is None or not static:
        return []
    pose = max(static, key=lambda p: p["samples"])
    rate = doc["run"]["sample_rate_hz"]
    first = round(pose["start_time_s"] * rate)
    source = BagSource(bag_dir)
    try:
        raws = []
        for batch in source.batches([IMU_DATA]):
            index = batch.sample_indices(rate)
            raws += batch.raws(np.flatnonzero((index >= first) & (index < first + pose["samples"])))
    finally:
        source.close()
    _, gyro, accel = parse_imu(raws)
    try:
        taus = tau_grid(rate, len(gyro))
    except AllanError:
        return []  # a window too short for any tau
    source = f"pose '{pose['label']}', {len(gyro) / rate:g} s at {rate:g} Hz"
    return [plot(sensor, sensor_block(sensor, data, rate, taus, getattr(params, sensor).noise),
                 out / f"allan_{sensor}.png", source)
            for sensor, data in zip(SENSORS, (gyro, accel))]


def _setup(blocks: dict[str, dict]) -> list[str]:
    """The lab, the sensor and the schedule as the scenario sets them."""
    table, calib = blocks.get("turntable_node", {}), blocks.get("calibration_node", {})
    imu, env = blocks.get("imu_node", {}), blocks.get("lab_env_node", {})
    lab = {k: v for k, v in table.items() if k.startswith(("lab.", "gimbals.", "imperfections."))}
    survey = {k: v for k, v in calib.items() if k.startswith("survey.")}
    environment = {k: v for k, v in env.items() if k.startswith("environment.")}
    schedule = {k: v for k, v in calib.items() if not k.startswith(("survey.", "uut."))
                and k not in ("use_sim_time", "sample_rate_hz", "seed")}
    sensor = {k: v for k, v in imu.items() if k not in ("use_sim_time", "sample_rate_hz")}

    def listing(title: str, values: dict) -> list[str]:
        items = [f"- `{k}`: {v}" for k, v in sorted(values.items())] or ["- (defaults)"]
        return [f"**{title}**", "", *items, ""]

    return [*listing("True lab and table (turntable_node)", lab),
            *listing("Lab as surveyed (calibration_node)", survey),
            *listing("Environment (lab_env_node)", environment),
            *listing("Sensor (imu_node)", sensor),
            *listing("Schedule (calibration_node)", schedule)]


def write(out: Path, doc: dict, scenario_name: str, blocks: dict[str, dict],
          motion: TrueMotion | None = None) -> Path:
    """report.md (and its figures) next to results.yaml, for the scenario `scenario_name`
    whose reading (labtwin.params.load_scenario) is `blocks`; `motion`: the run's true
    motion as results.assemble read it (None: read from out/bag now)."""
    if motion is None:
        motion = read_true_motion(out / "bag")
    figures = [plot_residuals(doc, out / "residuals.png"),
               plot_uut_motion(motion, out / "uut_motion.png")]
    figures += plot_allan(doc, blocks, out / "bag", out)
    if "figure" in doc.get("environment", {}):
        figures.append(out / doc["environment"]["figure"])
    run = doc.get("run", {})
    lines = [f"# labtwin run: {scenario_name}", "",
             f"Scenario `{run.get('scenario', scenario_name)}`, seed {run.get('seed')}, schedule "
             f"`{run.get('schedule')}`, {run.get('sim_time_s', 0):.1f} s of sim time at "
             f"{run.get('sample_rate_hz')} Hz; lost samples: "
             f"{sum(run.get('lost_samples', {}).values())}.", "", "## Setup", "",
             *_setup(blocks), "## Estimates", "", estimate_table(doc), ""]
    if "table" in doc:
        lines += ["## The table's axes (estimate_table_axes)", "", table_axes_table(doc, blocks),
                  ""]
    if "environment" in doc:
        env = doc["environment"]
        lines += ["## Lab environment", "",
                  f"Peak disturbance at the UUT: {env['peak_angular_rate_dph']:.3g} deg/h, "
                  f"{env['peak_acceleration_mg']:.3g} mg.", ""]
    if "influence" in doc:
        lines += ["## Influence of the lab errors (estimated minus true-motion calibration)", "",
                  estimate_table({**doc["influence"], "truth": {}, "error": {}, "sigma": {}}),
                  ""]
    lines += ["## Figures", ""] + [f"![{f.stem}]({f.name})" for f in figures if f is not None]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
