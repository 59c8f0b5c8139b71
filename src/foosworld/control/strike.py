"""Offence: an aimed strike through a gap in the opponent's rods (issue 13, point 4).

Beyond METHOD §6, whose rod response kicks whatever is within a foot's reach (eq. 25)
straight ahead. Here a still (or slow) ball within reach of one of our rods is struck
towards the opponent's goal through a gap its men leave:

1. **The gaps.** Seen from the ball, every opponent foosman between it and the goal line
   ``X_g = d_l + d_r/2`` hides an interval of that line (:func:`~foosworld.control.cover.shadow_on_goal`:
   centre ``Y_b + k (Y_m − Y_b)``, width ``2 k h``, ``k = (X_g − X_b)/(X_m − X_b)``, ``h`` half a
   foosman plus the ball's radius). What the shadows leave of the goal mouth a ball's
   centre can pass through (the keeper's stroke ``s_k`` is the goal's width, invariant 6:
   ``0.5 ± (s_k/2 − r_b)``) are the gaps; the widest is aimed at, in its middle.
2. **The foot's contact.** A foot's face is flat and swings about the rod (table Y): hit
   squarely, the ball leaves along +X. To send it at an angle θ the foot meets it with its
   side edge: the contact normal, from the edge to the ball's centre, makes
   ``sin θ = e / r_b`` with ``e`` how far the ball's centre lies beyond the edge along Y.
   So the foosman stands at ``Y_m = Y_b − sign(θ) (w_f/2 + r_b sin|θ|)`` (``w_f`` the foot's
   width), which sets the rod's α (``Y = α s + j δ``, METHOD §3) — the rod's lateral
   position is the aim.
3. **The strike is the rod's rotation**: the men are first turned back (``wind_rad``, the
   feet up behind the rod, clear of the ball), the rod slides to the aim, then turns
   forward through the ball to ``follow_rad`` at the hinge's top speed (the motor's
   limit), braking into a small angle so the foot's face is near vertical when it meets
   the ball (a face tilted up lifts it).

Pure geometry and decisions in d_w; the run-time sequencing is :mod:`foosworld.runtime.strike`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from foosworld.control.cover import open_gaps, shadow_on_goal
from foosworld.control.limits import REAL_TABLE, RodLimits
from foosworld.topology import RodSpec, reach_offsets
from foosworld.world import WorldModel


@dataclass(frozen=True)
class StrikeSettings:
    """How our rods strike (per table: the foot's width is not a topology ratio)."""

    foot_over_ball: float = 2.0 / 3.0  # foot width over ball diameter (METHOD §8: feet 2 cm, ball 3 cm)
    # feet turned back before the strike, and where the strike turns them to: the hinge
    # brakes into that angle, so the foot meets the ball near vertical; swung on through
    # (to 1.2 rad) its face is tilted up at the contact and lifts the ball into the goal's
    # crossbar (measured on the simulated foot: 3-6 cm rises against 1-3 cm)
    wind_rad: float = -0.6
    follow_rad: float = 0.3
    max_angle_rad: float = 0.6  # steeper contacts on the edge lose too much speed (and aim)
    slow_dw_s: float = 0.5  # a ball slower than this is ours to aim (0.32 m/s on a 64 cm table)
    stay_s: float = 0.2  # ... if it will still be in the strike window this much later (rolling)
    trap_dw_s: float = 1.2  # a ball rolling in slower than this is trapped, not kicked (0.77 m/s)
    wind_s: float = 0.06  # time for the wind-up (40 rad/s, 2000 rad/s²: a radian in ~45 ms)
    strike_s: float = 0.12  # the strike command is held this long, then the rod response resumes
    max_aim_s: float = 0.6  # aiming longer than this: strike at the best there is
    aligned_dw: float = 0.002  # the aiming foosman within this of its Y (1.3 mm on 64 cm)
    target_step_dw: float = 0.004  # targets tried across the goal mouth
    goal_slack_dw: float = 0.005  # from behind our attack, a goal line clearer than this is shot at
    # what the opponent's men can do before the ball passes them: the table's motors (both
    # teams' rods have them), the ball as fast as our strikes send it (2.5-3.5 m/s measured
    # in the simulator at 40 rad/s), on a table this wide (the player's model is in d_w)
    opponent_limits: RodLimits = REAL_TABLE
    shot_speed_m_s: float = 2.6
    d_w_m: float = 0.64


@dataclass(frozen=True)
class StrikePlan:
    """Where to strike from: rod, foosman, his Y and α, and where the ball should cross the goal line."""

    role: str
    man: int
    y_man_dw: float
    alpha: float
    target_y_dw: float  # on the opponent's goal line
    angle_rad: float  # the ball's direction from +X (positive: towards +Y)
    slack_dw: float  # how clear the line is (:func:`slack_dw`; negative: a man can reach it)
    aim: str = "goal"  # "goal", or "advance": past the opponent's nearest rod (plan_strike)


def goal_line_x(world: WorldModel) -> float:
    """X (d_w) of the opponent's goal line: the end wall half a rod spacing behind its keeper."""
    r = world.ratios
    return r.d_l + 0.5 * r.d_r


def scoring_mouth_dw(world: WorldModel) -> tuple[float, float]:
    """Y range (d_w) of the opponent's goal a ball's centre passes cleanly (invariant 6: goal = s_k)."""
    g = 0.5 * world.ratios.s_k - world.ball_radius_dw
    return 0.5 - g, 0.5 + g


def strike_window(world: WorldModel, rod: RodSpec) -> tuple[float, float]:
    """X range (d_w) of a ball the rod's feet can strike forward after a wind-up.

    From a ball radius in front of the rod's axis (nearer, the turning foot would meet
    it from above) to the foot's reach ``X_wf = X + d_f1`` (eq. 25): where METHOD §6's
    rod response would kick.
    """
    x = rod.index * world.ratios.d_r
    d_f1, _ = reach_offsets(world.ratios, world.ball_radius_dw)
    return x + world.ball_radius_dw, x + d_f1


def striking_rod(world: WorldModel, ball_xy: Sequence[float]) -> RodSpec | None:
    """Our rod whose strike window holds the ball, if any."""
    for rod in world.layout.controlled:
        lo, hi = strike_window(world, rod)
        if lo <= float(ball_xy[0]) <= hi:
            return rod
    return None


def goal_gaps(
    world: WorldModel, ball_xy: Sequence[float], opponent_men_y: Mapping[str, Sequence[float]]
) -> list[tuple[float, float]]:
    """Open parts of the opponent's goal mouth as seen from the ball (d_w on its goal line), widest first.

    ``opponent_men_y``: the measured Y of the opponent's men per rod role; rods in front of
    the ball (between it and the goal) cast shadows; our own rods there are turned up by
    the rod response (METHOD §6: a ball behind a rod) and cast none.
    """
    xb, yb = float(ball_xy[0]), float(ball_xy[1])
    x_goal = goal_line_x(world)
    h = 2.0 * world.ball_radius_dw  # half a foosman (invariant 8) plus the ball's radius
    shadows = []
    for rod in world.layout.opponent:
        x_m = rod.index * world.ratios.d_r
        if x_m <= xb + 1e-9:
            continue
        for y_m in opponent_men_y.get(rod.role, ()):
            # shadow_on_goal looks towards −X (our goal): mirror X to look towards theirs
            shadows.append(shadow_on_goal((-xb, yb), -x_m, float(y_m), -x_goal, h))
    return open_gaps(scoring_mouth_dw(world), shadows)


def contact_y(ball_y_dw: float, angle_rad: float, ball_radius_dw: float, foot_dw: float) -> float:
    """Y (d_w) of the foosman whose foot edge sends the ball off at ``angle_rad`` (module doc, 2)."""
    if abs(angle_rad) < 1e-9:
        return ball_y_dw
    return ball_y_dw - math.copysign(0.5 * foot_dw + ball_radius_dw * math.sin(abs(angle_rad)), angle_rad)


def slack_dw(
    world: WorldModel,
    ball_xy: Sequence[float],
    target_y_dw: float,
    opponent_men_y: Mapping[str, Sequence[float]],
    cfg: StrikeSettings,
    posts: bool = True,
) -> float:
    """How far (d_w) the line from the ball to ``target_y_dw`` on the goal line stays clear.

    The least, over the opponent's men in front of the ball, of the distance by which the
    line misses each (less half a foosman and the ball's radius) minus how far he can slide
    before the ball gets there (from rest, within the table's motor limits
    :class:`~foosworld.control.limits.RodLimits`, the ball at ``cfg.shot_speed_m_s``); and
    of the distance to the nearer post of the scoring mouth (with ``posts``). Negative: a
    man can block it.
    """
    xb, yb = float(ball_xy[0]), float(ball_xy[1])
    x_goal = goal_line_x(world)
    lo, hi = scoring_mouth_dw(world)
    h = 2.0 * world.ball_radius_dw  # half a foosman (invariant 8) plus the ball's radius
    dy_dx = (target_y_dw - yb) / (x_goal - xb)
    sec = math.sqrt(1.0 + dy_dx * dy_dx)  # path length per unit of X
    v_dw_s = cfg.shot_speed_m_s / cfg.d_w_m
    out = min(target_y_dw - lo, hi - target_y_dw) if posts else math.inf
    for rod in world.layout.opponent:
        x_m = rod.index * world.ratios.d_r
        if x_m <= xb + 1e-9:
            continue
        y_line = yb + dy_dx * (x_m - xb)
        reach = cfg.opponent_limits.reach_m((x_m - xb) * sec / v_dw_s) / cfg.d_w_m
        for y_m in opponent_men_y.get(rod.role, ()):
            out = min(out, abs(y_line - float(y_m)) - h - reach)
    return out


def plan_strike(
    world: WorldModel,
    ball_xy: Sequence[float],
    alphas_now: Mapping[str, float],
    opponent_men_y: Mapping[str, Sequence[float]] | None,
    settings: StrikeSettings | None = None,
) -> StrikePlan | None:
    """The strike of the rod whose window holds the ball, along the clearest line (module doc).

    Every target on the scoring mouth (every ``target_step_dw``) whose angle the foot's edge
    can give is scored by :func:`slack_dw`; the best is struck at. From behind our attack,
    when no line to the goal is clear (slack below ``cfg.goal_slack_dw``), the ball is
    *advanced* instead: the line across the whole field that passes the opponent's nearest
    rod in front of it most clearly (the ball then meets our next rod, or its defence
    kicks it back to ours). With no view of the opponent (``None``) the goal's middle is
    aimed at. None when no rod can strike (the ball outside every window) or none of its
    men reaches the contact Y.
    """
    cfg = settings or StrikeSettings()
    rod = striking_rod(world, ball_xy)
    if rod is None:
        return None
    if opponent_men_y is None:
        return _best_line(world, rod, ball_xy, alphas_now, [0.5], None, cfg, "goal")
    lo, hi = scoring_mouth_dw(world)
    n = max(1, int((hi - lo) / cfg.target_step_dw))
    goal = _best_line(
        world,
        rod,
        ball_xy,
        alphas_now,
        [lo + (hi - lo) * (k + 0.5) / n for k in range(n)],
        opponent_men_y,
        cfg,
        "goal",
    )
    front = max(r.index for r in world.layout.controlled)
    if rod.index == front or (goal is not None and goal.slack_dw >= cfg.goal_slack_dw):
        return goal
    x_b = float(ball_xy[0])
    nearest = min(
        (r for r in world.layout.opponent if r.index * world.ratios.d_r > x_b),
        key=lambda r: r.index,
        default=None,
    )
    if nearest is None:
        return goal
    seen = {nearest.role: opponent_men_y.get(nearest.role, ())}
    m = max(1, int(0.9 / cfg.target_step_dw))
    wide = [0.05 + 0.9 * (k + 0.5) / m for k in range(m)]  # clear of the side walls
    advance = _best_line(world, rod, ball_xy, alphas_now, wide, seen, cfg, "advance")
    return advance if advance is not None else goal


def _best_line(
    world: WorldModel,
    rod: RodSpec,
    ball_xy: Sequence[float],
    alphas_now: Mapping[str, float],
    targets: Sequence[float],
    men: Mapping[str, Sequence[float]] | None,
    cfg: StrikeSettings,
    aim: str,
) -> StrikePlan | None:
    """Of ``targets`` (Y on the goal line), the clearest the rod's foot can strike at (None: none)."""
    xb, yb = float(ball_xy[0]), float(ball_xy[1])
    x_goal = goal_line_x(world)
    s = world.ratios.stroke(rod.role)
    foot = cfg.foot_over_ball * 2.0 * world.ball_radius_dw
    a_now = float(alphas_now.get(rod.role, 0.5))
    best: StrikePlan | None = None
    for target in targets:
        angle = math.atan2(target - yb, x_goal - xb)
        if abs(angle) > cfg.max_angle_rad:
            continue
        y_man = contact_y(yb, angle, world.ball_radius_dw, foot)
        reach = [w for w in world.workspaces_by_role[rod.role] if w.holds_y(y_man)]
        if not reach or s <= 0:
            continue
        w = min(reach, key=lambda w: abs((y_man - w.y_left) / s - a_now))
        alpha = min(max((y_man - w.y_left) / s, 0.0), 1.0)
        clear = 0.0 if men is None else slack_dw(world, ball_xy, target, men, cfg, posts=aim == "goal")
        if best is None or clear > best.slack_dw + 1e-12:
            best = StrikePlan(rod.role, w.man, y_man, alpha, target, angle, clear, aim)
    return best
