"""The aimed strike in time (issue 13, point 4): look at the opponent, aim, wind up, strike.

:mod:`foosworld.control.strike` decides *where* to strike from (pure geometry); this is
the sequence the play loop runs for the rod whose strike window holds a slow ball:

``idle`` → ``aiming``: the opponent's men in front of the ball are measured in the image
(:class:`foosworld.vision.opponents.OpponentView`, one ROI over their rods), the strike is
planned and the rod winds its men up and slides to the aim; when it is there, the
opponent is looked at again and, if the plan still holds (the same α within
``aligned_dw``), → ``striking``: the rod turns forward through the ball for ``strike_s``;
→ ``cooldown``, then ``idle``. A ball that leaves the window or speeds up ends the aim
(the rod response of METHOD §6 takes over again: its plain kick for a ball in reach). A
ball rolling in towards the rod, slower than ``trap_dw_s``, is trapped first instead of
kicked: the men hang, one on its line, and it stops against his foot.

A struck ball moves. One seen after the cooldown within its own radius of where it was
struck was missed: the foot did not meet it, so the world model places it (or the rod)
wrongly (a bumped camera, or a ball-like thing that is no ball). ``missed`` counts those
strikes; the play loop then hangs every rod for a world-model check.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from foosworld.control.response import ANGLE_BLOCK_RAD, RodCommand, command_for_y, held_by_opponent
from foosworld.control.strike import StrikePlan, StrikeSettings, plan_strike, striking_rod
from foosworld.topology import men_y
from foosworld.vision.opponents import OpponentMen
from foosworld.world import WorldModel

COOLDOWN_S = 0.2  # after a strike the ball is gone: no new aim at a ball still near the feet
MAX_REPLANS = 3  # looks at the opponent before striking at the best plan there is

Look = Callable[[WorldModel, Sequence[str]], OpponentMen | None]
"""Measure the opponent's men on the given rods now (None: not seen)."""


def rods_in_front(world: WorldModel, x_ball: float) -> tuple[str, ...]:
    """Roles of the opponent's rods between the ball and its goal."""
    d_r = world.ratios.d_r
    return tuple(rod.role for rod in world.layout.opponent if rod.index * d_r > x_ball)


