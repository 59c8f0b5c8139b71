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


# The longest test files first (CPU seconds measured in session 12, two workers), so that
# `make test` (xdist --dist loadfile --no-loadscope-reorder: files handed out in this order)
# never starts a long file last and leaves the other worker idle while it runs. The paper
# grid runs on two processes of its own: the other worker meanwhile takes all the rest.
LONGEST_FIRST = (
    "experiments/test_paper.py",  # the --quick grid: 30 calibrations + alignments, ~420 s CPU
    "experiments/test_generalize.py",  # ~55 s
    "runtime/test_play.py",  # ~54 s
    "offline/test_track.py",  # ~50 s: the clip (~7 s), its analysis (~14 s), `foosworld track` (~26 s)
    "calibration/test_pipeline.py",  # ~45 s
    "test_cli.py",  # ~16 s
    "recording/test_recording.py",  # ~15 s
    "vision/test_ball.py",  # ~13 s
    "sim/test_world.py",  # ~12 s
    "offline/test_real.py",  # ~10 s
    "sim/test_sim.py",  # ~10 s
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Files of :data:`LONGEST_FIRST` first, in its order; the others after, as collected."""
    here = Path(__file__).parent
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}

    def key(item: pytest.Item) -> int:
        try:
            return rank.get(item.path.relative_to(here).as_posix(), len(rank))
        except ValueError:  # a test outside tests/
            return len(rank)

    items.sort(key=key)  # stable: each file's tests stay together and in their order


@pytest.fixture
def clock():  # type: ignore[no-untyped-def]
    """A clock that moves only when slept on, from t = 0 (``fakes.ManualClock``)."""
    from fakes import ManualClock

    return ManualClock()
