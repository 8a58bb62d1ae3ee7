"""The scenario checks of `labtwin run`, all before any process starts: the file read once into
a Scenario (validate_scenario: rcl's reading, every started node's block, the cross-node rules),
and what a run takes from that value (its graph, the remaps, the recorder's mount, the schedule
file's copy, the disk it needs, whether it runs flat out)."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

from calibration_node.plan import resolve_schedule_file
from labtwin import diskspace
from labtwin.params import (
    COMMON,
    Param,
    ParameterError,
    load_scenario,
    sample_queue_depth,
    validate,
)
from labtwin.topics import IMU_DATA, RECORDER_NODE
from labtwin_cli.run_errors import RunError

# (package, executable, node name): consumers first so they are up before data flows.
RECORDER = ("lab_recorder", "recorder_node", RECORDER_NODE)
CALIBRATION = ("calibration_node", "calibration_node", "calibration_node")
IMU = ("imu_node", "imu_node", "imu_node")
TABLE = ("turntable_node", "turntable_node", "turntable_node")
LAB_ENV = ("lab_env_node", "lab_env_node", "lab_env_node")
DRIVER = ("acutrol_driver", "acutrol_driver", "acutrol_driver")
GRAPH = (RECORDER, CALIBRATION, IMU, TABLE, LAB_ENV)  # the twin
# The twin behind its controller (turntable_node.acl_server.enabled, wall time): the driver
# talks ACL to the twin's table and publishes /joint_states and the services in its place.
ACL_TWIN_GRAPH = (RECORDER, CALIBRATION, IMU, TABLE, DRIVER)
# The real lab: the real table through the driver, the user's own IMU driver on `imu_topic`.
REAL_LAB_GRAPH = (RECORDER, CALIBRATION, DRIVER)
# `labtwin run --view`: the live view in Foxglove, beside any graph (first: up before data).
VIEWER = ("lab_viewer", "viewer_node", "viewer_node")
# The runner's own section of a scenario: a block no node is named after, so rcl ignores it.
RUN_SECTION = "labtwin_run"
RUN_SCHEMA = {
    "graph": Param("str", "twin", "which nodes to start: twin (the digital twin; with "
                   "turntable_node.acl_server.enabled also the ACL driver) or real_lab (driver, "
                   "calibration and recorder only, on the environment's ROS domain)",
                   choices=("twin", "real_lab")),
    "imu_topic": Param("str", IMU_DATA, "the IMU driver's sensor_msgs/Imu topic (real_lab): "
                       "calibration and recorder are remapped to it"),
}


@dataclass(frozen=True)
class Scenario:
    """A scenario file read once, at the start of a run (validate_scenario): every check and
    the spawner take this value; none reads the file again."""

    path: Path
    doc: dict[str, dict]  # load_scenario's reading: {block: {param: value}}, `/**` merged in
    sections: dict[str, dict]  # validated: RUN_SECTION's values, then each started node's

    @property
    def nodes(self) -> list[str]:
        """The started nodes' names, in the order they start."""
        return [node for node in self.sections if node != RUN_SECTION]

    @property
    def graph(self) -> tuple[tuple[str, str, str], ...]:
        """The processes this scenario runs (graph_of)."""
        return graph_of(self.sections)


def schema_modules() -> dict:
    """node name -> its schema module (SCHEMA, optional OPEN_PREFIXES and validate_extra)."""
    import importlib

    return {node: importlib.import_module(f"{pkg}.schema")
            for pkg, _, node in (*GRAPH, DRIVER, VIEWER)}


def graph_of(scenario: dict[str, dict]) -> tuple[tuple[str, str, str], ...]:
    """The processes a scenario runs (RUN_SECTION.graph, turntable_node.acl_server.enabled)."""
    if scenario[RUN_SECTION]["graph"] == "real_lab":
        return REAL_LAB_GRAPH
    if scenario.get("turntable_node", {}).get("acl_server.enabled") is True:
        return ACL_TWIN_GRAPH
    return GRAPH


