"""Parameters of lab_env_node (pure: the runner validates scenarios with it too).

`environment.enabled: false` (default) is the motionless lab of the ideal scenarios. With it
true, every `environment.<key>` is a key of lab_env_node.environment's config (its module
docstring lists them with units, defaults and sources: soil.*, foundation.*, table.*,
ground.<source>.*, loads.walking.*, loads.unbalance.*); the graph's `seed` seeds it.
"""

from __future__ import annotations

import difflib
from typing import Any

from labtwin.params import Param, ParameterError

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
        return None
    return checked_config(values)


def checked_config(values: dict[str, Any]) -> dict[str, Any]:
    """The `environment.*` values as a validated LabEnvironment config (enabled or not)."""
    # Imported here: the model pulls in scipy, which a motionless lab never needs.
    from lab_env_node.environment import DEFAULTS, validate_config

    config = {name[len(ENV_PREFIX):]: value for name, value in values.items()
              if name.startswith(ENV_PREFIX) and name != "environment.enabled"}
    for key in sorted(set(config) - set(DEFAULTS)):
        close = difflib.get_close_matches(key, list(DEFAULTS), n=1, cutoff=0.6)
        hint = f" (did you mean '{ENV_PREFIX}{close[0]}'?)" if close else ""
        raise ParameterError(f"lab_env_node: unknown parameter '{ENV_PREFIX}{key}'{hint}; "
                             f"known: {', '.join(ENV_PREFIX + k for k in sorted(DEFAULTS))}")
    config.setdefault("seed", values.get("seed", 0))
    try:
        return validate_config(config)
    except ValueError as exc:  # names the key without our prefix: put it back
        message = str(exc).replace("config key '", f"parameter '{ENV_PREFIX}")
        raise ParameterError(f"lab_env_node: {message}") from None


def validate_extra(values: dict[str, Any]) -> None:
    """Runner hook: the environment config is checked before any process starts."""
    environment_config(values)
