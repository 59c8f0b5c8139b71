"""The record of one loop step (METHOD §7, part 2): what the loop saw and did.

The play loop (:mod:`foosworld.runtime.play`) returns one :class:`Tick` per iteration;
the overlay (:mod:`foosworld.viz`), the offline tracker's annotations
(:mod:`foosworld.offline.annotate`) and the experiments read it. It lives apart so that
they need not import the loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foosworld.control.response import RodCommand
from foosworld.vision.ball.tracker import BallObservation


@dataclass(frozen=True)
class Tick:
    """What one iteration saw and did.

    ``time_s``: clock time at its start; ``ball``: the tracker's observation (pixels);
    ``ball_xy_dw`` / ``ball_v_dw_s``: the ball on the table (eq. 18–21) and its smoothed
    velocity, None when unknown; ``alphas``: encoder readings as α per rod (eq. 2);
    ``commands``: what was sent to each controlled rod; ``model_version``: the world model
    used for the whole iteration.
    """

    time_s: float
    ball: BallObservation
    ball_xy_dw: np.ndarray | None
    ball_v_dw_s: np.ndarray | None
    alphas: dict[str, float]
    commands: dict[str, RodCommand]
    model_version: int
