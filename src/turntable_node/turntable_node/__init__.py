"""AC3350 three-axis motion simulator: gimbal servos, services, joint states and true UUT motion."""

from labtwin.early_signals import install

install("turntable_node")  # a signal while importing: a clean end (run_node)
