"""Fakes for the hardware tests: a motor driver on a pseudo-terminal and a manual clock."""

from __future__ import annotations

import os

import pytest

from foosworld.hardware.fake_driver import FakeMotorDriver


class ManualClock:
    """Simulated time: moves only when slept on."""

    def __init__(self, t0: float = 0.0) -> None:
        self.t = t0

    def now(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.t += max(dt_s, 0.0)


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock()


@pytest.fixture
def device():
    """A fake foosworld motor driver (protocol 1) on a pty; four rods with walls."""
    if not hasattr(os, "openpty"):
        pytest.skip("pseudo-terminals need a POSIX system")
    dev = FakeMotorDriver(speed_counts_s=40000.0)
    yield dev
    dev.close()
