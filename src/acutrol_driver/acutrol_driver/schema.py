"""Parameters of acutrol_driver (pure: the runner validates scenarios with it too).

The driver talks to a real controller on the host clock, so use_sim_time must stay false;
`seed` and `sample_rate_hz` (written into every node by the runner) are accepted and ignored.
"""

from typing import Any

from labtwin.params import PUBLISHER_QOS, Param, ParameterError

NODE = "acutrol_driver"

SCHEMA = {
    "resource": Param("str", "TCPIP0::127.0.0.1::9878::SOCKET",
                      "VISA resource of the ACUTROL3000: TCPIP0::<host>::9878::SOCKET, or "
                      "GPIB0::<n>::INSTR where a GPIB library is installed"),
    "axis_map": Param("int[]", [1, 2, 3], "controller axis number of the outer, middle, inner "
                      "gimbal (ASSUMED 1, 2, 3)", 1, 64, length=3),
    "max_rate_deg_s": Param("float[]", [0.0, 0.0, 0.0], "the lab's own rate limit per axis "
                            "outer, middle, inner, below the controller's (deg/s; 0 = the "
                            "controller's limit alone)", 0.0, 1e5, length=3),
    "poll_rate_hz": Param("float", 100.0, "rate of the state polls, each one /joint_states "
                          "message (Hz)", 1.0, 1000.0,
                          runtime="at once (the poll timer restarts)"),
    "reply_timeout_s": Param("float", 1.0, "wall time a reply may take before the link counts "
                             "as lost (s)", 0.01, 60.0),
    "reconnect_backoff_s": Param("float[]", [0.5, 10.0], "first and longest wait between "
                                 "reconnection attempts; doubles from the first (s)",
                                 0.01, 3600.0, length=2),
    "autostart": Param("bool", True, "walk to active by itself (configure, activate); false: "
                       "wait for lifecycle transitions"),
    "joint_states_qos": Param("str", "reliable_volatile", "QoS of /joint_states",
                              choices=PUBLISHER_QOS),
    "joint_states_depth": Param("int", 1000, "queue depth of /joint_states", 1, 1000000),
    "settle_position_tol_deg": Param("float", 0.01, "position tolerance of 'settled' (deg)",
                                     0.0, 10.0),
    "settle_rate_tol_deg_s": Param("float", 0.01, "rate tolerance of 'settled' and 'at rest' "
                                   "(deg/s)", 0.0, 10.0),
    "stop_timeout_s": Param("float", 30.0, "wall time the axes may take to come to rest on "
                            "deactivate (s)", 0.1, 600.0,
                            runtime="at the next controlled stop"),
    "frame_id": Param("str", "turntable_base", "header.frame_id of /joint_states"),
}


def validate_extra(values: dict[str, Any]) -> None:
    """Cross checks: host clock only, distinct integer axis numbers, a back-off pair in order."""
    if values["use_sim_time"]:
        raise ParameterError(f"{NODE}: use_sim_time = true is refused: the driver runs on the "
                             "host clock of a real controller (set use_sim_time: false)")
    axes = list(values["axis_map"])
    if any(a != int(a) for a in axes) or len(set(axes)) != len(axes):
        shown = [int(a) if a == int(a) else a for a in axes]
        raise ParameterError(f"{NODE}.axis_map = {shown}: expected three distinct integer axis "
                             "numbers (outer, middle, inner)")
    first, longest = values["reconnect_backoff_s"]
    if first > longest:
        raise ParameterError(f"{NODE}.reconnect_backoff_s = {values['reconnect_backoff_s']}: "
                             "the first wait exceeds the longest")
    if not values["resource"].strip():
        raise ParameterError(f"{NODE}.resource is empty: expected a VISA resource such as "
                             "TCPIP0::<host>::9878::SOCKET")
