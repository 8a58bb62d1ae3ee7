"""The AC3350's three gimbals, one home: their names (as in /joint_states, the turntable's
parameters and the schedules), their order outer -> middle -> inner, and the axis each one
turns about in its parent frame (paper Figure 2 and eq (3): outer about z_t0, middle about
x_t3, inner about z_t2). The URDF (turntable_node/urdf/ac3350.urdf) says the same; a test
reads it and checks it against this module."""

from __future__ import annotations

NAMES = ("outer", "middle", "inner")
AXIS_INDEX = (2, 0, 2)  # the rotation axis of each gimbal in its parent frame: z, x, z
UNIT_AXES = tuple(tuple(1.0 if i == k else 0.0 for i in range(3)) for k in AXIS_INDEX)
# the two axes normal to each rotation axis, (u, v) in index order: a wobble tilts about them
TILT_AXES = tuple(tuple(i for i in range(3) if i != k) for k in AXIS_INDEX)
