"""A parameters file as the nodes will see it: read by rcl's own parser (no rclpy).

Every node gets its parameters from `--params-file` through rcl_yaml_param_parser (libyaml,
its own scalar rules), not through PyYAML. The two differ: `1_00` and `1:40` are integers to
YAML 1.1 but strings to rcl; `y`, `inf`, `nan` are strings to YAML 1.1 but a bool and doubles
to rcl; rcl refuses a list that mixes types, an alias, an empty value and an empty
`ros__parameters:` block. So the runner asks the same C library (through ctypes, the one
`librcl_yaml_param_parser.so` the nodes load) and compares (`rcl_mismatch`).
"""

from __future__ import annotations

import ctypes
import math
import os
import re
import sys
from pathlib import Path
from typing import Any


class _Allocator(ctypes.Structure):
    _fields_ = [("allocate", ctypes.c_void_p), ("deallocate", ctypes.c_void_p),
                ("reallocate", ctypes.c_void_p), ("zero_allocate", ctypes.c_void_p),
                ("state", ctypes.c_void_p)]


def _array(ctype: Any) -> type[ctypes.Structure]:
    return type(f"Array_{ctype.__name__}", (ctypes.Structure,),
                {"_fields_": [("values", ctypes.POINTER(ctype)), ("size", ctypes.c_size_t)]})


class _StringArray(ctypes.Structure):
    _fields_ = [("size", ctypes.c_size_t), ("data", ctypes.POINTER(ctypes.c_char_p)),
                ("allocator", _Allocator)]


_BoolArray, _IntArray, _DoubleArray = (_array(ctypes.c_bool), _array(ctypes.c_int64),
                                       _array(ctypes.c_double))


class _Variant(ctypes.Structure):
    _fields_ = [("bool_value", ctypes.POINTER(ctypes.c_bool)),
                ("integer_value", ctypes.POINTER(ctypes.c_int64)),
                ("double_value", ctypes.POINTER(ctypes.c_double)),
                ("string_value", ctypes.c_char_p),
                ("byte_array_value", ctypes.c_void_p),
                ("bool_array_value", ctypes.POINTER(_BoolArray)),
                ("integer_array_value", ctypes.POINTER(_IntArray)),
                ("double_array_value", ctypes.POINTER(_DoubleArray)),
                ("string_array_value", ctypes.POINTER(_StringArray))]


class _NodeParams(ctypes.Structure):
    _fields_ = [("parameter_names", ctypes.POINTER(ctypes.c_char_p)),
                ("parameter_values", ctypes.POINTER(_Variant)),
                ("num_params", ctypes.c_size_t), ("capacity_params", ctypes.c_size_t)]


class _Params(ctypes.Structure):
    _fields_ = [("node_names", ctypes.POINTER(ctypes.c_char_p)),
                ("params", ctypes.POINTER(_NodeParams)),
                ("num_nodes", ctypes.c_size_t), ("capacity_nodes", ctypes.c_size_t),
                ("allocator", _Allocator)]


class _ErrorString(ctypes.Structure):
    _fields_ = [("str", ctypes.c_char * 1024)]


class RclUnavailable(RuntimeError):
    """librcl_yaml_param_parser.so is not where the ROS prefix says (install incomplete)."""


class RclRefused(ValueError):
    """rcl's parser refuses the file: every node started with it would fail."""


_LIBS: tuple[ctypes.CDLL, ctypes.CDLL] | None = None


def _libs() -> tuple[ctypes.CDLL, ctypes.CDLL]:
    """(rcl_yaml_param_parser, rcutils) from the ROS prefix (the venv, or a sourced install)."""
    global _LIBS
    if _LIBS is None:
        prefixes = [*os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep), sys.prefix]
        for prefix in filter(None, prefixes):
            lib = Path(prefix) / "lib"
            if (lib / "librcl_yaml_param_parser.so").is_file():
                rcutils = ctypes.CDLL(str(lib / "librcutils.so"))
                parser = ctypes.CDLL(str(lib / "librcl_yaml_param_parser.so"))
                break
        else:
            raise RclUnavailable("librcl_yaml_param_parser.so not found under "
                                 f"{prefixes}: run `make install`")
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_get_error_string.restype = _ErrorString
        parser.rcl_yaml_node_struct_init.restype = ctypes.POINTER(_Params)
        parser.rcl_yaml_node_struct_init.argtypes = [_Allocator]
        parser.rcl_parse_yaml_file.restype = ctypes.c_bool
        parser.rcl_parse_yaml_file.argtypes = [ctypes.c_char_p, ctypes.POINTER(_Params)]
        parser.rcl_yaml_node_struct_fini.argtypes = [ctypes.POINTER(_Params)]
        _LIBS = (parser, rcutils)
    return _LIBS


