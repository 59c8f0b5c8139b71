"""Rod response (METHOD §6): which foosman meets the ball, and the α and angle for its rod.

Pure decisions over the world model: no clocks, no hardware. For each controlled rod,
the foosmen whose workspace (eq. 25) holds the ball's Y qualify; of those, the one
nearest the ball now is chosen and the rod's α is set so that foosman's Y equals the
ball's. A ball behind the rod (X < X_wb) makes the rod turn its foosmen up so a shot
from behind passes; a ball in front within reach (X_wb ≤ X ≤ X_wf) is kicked.

Beyond the original: with a ball velocity the Y to align with is where the ball will
cross the rod (reflected off the side walls), not where it is now — at 3 m/s a ball
travels 3 cm between two 100 Hz frames. And a kick swings the feet forward and holds
them up: against a shot coming at our goal, or a ball already behind the rod's axis,
that opens the way the hanging feet would close, so with ``guard`` such a rod hangs its
men (blocks) instead.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from foosworld.control.cover import cover_y, covered, shadow_on_goal
from foosworld.topology import RodSpec, Workspace, men_y, reach_offsets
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
    # "block", "kick", "up", "hold" (the play loop: "look", "spare", "aside"; runtime.strike: "aim", ...)
    action: str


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


def goal_mouth_dw(world: WorldModel) -> tuple[float, float]:
    """Y range (d_w) of our goal mouth a ball's centre can pass through.

    The keeper's stroke spans the goal: at its wall stops its foosman stands at the posts,
    so the mouth is the keeper's stroke plus about a ball radius either side.
    """
    g = 0.5 * world.ratios.s_k + world.ball_radius_dw
    return 0.5 - g, 0.5 + g


def respond(
    world: WorldModel,
    ball_xy: np.ndarray,
    alphas_now: Mapping[str, float],
    ball_v: np.ndarray | None = None,
    horizon_s: float = 0.5,
    *,
    cover: bool = True,
    shot_speed_dw_s: float = 0.5,
    guard: bool = True,
    cover_held: bool = True,
) -> dict[str, RodCommand]:
    """Commands for every controlled rod given the ball's table position (d_w).

    Each rod between the ball and our goal decides in turn, from the ball towards the goal:

    * a ball moving towards our goal faster than ``shot_speed_dw_s`` (a shot) is met
      where it will cross the rod (:func:`intercept_y`);
    * otherwise the rod nearest behind the ball (the one to play it) stands on the ball's
      line (METHOD §6), and with ``cover`` each further rod covers the widest part of the
      goal mouth the rods before it leave open (:mod:`foosworld.control.cover`): keeper and
      defence do not stand on the same line;
    * with ``cover_held``, a ball the opponent holds (within its men's reach,
      :func:`held_by_opponent`: a shot is coming, not ours to play) is covered by every
      rod in front of it, the first one included: standing on the ball's line wastes the
      widest shadow on a part of the field outside the goal when the ball is off-centre;
    * rods with the ball behind them follow its Y and turn their men up.

    Parameters
    ----------
    world : the current model (workspaces, ratios).
    ball_xy : (2,) ball centre (X, Y) in d_w.
    alphas_now : current α of each controlled rod (from the encoders).
    ball_v : (2,) ball velocity in d_w/s, if known; a shot is met at its intercept.
    horizon_s : how far ahead an intercept is trusted.
    cover : cover the goal with the rods behind the one playing the ball.
    shot_speed_dw_s : slower balls are played where they are, not intercepted.
    guard : a rod facing a shot, or with the ball behind its axis, blocks instead of
        kicking (METHOD §6 kicks whatever is within reach).
    cover_held : cover the goal with every rod in front of a ball the opponent holds.
    """
    x_ball = float(ball_xy[0])
    shooting = ball_v is not None and float(ball_v[0]) < -shot_speed_dw_s
    rods = sorted(world.layout.controlled, key=lambda rod: -rod.index)  # from the far end towards our goal
    if cover and cover_held and not shooting and held_by_opponent(world, x_ball):
        # Nobody of ours can play it: every rod between it and our goal covers. Of the two
        # ways the first can leave one open part (flush with either post), the one hiding
        # more of the goal, then the one moving the rods less. (The rods behind the ball
        # do the same either way: they are decided once.)
        d_r = world.ratios.d_r
        front = [rod for rod in rods if rod.index * d_r < x_ball]
        behind = [rod for rod in rods if rod.index * d_r >= x_ball]
        plans = [
            _respond_once(world, front, ball_xy, alphas_now, ball_v, horizon_s, True, guard, False, end)
            for end in ("low", "high")
        ]
        best = dict(max(plans, key=lambda p: (round(p[1], 4), -p[2]))[0])
        args = (ball_xy, alphas_now, ball_v, horizon_s, True, guard, False, "middle")
        best.update(_respond_once(world, behind, *args)[0])
    else:
        best = _respond_once(
            world, rods, ball_xy, alphas_now, ball_v, horizon_s, cover, guard, shooting, "middle"
        )[0]
    return {rod.role: best[rod.role] for rod in world.layout.controlled}


def held_by_opponent(world: WorldModel, x_ball: float) -> bool:
    """Is the ball within reach (along X) of an opponent rod, with a rod of ours in front of it?

    The opponent's men face our goal (−X): a foot reaches ``d_f1`` in front of its rod's axis
    and ``d_f2`` behind it (eq. 25, mirrored). Opposing feet at neighbouring rods almost
    touch (invariant 7), so no ball is in both teams' reach; a still ball half a rod spacing
    in front of one of our rods (METHOD §8, Table VI) is in neither.
    """
    r = world.ratios
    if not any(rod.index * r.d_r < x_ball for rod in world.layout.controlled):
        return False
    d_f1, d_f2 = reach_offsets(r, world.ball_radius_dw)
    return any(-d_f1 <= x_ball - rod.index * r.d_r <= d_f2 for rod in world.layout.opponent)


def _respond_once(
    world: WorldModel,
    rods: Sequence[RodSpec],
    ball_xy: np.ndarray,
    alphas_now: Mapping[str, float],
    ball_v: np.ndarray | None,
    horizon_s: float,
    cover: bool,
    guard: bool,
    shooting: bool,
    end: str,
) -> tuple[dict[str, RodCommand], float, float]:
    """One pass over ``rods``, far end first (see :func:`respond`).

    Returns the commands, how much of the goal the rods in front of the ball hide and how
    far their slides travel (d_w).

    ``end`` other than "middle": the ball is the opponent's, so the first rod in front of it
    covers too (flush with that end of the goal) instead of standing on its line.
    """
    out: dict[str, RodCommand] = {}
    x_ball, y_ball = float(ball_xy[0]), float(ball_xy[1])
    ball = (x_ball, y_ball)  # plain floats: the geometry below is scalar
    r = world.ratios
    goal = goal_mouth_dw(world)
    x_goal = -0.5 * r.d_r  # the end wall, half a rod spacing behind the keeper
    half_width = 2.0 * world.ball_radius_dw  # half a foosman (invariant 8) plus the ball's radius
    shadows: list[tuple[float, float]] = []
    owner_seen = end != "middle"
    first_cover = True
    travel = 0.0
    for rod in rods:
        x_rod = rod.index * r.d_r
        s, dlt = r.stroke(rod.role), r.spacing(rod.role)
        a_now = float(alphas_now.get(rod.role, 0.5))
        # men_y in plain floats (the same two roundings per man): numpy per element costs more here
        now_y = [a_now * s + dlt] if rod.n_men == 1 else [a_now * s + j * dlt for j in range(rod.n_men)]
        in_front = x_rod < x_ball
        if shooting and in_front:
            y = intercept_y(ball_xy, ball_v, x_rod, horizon_s)
        elif in_front and not owner_seen:
            owner_seen = True
            y = intercept_y(ball_xy, ball_v, x_rod, horizon_s)
        elif in_front and cover:
            y = cover_y(ball, x_rod, x_goal, goal, half_width, shadows, end if first_cover else "middle")
            first_cover = False
        else:
            y = y_ball if not in_front else intercept_y(ball_xy, ball_v, x_rod, horizon_s)
        cmd = command_for_y(world, rod.role, y, now_y, x_ball, guard=guard, incoming=shooting)
        if in_front:
            y0 = cmd.alpha * s + (dlt if rod.n_men == 1 else 0.0)  # men_y, in plain floats
            for j in range(rod.n_men):
                shadows.append(shadow_on_goal(ball, x_rod, y0 + j * dlt, x_goal, half_width))
            travel += abs(cmd.alpha - a_now) * s
        out[rod.role] = cmd
    return out, covered(goal, shadows), travel


BALL_CENTRE_SLACK = 4.0 / (3.0 * math.pi)
"""How far (in ball radii) the visible centre of a partly hidden ball can lie from its true
centre: a half disc's centroid is ``4 r / (3π)`` from its centre. A turn that would strike the
ball back is looked for this far either side of where the ball is seen."""


def first_push_x(dx: float, from_rad: float, to_rad: float, d_h: float, r_b: float) -> float | None:
    """The X part of the push (unit length) a turning foot first gives a ball, or None if they do not meet.

    Eq. 25's geometry, in the plane across the rod: a man's leg is the segment from the axis to
    the foot's tip, ``d_h`` long (it reaches the field); turned by φ (0 hanging, > 0 forwards)
    it points along ``(sin φ, −cos φ)``. The ball's centre lies ``dx`` along X from the axis
    and ``d_h − r_b`` below it. Turning from ``from_rad`` to ``to_rad``, the leg meets the
    ball where it first comes within ``r_b`` of its centre: with its side (the push is
    along the turn, ``±(cos φ, sin φ)``) where the centre's foot on the leg's line lies
    within the leg, else with its tip (the push is from the tip to the centre). So a foot
    lowered forwards from behind strikes a ball just behind the axis forwards, but one it
    meets with its tip, near the edge of its arc, down and backwards.
    """
    if from_rad == to_rad:
        return None
    cz = -(d_h - r_b)
    dist = math.hypot(dx, cz)
    if dist <= r_b:
        return None  # no room: the ball would be inside the rod
    phi_c = math.atan2(dx, d_h - r_b)  # the leg's angle pointing at the ball's centre
    forward = to_rad > from_rad
    sign = 1.0 if forward else -1.0
    side = math.asin(r_b / dist)
    if math.sqrt(dist * dist - r_b * r_b) <= d_h:
        phi = phi_c - sign * side  # the side of the leg meets the ball
        hit = min(from_rad, to_rad) <= phi <= max(from_rad, to_rad)
        return sign * math.cos(phi) if hit else None
    kappa = (d_h * d_h + dist * dist - r_b * r_b) / (2.0 * d_h * dist)
    if kappa >= 1.0:
        return None  # beyond the tip's circle
    phi = phi_c - sign * math.acos(kappa)  # the tip meets the ball
    if not min(from_rad, to_rad) <= phi <= max(from_rad, to_rad):
        return None
    push = (dx - d_h * math.sin(phi), cz + d_h * math.cos(phi))
    return push[0] / math.hypot(*push)


def beside_ball_dw(r_b: float) -> float:
    """How far along Y a man stands from the ball when his turning foot passes beside it (d_w):
    a foot and the ball side by side (two ball radii), and the seen centre's slack."""
    return 2.0 * r_b + BALL_CENTRE_SLACK * r_b


