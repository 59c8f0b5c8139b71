"""Fakes of the seam (``foosworld.interfaces``) for tests that need neither MuJoCo nor hardware.

Importable from any test module (``tests/conftest.py`` puts this folder on ``sys.path``).
"""

from __future__ import annotations


class ManualClock:
    """Simulated time: moves only when slept on."""

    def __init__(self, t0: float = 0.0) -> None:
        self.t = t0

    def now(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.t += max(dt_s, 0.0)
