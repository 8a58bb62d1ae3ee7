"""ROS 2 driver of the AC3350's ACUTROL3000 controller: ACL over pyvisa, a managed node."""

from labtwin.early_signals import install

install("acutrol_driver")  # a signal while importing: a clean end (run_node)