def turn_strikes_ball_back(
    world: WorldModel,
    role: str,
    from_rad: float,
    to_rad: float,
    alpha: float,
    ball_xy: np.ndarray | None,
) -> bool:
    """Would turning rod ``role``'s men from ``from_rad`` to ``to_rad`` strike the ball towards our goal?

    The push of the first contact (:func:`first_push_x`) points to −X: turned up backwards
    (:data:`ANGLE_UP_RAD`) over a ball just behind the rod, lowered from a kick over a ball
    just in front of it, or lowered from behind onto a ball the tip meets near the edge of
    its arc (within :attr:`WorldModel.swing_reach_dw`), and only with a man at the ball's Y.
    The ball is taken anywhere within :data:`BALL_CENTRE_SLACK` radii of where it is seen
    (a ball half hidden behind the goal's edge or a foot is seen off its centre). Every rod
    is asked: the keeper's back-strikes go into our goal (turned up, it struck a ball
    trickling behind it in; lowered when the ball was lost, its kicked-up foot swept a ball
    lying in front of it in; lowered from up, its men pushed a ball far behind it over the
    line), and another rod's go through the keeper's reach faster than it moves (the
    defence, winding up for a strike from a kick that had missed, struck the ball in front
    of it at 4 m/s into our goal). What to do instead is the caller's: :func:`clear_of_ball_alpha`.
    """
    if ball_xy is None or from_rad == to_rad:
        return False
    rod = world.layout.rod("controlled", role)
    r, r_b = world.ratios, world.ball_radius_dw
    slack = BALL_CENTRE_SLACK * r_b
    dx = float(ball_xy[0]) - rod.index * r.d_r
    if abs(dx) >= world.swing_reach_dw + slack:
        return False
    ys = men_y(alpha, r.stroke(role), r.spacing(role), rod.n_men)
    if float(np.min(np.abs(ys - float(ball_xy[1])))) > beside_ball_dw(r_b):
        return False
    for x in (dx - slack, dx, dx + slack):
        push = first_push_x(x, from_rad, to_rad, r.d_h, r_b)
        if push is not None and push < 0.0:
            return True
    return False


