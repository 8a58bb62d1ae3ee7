"""Subcommands of `labtwin` (one module or package each; see labtwin_cli.cli)."""
