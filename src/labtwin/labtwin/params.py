"""Parameter schemas and validation shared by the nodes and the runner (no rclpy).

A scenario is a plain ROS 2 parameters file: one `ros__parameters` block per node name, plus
an optional `/**` block for values every node reads (sample rate, seed, use_sim_time). Each
node declares a schema; values are checked before anything starts, and an error names the
node, the parameter, the value and what was expected.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


class ParameterError(ValueError):
    """A scenario value that is missing, misspelt, of the wrong type or out of range."""


@dataclass(frozen=True)
class Param:
    """One parameter: its type ('float', 'int', 'bool', 'str', 'float[]', 'int[]', 'str[]'),
    default, closed range [low, high] for numbers (None = unbounded), allowed choices, fixed
    length, and `runtime`: when a change of a running node takes effect (None: read-only,
    fixed when the node starts; labtwin.ros_params declares it so)."""

    kind: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None
    runtime: str | None = None

    def expected(self) -> str:
        parts = [self.kind]
        if self.length is not None:
            parts.append(f"of length {self.length}")
        if self.low is not None or self.high is not None:
            lo = "-inf" if self.low is None else f"{self.low:g}"
            hi = "inf" if self.high is None else f"{self.high:g}"
            parts.append(f"in [{lo}, {hi}]")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        return " ".join(parts)


# Publisher QoS profiles by name (labtwin.ros_common.named_qos builds them); a subscription
# may also say "auto" (adapt to the publishers discovered: ros_common.adapted_qos).
PUBLISHER_QOS = ("reliable_transient_local", "reliable_volatile", "best_effort")
SUBSCRIPTION_QOS = ("auto", *PUBLISHER_QOS)


def check_mode_block(node: str, values: dict[str, Any], block: dict[str, Param],
                     enabled: str, device: str) -> None:
    """A mode that runs on the host clock (`enabled`, e.g. hardware.enabled) needs
    use_sim_time false; the block's other values without it would be silently ignored, so
    they are refused (ParameterError naming the value)."""
    if values[enabled]:
        if values["use_sim_time"]:
            raise ParameterError(f"{node}.{enabled} = true needs use_sim_time = false (a real "
                                 f"{device} runs at wall time), got use_sim_time = true")
        return
    changed = [n for n, spec in block.items() if values[n] != spec.default]
    if changed:
        raise ParameterError(f"{node}.{changed[0]} = {values[changed[0]]!r} has no effect "
                             f"without {enabled} = true")


SEED_MAX = 2**31 - 1  # the largest seed a scenario may give (a 32-bit signed integer)

# Parameters every node accepts (the `/**` block of a scenario, or rclpy's own).
COMMON: dict[str, Param] = {
    "use_sim_time": Param("bool", False, "run on /clock from lab_env_node (scenarios: true)"),
    "sample_rate_hz": Param("float", 400.0, "sample rate of every stream (Hz)", 1.0, 10000.0),
    "seed": Param("int", 0, "seed of every random process", 0, SEED_MAX),
}


def _check_number(node: str, name: str, spec: Param, value: Any) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{node}.{name} = {value!r}: expected {spec.expected()}")
    if spec.kind == "int" and not isinstance(value, int):
        raise ParameterError(f"{node}.{name} = {value!r}: expected {spec.expected()}")
    if not math.isfinite(value):
        raise ParameterError(f"{node}.{name} = {value!r}: not a finite number, expected "
                             f"{spec.expected()}")
    if (spec.low is not None and value < spec.low) or (spec.high is not None and value > spec.high):
        raise ParameterError(f"{node}.{name} = {value!r} is out of range: expected "
                             f"{spec.expected()}")
    return float(value) if spec.kind.startswith("float") else value


def check_value(node: str, name: str, spec: Param, value: Any) -> Any:
    """Return the value coerced to the schema's type, or raise ParameterError naming it."""
    if spec.kind in ("float", "int"):
        return _check_number(node, name, spec, value)
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{node}.{name} = {value!r}: expected bool")
        return value
    if spec.kind == "str":
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise ParameterError(f"{node}.{name} = {value!r}: expected {spec.expected()}")
        return value
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ParameterError(f"{node}.{name} = {value!r}: expected {spec.expected()}")
    if spec.length is not None and len(value) != spec.length:
        raise ParameterError(f"{node}.{name} has {len(value)} values: expected {spec.expected()}")
    if spec.kind == "str[]":
        item = Param("str", "", spec.description, choices=spec.choices)
        return [check_value(node, f"{name}[{i}]", item, v) for i, v in enumerate(value)]
    item = Param("int" if spec.kind == "int[]" else "float", 0.0, spec.description, spec.low,
                 spec.high)
    return [_check_number(node, f"{name}[{i}]", item, v) for i, v in enumerate(value)]


