"""Rod response (METHOD §6): which foosman meets the ball, and the α and angle for its rod.

Pure decisions over the world model: no clocks, no hardware. For each controlled rod,
the foosmen whose workspace (eq. 25) holds the ball's Y qualify; of those, the one
nearest the ball now is chosen and the rod's α is set so that foosman's Y equals the
ball's. A ball behind the rod (X < X_wb) makes the rod turn its foosmen up so a shot
from behind passes; a ball in front within reach (X_wb ≤ X ≤ X_wf) is kicked.

Beyond the original: with a ball velocity the Y to align with is where the ball will
cross the rod (reflected off the side walls), not where it is now — at 3 m/s a ball
travels 3 cm between two 100 Hz frames.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from foosworld.topology import Workspace, men_y
from foosworld.world import WorldModel

ANGLE_UP_RAD = -math.pi / 2  # feet lifted backwards (towards our goal), out of the ball's way
ANGLE_KICK_RAD = math.pi / 3  # feet swung forwards, towards +X
ANGLE_BLOCK_RAD = 0.0  # hanging straight down


@dataclass(frozen=True)
class RodCommand:
    """What one controlled rod should do now."""

    role: str
    alpha: float
    angle_rad: float
    man: int | None  # index on the rod of the foosman meeting the ball, None if none can
    action: str  # "block", "kick", "up" or "hold"


def fold_into_width(y_dw: float) -> float:
    """Reflect a straight-line Y off the side walls at 0 and 1 (d_w)."""
    y = math.fmod(y_dw, 2.0)
    if y < 0:
        y += 2.0
    return 2.0 - y if y > 1.0 else y


def intercept_y(ball_xy: np.ndarray, ball_v: np.ndarray | None, x_rod: float, horizon_s: float) -> float:
    """Y at which the ball reaches ``x_rod`` within ``horizon_s``, else its current Y (d_w)."""
    x, y = float(ball_xy[0]), float(ball_xy[1])
    if ball_v is None:
        return y
    vx, vy = float(ball_v[0]), float(ball_v[1])
    if abs(vx) < 1e-6:
        return y
    t = (x_rod - x) / vx
    if not 0.0 < t <= horizon_s:
        return y
    return fold_into_width(y + vy * t)


def _alpha_for(ws: Workspace, y: float, world: WorldModel) -> float:
    s = world.ratios.stroke(ws.role)
    return min(max((y - (ws.y_left)) / s, 0.0), 1.0) if s > 0 else 0.0


def respond(
    world: WorldModel,
    ball_xy: np.ndarray,
    alphas_now: Mapping[str, float],
    ball_v: np.ndarray | None = None,
    horizon_s: float = 0.5,
) -> dict[str, RodCommand]:
    """Commands for every controlled rod given the ball's table position (d_w).

    Parameters
    ----------
    world : the current model (workspaces, ratios).
    ball_xy : (2,) ball centre (X, Y) in d_w.
    alphas_now : current α of each controlled rod (from the encoders).
    ball_v : (2,) ball velocity in d_w/s, if known; the rod aligns with the intercept.
    horizon_s : how far ahead an intercept is trusted.
    """
    out: dict[str, RodCommand] = {}
    x_ball = float(ball_xy[0])
    for rod in world.layout.controlled:
        ws_rod = [w for w in world.workspaces if w.role == rod.role]
        x_rod = ws_rod[0].x
        y = intercept_y(ball_xy, ball_v, x_rod, horizon_s)
        now_y = men_y(
            float(alphas_now.get(rod.role, 0.5)),
            world.ratios.stroke(rod.role),
            world.ratios.spacing(rod.role),
            rod.n_men,
        )
        holding = [w for w in ws_rod if w.holds_y(y)]
        if holding:
            chosen = min(holding, key=lambda w: abs(now_y[w.man] - y))
        else:  # a dead spot or beyond the keeper's stoppers: get as close as the stroke allows
            chosen = min(ws_rod, key=lambda w: min(abs(w.y_left - y), abs(w.y_right - y)))
        alpha = _alpha_for(chosen, y, world)
        front, back = chosen.x_front, chosen.x_back
        if x_ball < back:
            angle, action = ANGLE_UP_RAD, "up"
        elif x_ball <= front:
            angle, action = ANGLE_KICK_RAD, "kick"
        else:
            angle, action = ANGLE_BLOCK_RAD, "block"
        out[rod.role] = RodCommand(rod.role, alpha, angle, chosen.man if holding else None, action)
    return out
