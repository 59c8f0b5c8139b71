"""Fakes for the hardware tests: a motor driver on a pseudo-terminal (the clock: tests/conftest.py)."""

from __future__ import annotations

import os

import pytest

from foosworld.hardware.fake_driver import FakeMotorDriver


@pytest.fixture
def device():
    """A fake foosworld motor driver (protocol 1) on a pty; four rods with walls."""
    if not hasattr(os, "openpty"):
        pytest.skip("pseudo-terminals need a POSIX system")
    dev = FakeMotorDriver(speed_counts_s=40000.0)
    yield dev
    dev.close()
