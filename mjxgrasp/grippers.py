"""Gripper records (the suction cup; the parallel jaw follows with the scenes)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._checks import positive_number

__all__ = ["SuctionCup"]


@dataclass(frozen=True)
class SuctionCup:
    """A single suction cup on a straight tool.

    Defaults describe a common 20 mm bellows cup on a vacuum ejector.

    Attributes:
      diameter: outer lip diameter in metres (> 0). Also the pruning distance between
        candidates (seed 002).
      vacuum: pressure difference across the sealed cup in Pa (ambient minus cup);
        60 kPa is a typical ejector level. The pull limit is ``vacuum * area``.
      lip_tolerance: metres the surface under the rim may deviate from the rim plane and
        still seal (the lip's compliance); a 3 mm bellows lip seals on a sphere of radius
        down to about r^2 / (2 * 3 mm) (17 mm for this cup).
      column_height: metres of free space required along the approach above the cup
        (the cup, its bellows and the tool flange).
    """

    diameter: float = 0.02
    vacuum: float = 60_000.0
    lip_tolerance: float = 0.003
    column_height: float = 0.10

    def __post_init__(self):
        for name in ("diameter", "vacuum", "lip_tolerance", "column_height"):
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))

    @property
    def radius(self) -> float:
        """Lip radius in metres."""
        return 0.5 * self.diameter

    @property
    def area(self) -> float:
        """Sealed area in square metres."""
        return math.pi * self.radius ** 2

    @property
    def max_pull(self) -> float:
        """Largest normal pull in newtons the vacuum can hold: ``vacuum * area``."""
        return self.vacuum * self.area
