"""Parameters as ROS sees them: every schema entry (labtwin.params.Param) declared once with
an rcl_interfaces ParameterDescriptor (description, type, range, read_only, constraints), the
scenario's values checked against the schema first, and runtime sets either applied (the few
a node lists as mutable) or refused. Only rclpy's public API is used.

Why read_only is the rule: a node builds its models, queues and timers from its parameters
once; a `ros2 param set` that succeeds while changing nothing would lie. rclpy refuses a set
of a read-only parameter itself, with the reason 'Trying to set a read-only parameter: NAME.'.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ListParametersResult,
    ParameterDescriptor,
    SetParametersResult,
)
from rcl_interfaces.srv import ListParameters
from rclpy.node import Node
from rclpy.parameter import Parameter

from labtwin.params import COMMON, Param, ParameterError, check_value, did_you_mean, validate

# Declared by rclpy itself (TimeSource, TypeDescriptionService): never re-declared here.
RCLPY_OWN_PARAMETERS = ("use_sim_time", "start_type_description_service")
INT64 = (-(2**63), 2**63 - 1)

TYPES = {"float": Parameter.Type.DOUBLE, "int": Parameter.Type.INTEGER,
         "bool": Parameter.Type.BOOL, "str": Parameter.Type.STRING,
         "float[]": Parameter.Type.DOUBLE_ARRAY, "int[]": Parameter.Type.INTEGER_ARRAY,
         "str[]": Parameter.Type.STRING_ARRAY}

OnChange = Callable[[str, Any], None]


def descriptor(spec: Param) -> ParameterDescriptor:
    """The ROS descriptor of one schema entry. `spec.runtime` (when a runtime change takes
    effect) makes it writable; without it the parameter is read-only. ROS ranges exist for
    scalars only: an array's element range and length go into additional_constraints."""
    d = ParameterDescriptor(description=spec.description, type=TYPES[spec.kind].value,
                            read_only=spec.runtime is None)
    constraints = [spec.expected()]
    if spec.kind == "float" and (spec.low is not None or spec.high is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.low is None else float(spec.low),
            to_value=math.inf if spec.high is None else float(spec.high), step=0.0)]
    elif spec.kind == "int" and (spec.low is not None or spec.high is not None):
        d.integer_range = [IntegerRange(
            from_value=INT64[0] if spec.low is None else int(spec.low),
            to_value=INT64[1] if spec.high is None else int(spec.high), step=1)]
    elif spec.kind.endswith("[]") and (spec.low is not None or spec.high is not None):
        constraints[0] = constraints[0].replace(" in [", ", each value in [")
    constraints.append(f"changeable at runtime: {spec.runtime}" if spec.runtime
                       else "read-only: fixed when the node starts")
    d.additional_constraints = "; ".join(constraints)
    return d


def open_descriptor(prefix: str) -> ParameterDescriptor:
    """An open-prefix parameter (environment.*, model.*): checked by the node's own model,
    which names its keys and units; read-only like the rest (rclpy infers the type)."""
    return ParameterDescriptor(
        description=f"a key of the model configured through '{prefix}*' (see the node's "
        "schema.py for its unit and meaning)", read_only=True,
        additional_constraints="checked by the node's model at start; read-only: fixed when "
        "the node starts")


def given_parameters(node: Node) -> dict[str, Any]:
    """What the node was started with: rclpy declares every override (params file, -p,
    parameter_overrides) when the node is created with
    automatically_declare_parameters_from_overrides, so the public list shows them all."""
    listed: ListParametersResult = node.list_parameters([], ListParameters.Request.DEPTH_RECURSIVE)
    names = [n for n in listed.names if n != "start_type_description_service"]
    return {p.name: p.value for p in node.get_parameters(names)}


def _declare(node: Node, name: str, kind: str, value: Any, desc: ParameterDescriptor) -> None:
    """Declare with the checked value. rclpy infers an empty list's type as a byte array,
    so an empty list is declared by type, set, then given its read-only flag."""
    if node.has_parameter(name):  # declared from an override, with an empty descriptor
        node.undeclare_parameter(name)
    if isinstance(value, list) and not value:
        node.declare_parameter(name, TYPES[kind], _copy(desc, read_only=False),
                               ignore_override=True)
        node.set_parameters([Parameter(name, TYPES[kind], [])])
        node.set_descriptor(name, _copy(desc))
        return
    node.declare_parameter(name, value, desc, ignore_override=True)


