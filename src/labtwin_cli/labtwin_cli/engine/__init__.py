"""The in-process study engine (issue 26, item 4): one scenario run in one process, without
DDS, through the nodes' own pure cores, in the order and with the seeds the nodes use."""
