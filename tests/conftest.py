"""Fixtures shared by every test folder; makes ``fakes`` (fakes of the seam) importable."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

if os.environ.get("PYTEST_XDIST_WORKER"):
    # One test worker per core (make test): each worker's libraries then use one thread, or
    # their thread pools (OpenBLAS, OpenCV, Mesa's software renderer) wait spinning on each
    # other's cores. Child processes (CLI runs, experiment jobs) inherit it.
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
    import cv2

    cv2.setNumThreads(1)


@pytest.fixture
def clock():  # type: ignore[no-untyped-def]
    """A clock that moves only when slept on, from t = 0 (``fakes.ManualClock``)."""
    from fakes import ManualClock

    return ManualClock()