def validate_scenario(path: Path) -> Scenario:
    """The scenario file read once and every started node's block checked before any process
    starts, with the same rules (rcl's reading, each schema's validate_extra, the cross-node
    ones) the nodes apply; unknown node names refused, and blocks of nodes this graph does not
    start (a real lab has no imu_node). A ParameterError names the file."""
    try:
        doc = load_scenario(path)
        check_rcl_reading(path, doc)
        scenario = Scenario(path, doc, _validate_sections(path, doc))
        check_clock(scenario)
        check_consumer_windows(scenario)
    except ParameterError as exc:
        if str(path) in str(exc):
            raise
        raise ParameterError(f"{path}: {exc}") from None
    return scenario


def _validate_sections(path: Path, scenario: dict[str, dict]) -> dict[str, dict]:
    """RUN_SECTION's values, then each node's that the graph starts, in the order it does."""
    known = schema_modules()
    unknown = sorted(set(scenario) - set(known) - {"/**", RUN_SECTION})
    if unknown:
        raise ParameterError(f"{path}: unknown node section(s) {unknown}; known: "
                             f"{sorted([*known, RUN_SECTION])}")
    own = {k: v for k, v in scenario.get(RUN_SECTION, {}).items()
           if k in RUN_SCHEMA or k not in scenario["/**"]}  # without the merged `/**` values
    run_values = validate(RUN_SECTION, RUN_SCHEMA, own)
    checked = {RUN_SECTION: run_values}
    graph = graph_of({**scenario, RUN_SECTION: run_values})
    nodes = [node for _, _, node in graph]
    idle = sorted(set(scenario) & set(known) - set(nodes) - {VIEWER[2]})  # --view: any graph
    if idle:
        raise ParameterError(f"{path}: section(s) {idle} name nodes that graph "
                             f"'{run_values['graph']}' does not start (it starts {nodes})")
    if run_values["imu_topic"] != IMU_DATA and graph != REAL_LAB_GRAPH:
        raise ParameterError(f"{path}: {RUN_SECTION}.imu_topic = {run_values['imu_topic']!r} "
                             "applies to graph 'real_lab' only (the twin's IMU is on "
                             f"{IMU_DATA})")
    for node in nodes:
        module = known[node]
        values = validate(node, module.SCHEMA, scenario.get(node, scenario["/**"]),
                          getattr(module, "OPEN_PREFIXES", ()))
        if node == "calibration_node":
            values = resolve_schedule_file(values, path)
        if hasattr(module, "validate_extra"):
            module.validate_extra(values)
        checked[node] = values
    return checked


def check_rcl_reading(path: Path, scenario: dict[str, dict]) -> None:
    """The nodes read the file with rcl's parser, not PyYAML's YAML 1.1: a value the two
    read differently, or a file rcl refuses, is refused here (labtwin.rcl_yaml)."""
    from labtwin.rcl_yaml import rcl_mismatch

    mismatch = rcl_mismatch(path, scenario)
    if mismatch:
        raise ParameterError(mismatch)


def check_clock(scenario: Scenario) -> None:
    """One clock for the whole graph: with lab_env_node (the twin) every node runs on its
    /clock (use_sim_time true), without it (ACL twin, real lab) every node at wall time. A
    scenario without a `/**` block leaves use_sim_time false everywhere, so a twin scenario
    without `/**: {ros__parameters: {use_sim_time: true}}` is refused, never started."""
    path, nodes, checked = scenario.path, scenario.nodes, scenario.sections
    graph = checked[RUN_SECTION]["graph"]
    sim = "lab_env_node" in nodes
    wrong = [node for node in nodes if bool(checked[node]["use_sim_time"]) != sim]
    if not wrong:
        return
    if sim:
        raise ParameterError(f"{path}: {wrong[0]}.use_sim_time = false, but graph '{graph}' "
                             "runs on lab_env_node's /clock: set use_sim_time: true in the "
                             "scenario's `/**` block (without one every node runs at wall time)")
    raise ParameterError(f"{path}: {wrong[0]}.use_sim_time = true, but this graph has no clock "
                         f"master (it starts {nodes}): set use_sim_time: false")