def validate(node: str, schema: Mapping[str, Param], given: Mapping[str, Any],
             open_prefixes: tuple[str, ...] = ()) -> dict[str, Any]:
    """Check `given` against schema + COMMON; unknown names are refused (a misspelt
    parameter must not silently fall back to its default). Names under an open prefix are
    passed through for the node's own model to check. Returns all values with defaults."""
    full = {**COMMON, **schema}
    unknown = sorted(k for k in set(given) - set(full) if not k.startswith(open_prefixes))
    if unknown:
        hints = "; ".join(f"'{u}'{did_you_mean(u, full)}" for u in unknown)
        raise ParameterError(f"{node}: unknown parameter {hints}; known: {', '.join(sorted(full))}")
    out = {name: spec.default for name, spec in full.items()}
    for name, value in given.items():
        out[name] = check_value(node, name, full[name], value) if name in full else value
    return out


def closest(name: str, known: Iterable[str]) -> str | None:
    """The known name a misspelt one most probably means (difflib), or None."""
    import difflib

    match = difflib.get_close_matches(str(name), list(known), n=1, cutoff=0.6)
    return match[0] if match else None


def did_you_mean(name: str, known: Iterable[str], prefix: str = "") -> str:
    """The one wording of every "did you mean" labtwin prints: ` (did you mean
    '<prefix><closest>'?)` after a misspelt name, or "" when nothing known is close."""
    close = closest(name, known)
    return f" (did you mean '{prefix}{close}'?)" if close else ""


def refuse_unknown(node: str, prefix: str, keys: Iterable[str], known: Sequence[str]) -> None:
    """Names under an open prefix (`model.`, `environment.`: validate() passes them through
    for the node's model): the first one the model does not know is refused, with its "did
    you mean" and the known names."""
    for key in sorted(set(keys) - set(known)):
        raise ParameterError(f"{node}: unknown parameter '{prefix}{key}'"
                             f"{did_you_mean(key, known, prefix)}; "
                             f"known: {', '.join(prefix + k for k in known)}")