def _value(v: _Variant) -> Any:
    """The one member rcl set (None: no value, e.g. an empty list)."""
    for name in ("bool_value", "integer_value", "double_value"):
        if getattr(v, name):
            return getattr(v, name)[0]
    if v.string_value is not None:
        return v.string_value.decode("utf-8", "replace")
    for name in ("bool_array_value", "integer_array_value", "double_array_value"):
        if getattr(v, name):
            arr = getattr(v, name)[0]
            return [arr.values[i] for i in range(arr.size)]
    if v.string_array_value:
        arr = v.string_array_value[0]
        return [arr.data[i].decode("utf-8", "replace") for i in range(arr.size)]
    return None


def parse_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """{node name as written ('/**', 'turntable_node', '/ns/node'): {dotted name: value}}, as
    rcl hands them to every node; RclRefused with rcl's own message (it names the line)."""
    parser, rcutils = _libs()
    params = parser.rcl_yaml_node_struct_init(rcutils.rcutils_get_default_allocator())
    try:
        if not parser.rcl_parse_yaml_file(str(path).encode(), params):
            message = rcutils.rcutils_get_error_string().str.decode("utf-8", "replace")
            rcutils.rcutils_reset_error()
            raise RclRefused(message.split(", at ")[0].strip())  # drop the C source location
        st = params[0]
        out: dict[str, dict[str, Any]] = {}
        for n in range(st.num_nodes):
            node = st.params[n]
            out[st.node_names[n].decode()] = {
                node.parameter_names[i].decode(): _value(node.parameter_values[i])
                for i in range(node.num_params)}
        return out
    finally:
        parser.rcl_yaml_node_struct_fini(params)


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        kinds = sorted({_kind(v) for v in value})
        return f"{'/'.join(kinds) or 'empty'} list"
    return "null" if value is None else type(value).__name__


def _same(ours: Any, theirs: Any) -> bool:
    if isinstance(ours, list) and isinstance(theirs, list):
        return len(ours) == len(theirs) and all(map(_same, ours, theirs))
    if _kind(ours) != _kind(theirs):
        return False
    if isinstance(ours, float) and math.isnan(ours):
        return math.isnan(theirs)
    return ours == theirs


def rcl_mismatch(path: str | Path, ours: dict[str, dict[str, Any]]) -> str | None:
    """The first parameter that `ours` (the runner's reading, {node: {name: value}} per
    section, `/**` under '/**') types or values differently from rcl, as one line naming the
    file, the parameter and both readings; or rcl's own refusal; None if they agree."""
    try:
        theirs = parse_file(path)
    except RclRefused as exc:
        where = key_at_line(path, _line_of(str(exc)))
        return (f"{path}: ROS 2's parameter-file parser (rcl) refuses "
                f"{where or 'it'}: {exc}")
    effective: dict[str, dict[str, Any]] = {}
    for name, values in theirs.items():  # `/**` first, then the node's own block wins
        if name != "/**":
            effective[name.lstrip("/")] = {**theirs.get("/**", {}),
                                           **effective.get(name.lstrip("/"), {}), **values}
    for node, values in ours.items():
        rcl_values = theirs.get("/**", {}) if node == "/**" else effective.get(
            node, theirs.get("/**", {}))
        for name, value in values.items():
            got = rcl_values.get(name)
            if name not in rcl_values or got is None:
                return (f"{path}: {node}.{name} = {value!r} has no value to ROS 2's parameter "
                        "parser (rcl; e.g. an empty list): leave it out")
            if not _same(value, got):
                return (f"{path}: {node}.{name} reads as {_kind(value)} {value!r} in YAML 1.1 "
                        f"but as {_kind(got)} {got!r} to ROS 2's parameter parser (rcl), "
                        "which every node uses: write it so both agree (e.g. 100 not 1_00, "
                        "all-float lists as 1.0, quotes for a string)")
    return None


def _line_of(message: str) -> int | None:
    match = re.search(r"line(?:_num)? (\d+)", message)
    return int(match.group(1)) if match else None


def key_at_line(path: str | Path, line: int | None) -> str | None:
    """The dotted `section.parameter` whose value is on (1-based) `line`, or whose key
    precedes it most closely, from the YAML events (iterative: no recursion, no aliases
    expanded); None where the file cannot be read that far."""
    import yaml

    if line is None:
        return None
    stack: list[list[Any]] = []  # per open container: [kind, its current key or None]
    found = None
    try:
        for event in yaml.parse(Path(path).read_text(errors="replace")):
            if event.start_mark.line + 1 > line:
                break
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                stack.append(["map" if isinstance(event, yaml.MappingStartEvent) else "seq",
                              None])
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)) and stack:
                stack.pop()
                if stack and stack[-1][0] == "map":
                    stack[-1][1] = None  # the parent's value is complete
            elif isinstance(event, (yaml.ScalarEvent, yaml.AliasEvent)) and stack:
                if stack[-1][0] == "map" and stack[-1][1] is None:
                    stack[-1][1] = getattr(event, "value", "*")
                    found = ".".join(str(k) for kind, k in stack
                                     if kind == "map" and k not in (None, "ros__parameters"))
                elif stack[-1][0] == "map":
                    stack[-1][1] = None
    except yaml.YAMLError:
        pass
    return found
