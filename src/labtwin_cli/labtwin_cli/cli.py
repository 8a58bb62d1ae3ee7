"""The `labtwin` command. `run` is built in; every other subcommand is a module (or a package)
in labtwin_cli.commands with `NAME`, `HELP`, `add_arguments(parser)` and `main(args) -> int`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
import warnings

from labtwin import early_signals
from labtwin_cli import commands
from labtwin_cli.options import add_spec_argument


def _command_modules() -> list:
    return [importlib.import_module(f"{commands.__name__}.{m.name}")
            for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_")]


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    parser = argparse.ArgumentParser(prog="labtwin", description="Inertial-lab digital twin")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario through the node graph end to end")
    run.add_argument("scenario", help="scenario file (a ROS 2 parameters file)")
    run.add_argument("--out", help="output directory (default runs/<scenario>-<time>)")
    run.add_argument("--seed", type=int, help="seed of every random process")
    add_spec_argument(run, "also write the calibration certificate (RUN/certificate.*)")
    run.add_argument("--view", action="store_true",
                     help="also serve a live view to Foxglove (docs/live-view.md)")
    run.add_argument("--view-port", type=int, metavar="PORT",
                     help="the live view's port (default 8765; implies --view)")
    handlers = {}
    for module in _command_modules():
        module.add_arguments(sub.add_parser(module.NAME, help=module.HELP))
        handlers[module.NAME] = module.main
    return parser, handlers


def _one_line_warnings(command: str) -> None:
    """Warnings the commands raise for the user (labtwin.bag_types.BagWarning: a damaged chunk
    skipped) as one line each, `labtwin <command>: warning: ...`, not Python's two-line form
    with the source line."""
    def show(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
        print(f"labtwin{command}: warning: {message}", file=file or sys.stderr)

    warnings.showwarning = show


def main(argv: list[str] | None = None) -> int:
    """Ctrl-C (or a SIGTERM) in any phase of any command: one line and exit 130, never a
    traceback (a command that has started something, `labtwin run`, stops it first and says
    so). Every import happens first, while labtwin_cli's import-time handlers still end the
    command at once (early_signals): a KeyboardInterrupt raised inside an extension's import
    comes out as something else (numpy: ImportError "could not import module datetime")."""
    parser, handlers = build_parser()
    from labtwin_cli.runner import main_run

    early_signals.INTERRUPTS.clear()
    for signum in early_signals.STOP_SIGNALS:  # a `kill` stops a command as Ctrl-C does
        signal.signal(signum, early_signals.interrupt)
    command = ""
    try:
        args = parser.parse_args(argv)
        command = f" {args.command}"
        _one_line_warnings(command)
        if args.command == "run":
            return main_run(args.scenario, args.out, args.seed, args.spec,
                            args.view or args.view_port is not None, args.view_port)
        return handlers[args.command](args)
    except KeyboardInterrupt:
        pass
    except Exception:
        if not early_signals.interrupted():  # else the interrupt in another form
            raise
    print(f"labtwin{command}: interrupted (Ctrl-C)", file=sys.stderr)
    return 130


if __name__ == "__main__":
    sys.exit(main())
