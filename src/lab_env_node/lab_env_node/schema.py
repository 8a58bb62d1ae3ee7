"""Parameters of lab_env_node (pure: the runner validates scenarios with it too).

`environment.enabled: false` (default) is the motionless lab of the ideal scenarios. With it
true, every `environment.<key>` is a key of lab_env_node.environment's config (its module
docstring lists them with units, defaults and sources: soil.*, foundation.*, table.*,
ground.<source>.*, loads.walking.*, loads.unbalance.*); the graph's `seed` seeds it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from labtwin.params import Param, ParameterError, refuse_unknown

ENV_PREFIX = "environment."
OPEN_PREFIXES = (ENV_PREFIX,)

SCHEMA = {
    "batch_size": Param("int", 100, "samples per batch (and per /clock tick)", 1, 100000),
    "consumers": Param("str[]", ["calibration_node", "recorder_node"],
                       "nodes whose flow credit gates the clock (lockstep)"),
    "pace_rtf": Param("float", 0.0, "real-time factor to pace at (-; 0 runs flat out)", 0.0, 1e6),
    "batch_topic_depth": Param("int", 200, "queue depth of the batched streams", 10, 100000),
    "environment.enabled": Param("bool", False, "simulate ground waves, loads and the "
                                 "floating foundation (false: motionless lab)"),
}


def environment_config(values: dict[str, Any]) -> dict[str, Any] | None:
    """The validated LabEnvironment config of a parameter set, or None when disabled.
    ParameterError names the parameter, its value and what is allowed."""
    if not values.get("environment.enabled", False):
        check_names(values)  # a misspelt `environment.enable: true` must not pass unnoticed
        return None
    return checked_config(values)


def check_names(values: dict[str, Any]) -> None:
    """Unknown `environment.*` names refused with a "did you mean" even while the
    environment is disabled (the open prefix bypasses params.validate's own check)."""
    given = _environment_values(values)
    if given:  # the model (and scipy) only when there is something to check
        _refuse_unknown(given)


def _environment_values(values: dict[str, Any]) -> dict[str, Any]:
    """The `environment.*` values without the prefix, but for `environment.enabled`."""
    return {name[len(ENV_PREFIX):]: value for name, value in values.items()
            if name.startswith(ENV_PREFIX) and name != "environment.enabled"}


def _refuse_unknown(keys: Iterable[str]) -> None:
    from lab_env_node.environment import DEFAULTS

    refuse_unknown("lab_env_node", ENV_PREFIX, keys, sorted([*DEFAULTS, "enabled"]))


def checked_config(values: dict[str, Any]) -> dict[str, Any]:
    """The `environment.*` values as a validated LabEnvironment config (enabled or not)."""
    # Imported here: the model pulls in scipy, which a motionless lab never needs.
    from lab_env_node.environment import validate_config

    config = _environment_values(values)
    _refuse_unknown(config)
    config.setdefault("seed", values.get("seed", 0))
    try:
        return validate_config(config)
    except ValueError as exc:  # names the key without our prefix: put it back
        message = str(exc).replace("config key '", f"parameter '{ENV_PREFIX}")
        raise ParameterError(f"lab_env_node: {message}") from None


def validate_extra(values: dict[str, Any]) -> None:
    """Runner hook: the environment config is checked before any process starts."""
    environment_config(values)


def window_history_error(consumer: str, ahead: int, size: int, depth: int) -> str | None:
    """Why a consumer's credit window of `ahead` samples cannot be held for a subscriber
    that matches late (turntable <- foundation state, imu <- true UUT motion): it gets only
    the last batch_topic_depth batches (TRANSIENT_LOCAL), and until it has matched no consumer
    processes anything, so production stops one credit window in. None if it fits."""
    batches = -(-ahead // size) + 1  # a window that straddles block boundaries
    if batches <= depth:
        return None
    return (f"{consumer}'s credit window of {ahead} samples spans up to {batches} batches of "
            f"batch_size = {size}, more than batch_topic_depth = {depth} keeps for a "
            "subscriber that matches late: raise batch_topic_depth or batch_size, or shorten "
            "the consumer's credit_window_s")


def check_consumer_windows(values: dict[str, Any], windows: dict[str, int]) -> None:
    """Runner hook (before any process starts): every consumer's credit window (samples,
    from its own schema) fits this node's batch history, as on_credit checks at run time."""
    for consumer in values["consumers"]:
        if consumer in windows:
            error = window_history_error(consumer, windows[consumer], values["batch_size"],
                                         values["batch_topic_depth"])
            if error:
                raise ParameterError(f"lab_env_node: {error}")
