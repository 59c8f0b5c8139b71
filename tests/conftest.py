"""Fixtures shared by every test folder; makes ``fakes`` (fakes of the seam) importable."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def clock():  # type: ignore[no-untyped-def]
    """A clock that moves only when slept on, from t = 0 (``fakes.ManualClock``)."""
    from fakes import ManualClock

    return ManualClock()
