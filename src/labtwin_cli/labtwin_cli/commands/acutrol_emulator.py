"""`labtwin acutrol-emulator [SCENARIO] [--port N]`: the twin's table behind its ACUTROL3000
controller's protocol, standalone (no ROS): ACL over TCP on 127.0.0.1
(turntable_node.acl_params) over servos built from the scenario's `turntable_node` block
(limits, resolver / tracking / rate imperfections), validated as `labtwin run` validates it.

For developing and testing an ACL driver without the node graph. Prints
`ACL_SERVER listening on 127.0.0.1:<port>`, serves until Ctrl-C or SIGTERM, then prints
`ACL_STATS <json of the command counts>` and exits 0; a bad scenario or a busy port is one
error line and exit 2.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import Any

NAME = "acutrol-emulator"
HELP = "serve the twin's table over ACL on 127.0.0.1 like its ACUTROL3000 (no ROS)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO (optional: default limits, ideal table) and --port."""
    parser.add_argument("scenario", nargs="?",
                        help="scenario file: its turntable_node block sets the limits, the "
                        "imperfections and acl_server.* (default: the schema's defaults)")
    parser.add_argument("--port", type=int, metavar="N",
                        help="TCP port (default: the scenario's acl_server.port, 9878; "
                        "0 = ephemeral)")


def table_params(scenario: str | None) -> dict[str, Any]:
    """The turntable_node values of the scenario, checked as the runner checks them
    (labtwin.params.validate + schema.validate_extra); ParameterError names what is wrong."""
    from labtwin.params import load_scenario, validate
    from turntable_node import schema

    given: dict[str, Any] = {}
    if scenario is not None:
        loaded = load_scenario(scenario)
        given = loaded.get("turntable_node", loaded["/**"])
    values = validate("turntable_node", schema.SCHEMA, given,
                      getattr(schema, "OPEN_PREFIXES", ()))
    schema.validate_extra(values)
    return values


def main(args: argparse.Namespace) -> int:
    from labtwin.params import ParameterError
    from turntable_node import acl_grammar, acl_params, acl_tcp, config

    try:
        values = table_params(args.scenario)
        if args.port is not None and not 0 <= args.port <= 65535:
            raise ParameterError(f"--port {args.port}: expected 0..65535 (0 = ephemeral)")
        servos = config.servos_from_params(values)
        _, _, imperfections = config.build(values)
        server = acl_params.server_from_params(values, servos, imperfections, port=args.port)
        port = server.start()
    except (ParameterError, acl_tcp.AclServerError) as exc:
        print(f"labtwin acutrol-emulator: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    print(f"ACL_SERVER listening on {acl_grammar.HOST}:{port}", flush=True)
    try:
        while not stop.wait(0.2):  # short waits: the handler runs between them
            pass
    finally:
        server.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(f"ACL_STATS {json.dumps(server.command_counts, sort_keys=True)}", flush=True)
    return 0