def is_last_rod(world: WorldModel, role: str) -> bool:
    """Is ``role`` the controlled rod with none of ours behind it (the keeper)?"""
    return world.layout.rod("controlled", role).index == min(c.index for c in world.layout.controlled)


def clear_of_ball_alpha(world: WorldModel, role: str, alpha_now: float, y_ball: float) -> float:
    """The α nearest ``alpha_now`` at which no man of rod ``role`` stands at the ball's Y.

    A man is clear of the ball when his Y is further than :func:`turn_strikes_ball_back`
    looks (:func:`beside_ball_dw`): his foot then turns beside it. Each man is tried on either
    side of the ball, 5 % beyond that; where the stroke allows no such α (a dead spot's
    edge), the nearest wall is taken.
    """
    r = world.ratios
    rod = world.layout.rod("controlled", role)
    s, dlt = r.stroke(role), r.spacing(role)
    clear = beside_ball_dw(world.ball_radius_dw)
    y0 = men_y(0.0, s, dlt, rod.n_men)  # the men's Y at α = 0
    best: float | None = None
    for y_man in y0:
        for side in (-1.0, 1.0):
            a = min(max((y_ball + side * 1.05 * clear - float(y_man)) / s, 0.0), 1.0)
            ys = men_y(a, s, dlt, rod.n_men)
            if float(np.min(np.abs(ys - y_ball))) >= clear and (
                best is None or abs(a - alpha_now) < abs(best - alpha_now)
            ):
                best = a
    if best is None:
        return 0.0 if alpha_now < 0.5 else 1.0
    return best


