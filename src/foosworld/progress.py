"""Progress lines for long work (calibration, games, tracking a video).

Every long-running function takes a ``progress`` callback of type :data:`Progress`; the
command line passes :func:`stamped`, which prints each message with the seconds since the
command started, so a user sees that it is working and where the time goes.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

Progress = Callable[[str], None]


def stamped(quiet: bool = False, stream: TextIO | None = None) -> Progress:
    """A :data:`Progress` that prints ``[  12.3 s] message`` to ``stream`` (stdout by default).

    ``quiet`` (e.g. ``--json``, whose stdout is the result) swallows every message.
    """
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=stream or sys.stdout, flush=True)

    return say
