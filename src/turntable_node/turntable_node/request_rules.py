"""Which table requests turntable_node serves in which of its states (issue 18, item 10).

Any process on the ROS domain can call the /turntable/* services (docs/security.md), so the
twin, like acutrol_driver's lifecycle, answers a command only while it can carry it out and
refuses it otherwise with the reason in the response (never silence). Pure: no rclpy.

States: before the first foundation batch in sim time the clock stands at sample 0 and a
command takes effect there (the calibration node's first command is due then); running;
ended (end of stream, a signal, a refused foundation batch): no sample will follow, so a
command could never act; ACL server: the table is commanded over ACL only, no services.
"""

from __future__ import annotations

COMMANDS = ("move", "spin", "stop")
QUERIES = ("status",)
WAITING = "waiting for the first foundation batch"
RUNNING = "running"
ACL_SERVER = "serving over ACL"


def table_state(acl_server: bool, ended: str | None, started: bool) -> str:
    """The node's state for the request rules; `ended` is why it ended, None while not."""
    if acl_server:
        return ACL_SERVER
    if ended is not None:
        return ended
    return RUNNING if started else WAITING


def request_refusal(request: str, state: str) -> str | None:
    """Why `request` (COMMANDS or QUERIES) is refused in `state`; None if it is served.

    The wording follows acutrol_driver's ("acutrol_driver is inactive (not active): no
    table commands"). Status queries are answered in every state that serves at all."""
    if request not in COMMANDS + QUERIES:
        return f"unknown request '{request}': expected one of {', '.join(COMMANDS + QUERIES)}"
    if state == ACL_SERVER:
        return ("turntable_node serves the table over ACL (acl_server.enabled): "
                "no ROS table services")
    if request in QUERIES or state in (WAITING, RUNNING):
        return None
    return f"turntable_node is {state} (not running): no table commands"
