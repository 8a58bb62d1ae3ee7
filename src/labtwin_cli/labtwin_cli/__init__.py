"""The labtwin command: `labtwin run` starts the node graph; the other subcommands work offline."""

from labtwin.early_signals import exit_quietly

exit_quietly("labtwin", "labtwin: interrupted (Ctrl-C) before anything started")
