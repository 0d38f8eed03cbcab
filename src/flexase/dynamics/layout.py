"""Sizes and slices of the state vector of the aeroelastic system (eq. 34):
``x = [q1 (N), q2 (Ne), qa (n_lag * Na), p (4), r (3)]``."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

__all__ = ["StateLayout"]


@dataclass(frozen=True)
class StateLayout:
    """Sizes and slices of the state vector."""

    n_modes: int
    n_elastic: int
    n_lag: int
    n_aero: int
    n_nodes: int

    @cached_property
    def q1(self) -> slice:
        return slice(0, self.n_modes)

    @cached_property
    def q2(self) -> slice:
        return slice(self.q1.stop, self.q1.stop + self.n_elastic)

    @cached_property
    def qa(self) -> slice:
        return slice(self.q2.stop, self.q2.stop + self.n_lag * self.n_aero)

    @cached_property
    def quat(self) -> slice:
        """Quaternion of the reference node (4)."""
        return slice(self.qa.stop, self.qa.stop + 4)

    @cached_property
    def pos(self) -> slice:
        """Position of the reference node (3) [m]."""
        return slice(self.quat.stop, self.quat.stop + 3)

    @cached_property
    def size(self) -> int:
        return self.pos.stop
