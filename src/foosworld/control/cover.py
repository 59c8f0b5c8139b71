"""Covering the goal mouth: where foosmen stand so their shadows hide the most of the goal.

A foosman at ``X_m`` between the ball at ``(X_b, Y_b)`` and the goal line ``X_g`` stops every
straight shot whose line passes within ``h`` of it (``h``: half its width plus the ball's
radius). Seen from the ball, its shadow on the goal line is centred at
``Y_b + k (Y_m − Y_b)`` and ``2 k h`` wide, with ``k = (X_b − X_g) / (X_b − X_m) ≥ 1``: the
nearer the man stands to the ball, the wider its shadow. Given the shadows already cast
(the rod playing the ball stands on the ball's line), each further rod takes the widest
part of the goal mouth still open: keeper and defence cover different parts of the goal
instead of the same line. Pure geometry in d_w, mirrored for the opponent by its caller.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def shadow_on_goal(
    ball_xy: Sequence[float] | np.ndarray, x_man: float, y_man: float, x_goal: float, half_width: float
) -> tuple[float, float]:
    """The interval of the goal line (Y from, to) a man at (x_man, y_man) hides from the ball."""
    xb, yb = float(ball_xy[0]), float(ball_xy[1])
    k = (xb - x_goal) / max(xb - x_man, 1e-6)
    c = yb + k * (y_man - yb)
    return c - k * half_width, c + k * half_width


def man_y_for_shadow(
    ball_xy: Sequence[float] | np.ndarray, x_man: float, centre_y_goal: float, x_goal: float
) -> float:
    """Y a man at ``x_man`` must stand at for his shadow to be centred at ``centre_y_goal``."""
    xb, yb = float(ball_xy[0]), float(ball_xy[1])
    k = (xb - x_goal) / max(xb - x_man, 1e-6)
    return yb + (centre_y_goal - yb) / k


def covered(goal: tuple[float, float], shadows: Sequence[tuple[float, float]]) -> float:
    """How much of the goal interval the shadows hide (d_w)."""
    return (goal[1] - goal[0]) - sum(b - a for a, b in open_gaps(goal, shadows))


def open_gaps(goal: tuple[float, float], shadows: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """Parts of the goal interval no shadow covers, widest first."""
    gaps = [goal]
    for lo, hi in shadows:
        nxt = []
        for a, b in gaps:
            if hi <= a or lo >= b:
                nxt.append((a, b))
                continue
            if lo > a:
                nxt.append((a, lo))
            if hi < b:
                nxt.append((hi, b))
        gaps = nxt
    return sorted(gaps, key=lambda g: g[0] - g[1])


def cover_y(
    ball_xy: Sequence[float] | np.ndarray,
    x_man: float,
    x_goal: float,
    goal: tuple[float, float],
    half_width: float,
    shadows: Sequence[tuple[float, float]],
    end: str = "middle",
) -> float:
    """Y for a man at ``x_man`` that hides the widest open part of the goal (its middle if all is hidden).

    A gap wider than the shadow gets the shadow at its end next to an existing shadow
    (no hole left between them); a narrower one is centred. A wider gap no shadow borders
    gets it in its middle, or flush with its ``end`` ("low" or "high" Y): the first of
    several rods covering the goal leaves one open part, not two, for the next.
    """
    gaps = open_gaps(goal, shadows)
    if not gaps:
        return man_y_for_shadow(ball_xy, x_man, 0.5 * (goal[0] + goal[1]), x_goal)
    a, b = gaps[0]
    xb = float(ball_xy[0])
    k = (xb - x_goal) / max(xb - x_man, 1e-6)
    w = 2 * k * half_width
    if b - a <= w:
        c = 0.5 * (a + b)
    elif any(abs(hi - a) < 1e-9 for _, hi in shadows):  # a shadow ends where the gap starts
        c = a + 0.5 * w
    elif any(abs(lo - b) < 1e-9 for lo, _ in shadows):
        c = b - 0.5 * w
    elif end == "low":
        c = a + 0.5 * w
    elif end == "high":
        c = b - 0.5 * w
    else:
        c = 0.5 * (a + b)
    return man_y_for_shadow(ball_xy, x_man, c, x_goal)