def flatten(block: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested YAML mappings become dotted ROS 2 parameter names (survey: {lat: 1} -> survey.lat)."""
    out: dict[str, Any] = {}
    for key, value in block.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


# Bounds of every YAML file the CLI and the nodes read (scenarios, schedules): a hostile or
# broken file is refused in milliseconds instead of exhausting the stack or the memory.
MAX_YAML_BYTES = 16 * 2**20
MAX_YAML_DEPTH = 64  # nested mappings / sequences (a scenario needs < 10)
MAX_YAML_NODES = 200_000  # nodes with every alias expanded (an alias bomb grows exponentially)


class _LimitError(yaml.composer.ComposerError):
    """A document over one of the bounds (its message says which and the limit)."""


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that refuses nesting deeper than MAX_YAML_DEPTH (PyYAML's composer recurses:
    50,000 levels would end in RecursionError) and documents whose size with every alias
    expanded exceeds MAX_YAML_NODES (the loader shares aliased nodes, but `flatten` and every
    consumer walk them once per reference)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._sizes: dict[int, int] = {}

    def compose_node(self, parent: Any, index: Any) -> Any:
        mark = self.peek_event().start_mark
        alias = self.check_event(yaml.AliasEvent)
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _LimitError(None, None, f"nested {self._depth} levels deep: expected "
                                  f"at most {MAX_YAML_DEPTH}", mark)
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if alias and id(node) not in self._sizes:
            raise _LimitError(None, None, "recursive alias (it refers to a node that contains "
                              "it): expected aliases of complete nodes", mark)
        size = self._sizes.setdefault(id(node), self._size(node))
        if size > MAX_YAML_NODES:
            raise _LimitError(None, None, f"{size} nodes with aliases expanded: expected at "
                              f"most {MAX_YAML_NODES} (an alias bomb?)", mark)
        return node

    def _size(self, node: yaml.Node) -> int:
        if isinstance(node, yaml.MappingNode):
            return 1 + sum(self._sizes[id(k)] + self._sizes[id(v)] for k, v in node.value)
        if isinstance(node, yaml.SequenceNode):
            return 1 + sum(self._sizes[id(v)] for v in node.value)
        return 1


class _ScenarioLoader(_BoundedLoader):
    """YAML 1.1 reads `10e6` (no dot, or no exponent sign) as a string; ROS 2's parameter
    parser reads it as a double. Resolve such plain scalars as floats too, as ROS does."""


_ScenarioLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def load_scenario(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameters file into {node_name: {param: value}} with `/**` merged in."""
    path = Path(path)
    doc = load_yaml(path, "scenario file", _ScenarioLoader)
    if not isinstance(doc, Mapping):
        raise ParameterError(f"scenario file {path}: expected a mapping of node names")
    common: dict[str, Any] = {}
    nodes: dict[str, dict[str, Any]] = {}
    for node, block in doc.items():
        if not isinstance(block, Mapping) or set(block) != {"ros__parameters"}:
            raise ParameterError(f"scenario file {path}: '{node}' must hold exactly one "
                                 "'ros__parameters' mapping")
        if not isinstance(block["ros__parameters"] or {}, Mapping):
            raise ParameterError(f"scenario file {path}: '{node}.ros__parameters' is a "
                                 f"{type(block['ros__parameters']).__name__}: expected a "
                                 "mapping of parameter names to values")
        params = flatten(block["ros__parameters"] or {})
        if node in ("/**", "**"):
            common.update(params)
        else:
            nodes[str(node).lstrip("/")] = params
    return {node: {**common, **params} for node, params in nodes.items()} | {"/**": common}


def dump_yaml(doc: Any, path: str | Path) -> Path:
    """Write `doc` to `path` atomically (a temporary file, then a rename): a reader never
    sees half a file. The parent directory is created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False))
    tmp.replace(path)
    return path


def load_yaml(path: str | Path, what: str, loader: type[yaml.SafeLoader] = _BoundedLoader,
              error: type[ParameterError] = ParameterError) -> Any:
    """The one way a labtwin YAML input file is read: UTF-8 only, bounded in size, depth and
    alias expansion (_BoundedLoader). Any problem raises `error` with one line naming the
    file, the line and column and what was expected."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} {path} does not exist" + (" (a directory)" if path.is_dir() else ""))
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise error(f"{what} {path} cannot be read: {exc.strerror}") from None
    if len(data) > MAX_YAML_BYTES:
        raise error(f"{what} {path} has {len(data)} bytes: expected at most {MAX_YAML_BYTES}")
    text = _utf8(data, f"{what} {path}", error)
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as exc:
        expected = "" if isinstance(exc, _LimitError) else ": the file is not valid YAML"
        raise error(f"{what} {path}:{_yaml_problem(exc, text)}{expected}") from None


