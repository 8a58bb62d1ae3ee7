"""The AC3350's three gimbals, one home: their names (as in /joint_states, the turntable's
parameters and the schedules), their order outer -> middle -> inner, and the axis each one
turns about in its parent frame (paper Figure 2 and eq (3): outer about z_t0, middle about
x_t3, inner about z_t2). The URDF (turntable_node/urdf/ac3350.urdf) says the same; a test
reads it and checks it against this module. `PerGimbal`: a value per gimbal, in that order."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar

NAMES = ("outer", "middle", "inner")
AXIS_INDEX = (2, 0, 2)  # the rotation axis of each gimbal in its parent frame: z, x, z
UNIT_AXES = tuple(tuple(1.0 if i == k else 0.0 for i in range(3)) for k in AXIS_INDEX)
# the two axes normal to each rotation axis, (u, v) in index order: a wobble tilts about them
TILT_AXES = tuple(tuple(i for i in range(3) if i != k) for k in AXIS_INDEX)
T = TypeVar("T")


@dataclass(frozen=True)
class PerGimbal(Generic[T]):
    """One value per gimbal, fields in NAMES order (positional construction follows it): the
    home of every three-gimbal container. A subclass names its per-axis type `ideal`, which
    fills every axis not given (None): the axis without that kind of error."""

    outer: T = None  # type: ignore[assignment]
    middle: T = None  # type: ignore[assignment]
    inner: T = None  # type: ignore[assignment]
    ideal: ClassVar[Callable[[], Any]]

    def __post_init__(self) -> None:
        for name in NAMES:
            if getattr(self, name) is None:
                object.__setattr__(self, name, self.ideal())

    @property
    def axes(self) -> tuple[T, T, T]:
        """The three values in NAMES order."""
        return (self.outer, self.middle, self.inner)
