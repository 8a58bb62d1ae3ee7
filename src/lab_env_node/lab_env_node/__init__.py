"""Sim clock master and laboratory environment (ground waves, foundation)."""

from labtwin.early_signals import install

install("lab_env_node")  # a signal while importing: a clean end (run_node)
