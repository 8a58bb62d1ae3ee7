"""Records every topic of the graph into a rosbag2 MCAP bag from serialized messages."""

from labtwin.early_signals import install

install("recorder_node")  # a Ctrl-C while importing ends the recorder cleanly (run_node)
