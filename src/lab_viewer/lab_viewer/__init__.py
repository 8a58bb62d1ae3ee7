"""Live view of a run in Foxglove: the graph's topics over Foxglove's WebSocket protocol."""

from labtwin.early_signals import install

install("viewer_node")  # a Ctrl-C while importing ends the viewer cleanly (run_node)