@dataclass
class Striker:
    """The strike sequence (module doc); :meth:`step` once per loop iteration."""

    look: Look | None
    settings: StrikeSettings = field(default_factory=StrikeSettings)
    state: str = "idle"
    plan: StrikePlan | None = None
    strikes: list[dict[str, float | str]] = field(default_factory=list)  # every strike, for reports
    _t_state: float = 0.0
    _replans: int = 0
    _ball: tuple[float, float] | None = None  # where the ball was last seen (d_w)
    missed: int = 0  # strikes after which the ball was still where it was struck (module doc)
    _struck: tuple[float, float] | None = None  # where the last strike's ball was (d_w)

    def _seen(self, world: WorldModel, x_ball: float) -> Mapping[str, Sequence[float]] | None:
        if self.look is None:
            return None
        men = self.look(world, rods_in_front(world, x_ball))
        return None if men is None else men.y_dw

    def _command(self, angle_rad: float, action: str) -> RodCommand:
        assert self.plan is not None
        return RodCommand(self.plan.role, self.plan.alpha, angle_rad, self.plan.man, action)

    def reset(self) -> None:
        self.state, self.plan, self._replans, self._ball = "idle", None, 0, None

    def step(
        self,
        world: WorldModel,
        ball_xy: np.ndarray | None,
        ball_v: np.ndarray | None,
        alphas: Mapping[str, float],
        t_s: float,
    ) -> RodCommand | None:
        """The striking rod's command now, or None (the rod response decides for every rod)."""
        cfg = self.settings
        if self.state == "striking":
            if t_s - self._t_state < cfg.strike_s:
                return self._command(cfg.follow_rad, "strike")
            self.state, self._t_state = "cooldown", t_s
        if self.state == "cooldown":
            if t_s - self._t_state < COOLDOWN_S:
                return None
            if ball_xy is not None and self._struck is not None:
                moved = float(np.hypot(ball_xy[0] - self._struck[0], ball_xy[1] - self._struck[1]))
                self.missed += moved < world.ball_radius_dw
            self.reset()
        if ball_xy is None or ball_v is None:
            if self.state == "aiming" and self._ball is not None:
                # our own wound-up men or the rod often hide the still ball it aims at: it
                # is where it was (the aim still ends on time, max_aim_s)
                ball_xy, ball_v = np.array(self._ball), np.zeros(2)
            else:
                self.reset()
                return None
        xy = (float(ball_xy[0]), float(ball_xy[1]))
        self._ball = xy
        slow = float(np.hypot(ball_v[0], ball_v[1])) < cfg.slow_dw_s
        rod = striking_rod(world, xy)
        if self.state == "aiming":
            assert self.plan is not None
            if rod is None or rod.role != self.plan.role or not slow:
                self.reset()  # the ball left the window, or was hit: the rod response plays it
                return None
            s = world.ratios.stroke(self.plan.role)
            there = abs(float(alphas.get(self.plan.role, 0.5)) - self.plan.alpha) * s <= cfg.aligned_dw
            waited = t_s - self._t_state
            if waited >= cfg.max_aim_s or (there and waited >= cfg.wind_s):
                new = plan_strike(world, xy, alphas, self._seen(world, xy[0]), cfg)
                same = new is None or abs(new.alpha - self.plan.alpha) * s <= cfg.aligned_dw
                if same or waited >= cfg.max_aim_s or self._replans >= MAX_REPLANS:
                    if new is not None and same:
                        self.plan = new
                    return self._strike(t_s, xy)
                self.plan, self._replans = new, self._replans + 1
            return self._command(cfg.wind_rad, "aim")
        # idle: a slow ball in a strike window that stays there while we aim, not one the
        # opponent can play; one rolling in slowly is trapped first (below)
        if rod is None or held_by_opponent(world, xy[0]):
            return None
        if not slow:
            speed = float(np.hypot(ball_v[0], ball_v[1]))
            if float(ball_v[0]) < 0.0 and speed < cfg.trap_dw_s:
                return self._trap(world, rod.role, xy, alphas)
            return None
        later = (xy[0] + float(ball_v[0]) * cfg.stay_s, xy[1] + float(ball_v[1]) * cfg.stay_s)
        if striking_rod(world, later) is not rod:
            if float(ball_v[0]) < 0.0:
                # rolling in towards the rod: trap it (the men hang on its line and stop it
                # against their feet) rather than METHOD §6's plain kick; then it is aimed at
                return self._trap(world, rod.role, xy, alphas)
            return None
        plan = plan_strike(world, xy, alphas, self._seen(world, xy[0]), cfg)
        if plan is None:
            return None
        self.state, self.plan, self._t_state, self._replans = "aiming", plan, t_s, 0
        return self._command(cfg.wind_rad, "aim")

    def _trap(
        self, world: WorldModel, role: str, ball_xy: tuple[float, float], alphas: Mapping[str, float]
    ) -> RodCommand:
        """The rod's men hanging, one on the ball's line: a slow ball rolling in stops at his foot."""
        r = world.ratios
        rod = world.layout.rod("controlled", role)
        now_y = men_y(float(alphas.get(role, 0.5)), r.stroke(role), r.spacing(role), rod.n_men)
        cmd = command_for_y(world, role, ball_xy[1], now_y, ball_xy[0], guard=True, incoming=True)
        return RodCommand(role, cmd.alpha, ANGLE_BLOCK_RAD, cmd.man, "trap")

    def _strike(self, t_s: float, ball_xy: tuple[float, float]) -> RodCommand:
        assert self.plan is not None
        p = self.plan
        self.strikes.append(
            {
                "time_s": t_s,
                "role": p.role,
                "ball_x_dw": ball_xy[0],
                "ball_y_dw": ball_xy[1],
                "target_y_dw": p.target_y_dw,
                "angle_deg": float(np.degrees(p.angle_rad)),
                "slack_dw": p.slack_dw,
                "aim": p.aim,
            }
        )
        self.state, self._t_state, self._struck = "striking", t_s, ball_xy
        return self._command(self.settings.follow_rad, "strike")