def _copy(desc: ParameterDescriptor, **changes: Any) -> ParameterDescriptor:
    fields = {f: getattr(desc, f) for f in desc.get_fields_and_field_types()}
    return ParameterDescriptor(**{**fields, **changes})


def runtime_changes(schema: Mapping[str, Param]) -> dict[str, str]:
    """The parameters a running node honours (name -> when a change takes effect): those
    whose schema entry says `runtime`; every other one is read-only."""
    return {name: spec.runtime for name, spec in {**COMMON, **schema}.items() if spec.runtime}


def declare_all(node: Node, schema: Mapping[str, Param], open_prefixes: tuple[str, ...] = ()
                ) -> dict[str, Any]:
    """Check the node's overrides against schema + COMMON (unknown names refused with a
    'did you mean', labtwin.params.validate), then declare every parameter with its
    descriptor and checked value. Returns the values."""
    full = {**COMMON, **schema}
    values = validate(node.get_name(), schema, given_parameters(node), open_prefixes)
    for name, value in values.items():
        if name in RCLPY_OWN_PARAMETERS:
            continue
        if name in full:
            _declare(node, name, full[name].kind, value, descriptor(full[name]))
        else:  # under an open prefix: keep the value and its type as given
            prefix = next(p for p in open_prefixes if name.startswith(p))
            node.undeclare_parameter(name)
            node.declare_parameter(name, value, open_descriptor(prefix),
                                   ignore_override=True)
    if "use_sim_time" in full:  # rclpy's TimeSource owns it; the node reads it once
        node.set_descriptor("use_sim_time", descriptor(full["use_sim_time"]))
    return values


def apply_runtime_sets(node: Node, values: dict[str, Any], schema: Mapping[str, Param],
                       mutable: Mapping[str, str], on_change: OnChange | None = None) -> None:
    """Runtime sets of the writable parameters: checked against the schema (choices, NaN,
    the range rclpy already checks) before they are accepted, then written into `values`
    (the dict the node reads) and handed to `on_change`. Read-only ones never get here:
    rclpy refuses them first, naming the parameter."""
    full = {**COMMON, **schema}

    def check(parameters: list[Parameter]) -> SetParametersResult:
        for p in parameters:
            if p.name in mutable:
                try:
                    check_value(node.get_name(), p.name, full[p.name], p.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def apply(parameters: list[Parameter]) -> None:
        for p in parameters:
            if p.name in mutable:
                value = check_value(node.get_name(), p.name, full[p.name], p.value)
                values[p.name] = value
                node.get_logger().info(f"parameter {p.name} = {value!r} ({mutable[p.name]})")
                if on_change is not None:
                    on_change(p.name, value)

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(apply)


def hint_unknown_sets(node: Node, known: Mapping[str, Param]) -> None:
    """A runtime set of an undeclared name: rclpy refuses it ('Invalid access to undeclared
    parameter(s)', without the name in 7.1.6); the node's log says which and what it is
    probably meant to be. A pre-set callback sees the request before that check."""
    def hint(parameters: list[Parameter]) -> list[Parameter]:
        for p in parameters:
            if not node.has_parameter(p.name):
                node.get_logger().warning(f"refused a set of the unknown parameter "
                                          f"'{p.name}'{did_you_mean(p.name, known)}")
        return parameters

    node.add_pre_set_parameters_callback(hint)


def read_parameters(node: Node, schema: Mapping[str, Param], open_prefixes: tuple[str, ...] = (),
                    on_change: OnChange | None = None) -> dict[str, Any]:
    """Validate, declare with descriptors, and accept runtime sets of the parameters whose
    schema entry says when a change takes effect (`Param.runtime`); every other parameter
    is read-only. The returned dict is the node's live view: a runtime set updates it
    before `on_change(name, value)`."""
    values = declare_all(node, schema, open_prefixes)
    hint_unknown_sets(node, {**COMMON, **schema})
    mutable = runtime_changes(schema)
    if mutable:
        apply_runtime_sets(node, values, schema, mutable, on_change)
    return values