def _utf8(data: bytes, where: str, error: type[ParameterError]) -> str:
    """The text of a file that must be UTF-8 (what rcl's parser reads), or one line naming
    the first bad byte by line and column."""
    for bom, name in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                      (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if data.startswith(bom):
            raise error(f"{where} is {name} (byte-order mark {bom.hex()}): expected UTF-8")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise error(f"{where}:{line}:{column}: byte 0x{data[exc.start]:02x} is not UTF-8 "
                    "text: expected a UTF-8 file") from None


def _yaml_problem(exc: yaml.YAMLError, text: str) -> str:
    """'line:column: problem (context)' of a PyYAML error, on one line (no caret lines)."""
    if isinstance(exc, yaml.reader.ReaderError):
        before = text[:exc.position]
        line, column = before.count("\n") + 1, exc.position - (before.rfind("\n") + 1) + 1
        code = ord(exc.character) if isinstance(exc.character, str) else exc.character
        return f"{line}:{column}: character U+{code:04X} is not allowed in YAML"
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or type(exc).__name__
        context = f" ({exc.context})" if exc.problem and exc.context else ""
        where = f"{mark.line + 1}:{mark.column + 1}" if mark else "?:?"
        return f"{where}: {' '.join(problem.split())}{context}"
    return "?:?: " + " ".join(str(exc).split())


# The flow-credit consumers' default window (calibration, recorder): 4 s at 400 Hz, in
# samples whatever the rate. A window of seconds lets the unread samples in every reader's
# DDS history grow with sample_rate_hz, and Fast DDS's cost per sample with them (at
# 1000-2000 Hz 1.3x per sample, the rate's samples/s a third lower: bench/sample_rates.py).
CREDIT_WINDOW_SAMPLES = 1600


def window_samples(window_s: float, rate_hz: float) -> int:
    """A window of `window_s` at `rate_hz` in samples (at least one)."""
    return max(1, round(window_s * rate_hz))


def credit_window(window_s: float, rate_hz: float) -> int:
    """A consumer's `credit_window_s` in samples: as set, or 0 (auto) CREDIT_WINDOW_SAMPLES
    at any rate (the one rule; the calibration node also keeps it within its shortest
    averaging window)."""
    return CREDIT_WINDOW_SAMPLES if window_s == 0 else window_samples(window_s, rate_hz)


def credit_step(window: int) -> int:
    """How far a consumer's processed samples move between two of its grants: half of its
    credit window of `window` samples (at least one). Half, not less: the calibration node
    advances its sequencer once per step, at a cost per advance beside the per-sample one
    (~0.2 ms; 331 advances per ideal.yaml run instead of 638), and the clock master stays
    half a window to a whole one ahead (bench/graph_rtf.py in A/B pairs: 2 to 7 points nearer
    the ceiling than with quarter steps)."""
    return max(1, window // 2)


def stepped_credit(processed: int, window: int) -> int:
    """The credit a consumer grants once it has processed `processed` samples: `processed +
    window` rounded down to a multiple of credit_step(window). Every consumer's credits land
    on the same grid, so the clock master's batches are whole steps rather than the slivers
    between two consumers' credits: half as many truth batches, and with them half the
    per-batch work in every node (the one rule: calibration_node, recorder_node)."""
    step = credit_step(window)
    return (processed + window) // step * step


def credit_due(processed: int, window: int) -> int:
    """The processed count at which stepped_credit(processed, window) next moves up."""
    step = credit_step(window)
    return stepped_credit(processed, window) + step - window


def queue_depth_for(window: int) -> int:
    """The least KEEP_LAST depth of a per-sample queue in front of a credit window of
    `window` samples: twice the window plus 10, so samples in flight are never overwritten
    before they are read (the one rule; docs/topics-and-qos.md)."""
    return 2 * window + 10


SAMPLE_QUEUE_DEPTH = 4000  # the least auto depth: 10 s at 400 Hz for a wall-time burst


def sample_queue_depth(depth: int, window: int) -> int:
    """`sample_topic_depth` as a node uses it: as set, or 0 (auto) queue_depth_for(window)
    but at least SAMPLE_QUEUE_DEPTH, so the queues follow a longer credit window upwards
    and never hold less than they did at 400 Hz."""
    return depth or max(SAMPLE_QUEUE_DEPTH, queue_depth_for(window))


def publisher_queue_depth(depth: int) -> int:
    """A per-sample publisher's depth (imu_node, turntable_node): as set, or 0 (auto) the depth
    for the default credit window, the same at any rate (the runner sets it from the
    scenario's largest consumer window: labtwin_cli.scenario_check.publisher_depths)."""
    return sample_queue_depth(depth, CREDIT_WINDOW_SAMPLES)


def check_window_fits_queue(node: str, window: int, depth: int) -> None:
    """A credit window of samples must fit the KEEP_LAST queues (queue_depth_for), or samples
    in flight could be overwritten before they are read. Only the twin's lockstep has credit
    windows: the node and the runner (through the node's schema.validate_extra) call this
    there, so the runner refuses what the node would. Depth 0 (auto) always fits."""
    if depth and queue_depth_for(window) > depth:
        raise ParameterError(f"{node}: credit_window_s covers {window} samples, but "
                             f"sample_topic_depth = {depth} holds fewer than 2 x {window} + 10: "
                             "shorten the window, deepen the queue, or leave "
                             "sample_topic_depth at 0 (auto)")
