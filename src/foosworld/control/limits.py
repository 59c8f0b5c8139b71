"""What a table's rod motors can do: slide speed and acceleration limits.

A rod's slide is driven by a motor with a top speed and a peak acceleration; both bound
how far a foosman can move before a ball arrives. They are a property of the table (its
motors and drivers), so they are configured per table. The defaults are those of a real
motorised table (0.7–1.0 m/s, 3–4 m/s²: we take the upper ends); the simulator's own
drives allow :data:`SIM_FAST` unless told otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RodLimits:
    """Slide limits of the controlled rods: top speed (m/s) and acceleration (m/s²)."""

    speed_m_s: float = 1.0
    accel_m_s2: float = 4.0

    def __post_init__(self) -> None:
        if not (self.speed_m_s > 0 and self.accel_m_s2 > 0):
            raise ValueError(
                f"rod limits must be positive, got {self.speed_m_s} m/s and {self.accel_m_s2} m/s²"
            )

    def travel_time_s(self, distance_m: float) -> float:
        """Time to move ``distance_m`` from rest to rest (bang-bang, speed-capped)."""
        d = abs(distance_m)
        v, a = self.speed_m_s, self.accel_m_s2
        d_ramp = v * v / a  # accelerate to v and brake from it
        if d <= d_ramp:
            return 2.0 * math.sqrt(d / a)
        return 2.0 * v / a + (d - d_ramp) / v

    def reach_m(self, time_s: float) -> float:
        """How far a rod at rest can get (and stop) within ``time_s`` (inverse of travel_time_s)."""
        t = max(time_s, 0.0)
        v, a = self.speed_m_s, self.accel_m_s2
        if t <= 2.0 * v / a:
            return a * t * t / 4.0
        return v * v / a + v * (t - 2.0 * v / a)

    def as_dict(self) -> dict[str, float]:
        return {"speed_m_s": self.speed_m_s, "accel_m_s2": self.accel_m_s2}


REAL_TABLE = RodLimits(1.0, 4.0)
"""A real motorised table's rods (upper ends of 0.7–1.0 m/s and 3–4 m/s²)."""

SIM_FAST = RodLimits(2.0, 30.0)
"""The simulator's drives before limits were a table setting (faster than real motors)."""

NAMED_LIMITS = {"real": REAL_TABLE, "fast": SIM_FAST}


def parse_limits(text: str) -> RodLimits:
    """``real``, ``fast`` or ``SPEED,ACCEL`` (m/s, m/s²) → :class:`RodLimits` (ValueError: what to write)."""
    if text in NAMED_LIMITS:
        return NAMED_LIMITS[text]
    try:
        v, a = (float(p) for p in text.split(","))
    except ValueError:
        raise ValueError(
            f"rod limits {text!r}: write 'real', 'fast' or SPEED,ACCEL in m/s and m/s² (e.g. 1.0,4.0)"
        ) from None
    return RodLimits(v, a)