def consumer_windows(scenario: Scenario) -> dict[str, int]:
    """Each flow-credit consumer's window in samples (its own schema's credit_window_samples);
    none without lab_env_node (no lockstep)."""
    checked = scenario.sections
    if "lab_env_node" not in checked:
        return {}
    from calibration_node.plan import checked_steps

    known = schema_modules()
    windows = {}
    if "recorder_node" in checked:
        windows["recorder_node"] = known["recorder_node"].credit_window_samples(
            checked["recorder_node"])
    if "calibration_node" in checked:
        values = checked["calibration_node"]
        windows["calibration_node"] = known["calibration_node"].credit_window_samples(
            values, checked_steps(values))
    return windows


def check_consumer_windows(scenario: Scenario) -> None:
    """Cross-node: each flow-credit consumer's window must fit lab_env_node's batch history,
    or lab_env_node refuses the first credit (lab_env_node.schema.check_consumer_windows)."""
    windows = consumer_windows(scenario)
    if windows:
        schema_modules()["lab_env_node"].check_consumer_windows(
            scenario.sections["lab_env_node"], windows)


def publisher_depths(scenario: Scenario) -> dict[str, dict[str, str]]:
    """Overrides for the per-sample publishers whose sample_topic_depth is 0 (auto): the
    depth the scenario's largest credit window needs (labtwin.params.sample_queue_depth), so a
    scenario that only sets sample_rate_hz (or credit_window_s) runs."""
    windows = consumer_windows(scenario)
    if not windows:
        return {}
    depth = str(sample_queue_depth(0, max(windows.values())))
    return {node: {"sample_topic_depth": depth} for node in ("imu_node", "turntable_node")
            if node in scenario.sections and scenario.sections[node]["sample_topic_depth"] == 0}


def check_seed(seed: int | None) -> None:
    """`--seed` within the range every node's `seed` parameter takes (params.COMMON), before
    anything starts: it is written into every node's parameters."""
    spec = COMMON["seed"]
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                             or not spec.low <= seed <= spec.high):
        raise ParameterError(f"--seed {seed!r} is out of range: expected an integer in "
                             f"[{spec.low:.0f}, {spec.high:.0f}] (every node's `seed`)")


# Bag bytes per sample of sample_rate_hz, all topics (measured: tiny.yaml's twin bag, 12.6 MB
# for 9529 samples; a real lab's bag has no truth topics, /imu/data and /joint_states only).
BAG_BYTES_PER_SAMPLE = {"twin": 1300, "real_lab": 600}


def check_disk_before(out: Path, scenario: Scenario, free: int | None = None) -> None:
    """Refuse a run that cannot fit in `free` bytes (default: what the disk of `out` has):
    the averaging windows alone (a lower bound of the bag: moves and settling come on top),
    plus the reserve the run stops at."""
    from calibration_node.plan import checked_steps

    calibration = scenario.sections["calibration_node"]
    window_s = sum(step.window_s for step in checked_steps(calibration))
    graph = scenario.sections[RUN_SECTION]["graph"]
    needed = (window_s * calibration["sample_rate_hz"] * BAG_BYTES_PER_SAMPLE[graph]
              + diskspace.RESERVE_BYTES)
    free = diskspace.free_bytes(out) if free is None else free
    if free < needed:
        raise RunError(f"disk full: {diskspace.mib(free)} free under {out}, the bag needs at "
                       f"least {diskspace.mib(needed)} ({window_s:g} s of averaging windows at "
                       f"{calibration['sample_rate_hz']:g} Hz, ~{BAG_BYTES_PER_SAMPLE[graph]} "
                       f"bytes per sample, and a {diskspace.mib(diskspace.RESERVE_BYTES)} "
                       "reserve)")


