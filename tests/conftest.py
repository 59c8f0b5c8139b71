"""Fixtures shared by every test folder; makes ``fakes`` (fakes of the seam) importable."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fakes import ManualClock  # noqa: E402


@pytest.fixture
def clock() -> ManualClock:
    """A clock that moves only when slept on, from t = 0."""
    return ManualClock()
