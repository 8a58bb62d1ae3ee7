"""The labtwin command: `labtwin run` starts the node graph; the other subcommands work offline."""

from labtwin.early_signals import exit_quietly

exit_quietly("labtwin", "labtwin_cli", "labtwin")  # scripts/labtwin starts `-m labtwin_cli`
