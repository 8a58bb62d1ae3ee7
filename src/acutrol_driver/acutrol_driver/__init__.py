"""ROS 2 driver of the AC3350's ACUTROL3000 controller: ACL over pyvisa, a managed node."""