MOUNT = ("uut.mount_rpy_deg", "uut.lever_arm_m")


def recorder_mount(scenario: Scenario, node_overrides: dict[str, dict[str, str]]) -> None:
    """The UUT mount of the bag's TF (recorder_node.uut.*): the twin's true mount
    (turntable_node), on a real lab the calibration's assumed one; a recorder_node block
    that sets its own keeps it."""
    checked = scenario.sections
    source = "turntable_node" if "turntable_node" in checked else "calibration_node"
    own = scenario.doc.get("recorder_node", {})
    recorder = node_overrides.setdefault("recorder_node", {})
    for key in MOUNT:
        if key not in own and key not in recorder and source in checked:
            given = node_overrides.get(source, {}).get(key)
            values = checked[source][key] if given is None else yaml.safe_load(given)
            recorder[key] = str([float(v) for v in values])  # a ROS double array


def viewer_overrides(scenario: Scenario, node_overrides: dict[str, dict[str, str]],
                     port: int | None) -> None:
    """`labtwin run --view`: viewer_node's overrides, its `port` (None: the scenario's or the
    default) and the recorder's UUT mount and URDF (so the live view shows the bag's table),
    checked with the viewer's schema before anything starts (a ParameterError)."""
    from lab_viewer.schema import ROBOT_PARAMETERS, SCHEMA

    recorder = {**scenario.sections["recorder_node"],
                **{k: yaml.safe_load(v) for k, v in node_overrides["recorder_node"].items()}}
    viewer = node_overrides.setdefault(VIEWER[2], {})
    viewer.update({key: json.dumps(recorder[key]) for key in ROBOT_PARAMETERS})
    if port is not None:
        viewer["port"] = str(port)
    doc = scenario.doc
    validate(VIEWER[2], SCHEMA, {**doc.get(VIEWER[2], doc["/**"]),
                                 **{k: yaml.safe_load(v) for k, v in viewer.items()}})


def remaps(scenario: Scenario) -> dict[str, list[str]]:
    """A real lab's IMU topic: calibration and recorder read it as /imu/data (the bag keeps
    the calibration's names, so `labtwin calibrate` reads it as any other)."""
    topic = scenario.sections[RUN_SECTION]["imu_topic"]
    if topic == IMU_DATA:
        return {}
    return {node: [f"{IMU_DATA}:={topic}"] for node in ("calibration_node", "recorder_node")}


def keep_schedule_file(scenario: Scenario, out: Path) -> dict[str, str]:
    """The calibration node's schedule file for this run: its absolute path (the nodes find
    the file wherever it was found), and a relative one copied into the run directory at
    the same relative path next to the scenario copy, so `labtwin calibrate` of the bag finds
    it later from anywhere."""
    doc = scenario.doc
    given = doc.get("calibration_node", doc["/**"]).get("schedule_file") or ""
    found = scenario.sections["calibration_node"]["schedule_file"]
    if not given:
        return {}
    copy = out / given
    inside = not Path(given).is_absolute() and ".." not in Path(given).parts
    if inside and copy.resolve() != Path(found).resolve():
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(found, copy)
    return {"schedule_file": found}


def flat_out(scenario: Scenario, overrides: dict[str, dict[str, str]]) -> bool:
    """The graph runs as fast as it can: sim time, clock master not paced."""
    checked = scenario.sections
    if "lab_env_node" not in checked:  # a wall-time graph without the clock master
        return False
    pace = overrides.get("lab_env_node", {}).get("pace_rtf")
    pace = checked["lab_env_node"]["pace_rtf"] if pace is None else float(yaml.safe_load(pace))
    return bool(checked["lab_env_node"]["use_sim_time"]) and pace == 0.0