def command_for_y(
    world: WorldModel,
    role: str,
    y: float,
    now_y: Sequence[float] | np.ndarray,
    x_ball: float,
    *,
    guard: bool = False,
    incoming: bool = False,
) -> RodCommand:
    """The command putting a foosman of rod ``role`` at ``y`` (d_w), the nearest that can; angle by ball X.

    ``now_y`` (n,) are the rod's foosmen's Y now. A ball behind the rod turns its men up,
    within its reach (eq. 25) kicks, in front of it hangs them to block. With ``guard``
    a ball within reach is kicked only if it is in front of the rod's axis and not a shot
    coming at our goal (``incoming``); else the men hang and block it.
    """
    ws_rod = world.workspaces_by_role[role]
    holding = [w for w in ws_rod if w.holds_y(y)]
    if holding:
        chosen = min(holding, key=lambda w: abs(now_y[w.man] - y))
    else:  # a dead spot or beyond the keeper's stoppers: get as close as the stroke allows
        chosen = min(ws_rod, key=lambda w: min(abs(w.y_left - y), abs(w.y_right - y)))
    alpha = _alpha_for(chosen, y, world)
    if x_ball < chosen.x_back:
        angle, action = ANGLE_UP_RAD, "up"
    elif x_ball <= chosen.x_front and not (guard and (incoming or x_ball < chosen.x)):
        angle, action = ANGLE_KICK_RAD, "kick"
    else:
        angle, action = ANGLE_BLOCK_RAD, "block"
    return RodCommand(role, alpha, angle, chosen.man if holding else None, action)
