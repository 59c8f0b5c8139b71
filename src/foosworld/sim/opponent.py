"""A scripted opponent for the simulator: rods that defend, and shooters that strike.

Simulator-only: the opponent reads the simulator's truth (it is the adversary, not our
player) and drives its rods through :meth:`SimTable.command_opponent`, within the same
slide limits as ours.

Its defence is our own rod response (METHOD §6, :func:`foosworld.control.response.respond`)
run on the true ball state seen from its side of the table: mirrored, X' = d_l − X and
Y' = 1 − Y, its rods land exactly where ours stand, with the same roles and the same α.
So it blocks (moves to where the ball will cross), passes (turns its men up for a ball
behind them) and holds (the rod playing a still ball stands on its line, the others cover
the rest of the goal). A level makes it slower (it sees the ball ``reaction_s`` late) or
dumber (no cover, no prediction).

Its shooters (:class:`ShotPlan`) strike from its attack and midfield rods at our goal:
straight, angled, bank shots off a side wall, and pull/push shots that first drag the ball
sideways from a rest. Every shot is aimed inside our goal mouth; the strike itself gives
the ball its velocity (a foot's impact is not what is being tested).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from foosworld.camera import Camera
from foosworld.control.response import ANGLE_BLOCK_RAD, RodCommand, respond
from foosworld.jsonio import fields_dict
from foosworld.sim.table import SimTable
from foosworld.topology import men_y
from foosworld.world import WorldModel

SHOT_KINDS = ("straight", "angled", "bank", "pull", "push")
PULL_SPEED_M_S = 0.5  # a pull/push drags the ball sideways at about this speed
SHOT_TIMEOUT_S = 2.5  # a shot not decided by then is 'undecided'


@dataclass(frozen=True)
class OpponentLevel:
    """How good the opponent is, in numbers (the report shows them)."""

    level: int
    shot_speed_m_s: tuple[float, float]
    reaction_s: float  # its defence acts on the ball as it was this long ago
    predicts: bool  # its rods go where the ball will cross (else to where it is)
    covers: bool  # rods between the ball and its goal cover the open part of the goal

    def as_dict(self) -> dict[str, object]:
        return fields_dict(self)


LEVELS = {
    1: OpponentLevel(1, (1.0, 3.0), reaction_s=0.15, predicts=False, covers=False),
    2: OpponentLevel(2, (3.0, 6.0), reaction_s=0.03, predicts=True, covers=True),
    3: OpponentLevel(3, (6.0, 10.0), reaction_s=0.0, predicts=True, covers=True),
}


def level(n: int) -> OpponentLevel:
    if n not in LEVELS:
        raise ValueError(f"opponent level {n}: use one of {sorted(LEVELS)}")
    return LEVELS[n]


@dataclass(frozen=True)
class ShotPlan:
    """One shot at our goal (table frame, d_w): from which rod, where to, how fast."""

    kind: str
    rod: str  # opponent role: "attack" or "midfield"
    start_xy_dw: tuple[float, float]
    target_y_dw: float  # where on our goal line the ball is meant to cross
    speed_m_s: float
    aim_s: float  # rest at the shooter's feet before it moves
    pull_dw: float = 0.0  # pull/push: signed sideways drag before the strike

    def as_dict(self) -> dict[str, object]:
        return fields_dict(self)


def goal_half_dw(sim: SimTable) -> float:
    """Half the goal mouth's width (d_w): the keeper's stroke plus a foot."""
    r = sim.profile.ratios
    return 0.5 * (r.s_k + sim.profile.foot_width_dw)


def wall_y_dw(sim: SimTable) -> tuple[float, float]:
    """Y of the ball's centre when it touches the left and the right side wall (d_w)."""
    half_foot, r_b = 0.5 * sim.profile.foot_width_dw, sim.profile.ball_radius_dw
    return -half_foot + r_b, 1.0 + half_foot - r_b


def strike_velocity_m_s(
    sim: SimTable, from_xy_dw: tuple[float, float], target_y_dw: float, speed_m_s: float, bank: bool
) -> tuple[float, float]:
    """Velocity (m/s) sending the ball from ``from_xy_dw`` to our goal line at ``target_y_dw``.

    A bank shot aims at the target's mirror image in the nearer side wall.
    """
    goal_x = -0.5 * sim.profile.ratios.d_r
    aim = target_y_dw
    if bank:
        lo, hi = wall_y_dw(sim)
        aim = 2 * lo - target_y_dw if from_xy_dw[1] < 0.5 else 2 * hi - target_y_dw
    d = np.array([goal_x - from_xy_dw[0], aim - from_xy_dw[1]])
    d /= np.linalg.norm(d)
    return float(d[0] * speed_m_s), float(d[1] * speed_m_s)


def shot_plans(
    sim: SimTable, n: int, speeds_m_s: tuple[float, float], rng: np.random.Generator
) -> list[ShotPlan]:
    """``n`` shots, every kind in turn, from the attack (2 in 3) and midfield rods, speeds in the band."""
    r = sim.profile.ratios
    g = goal_half_dw(sim) - sim.profile.ball_radius_dw  # the ball's centre inside the posts
    out = []
    for k in range(n):
        kind = SHOT_KINDS[k % len(SHOT_KINDS)]
        rod = "midfield" if rng.uniform() < 1 / 3 else "attack"
        x0 = {"attack": 2.0, "midfield": 4.0}[rod] * r.d_r - 0.25 * r.d_r
        target = float(rng.uniform(0.5 - 0.9 * g, 0.5 + 0.9 * g))
        pull = 0.0
        if kind == "straight":
            y0 = target
        elif kind in ("pull", "push"):
            y0 = float(rng.uniform(0.3, 0.7))
            pull = float(rng.uniform(0.08, 0.2)) * (1 if (kind == "pull") == (y0 < 0.5) else -1)
        else:
            y0 = float(rng.uniform(0.15, 0.85))
        out.append(
            ShotPlan(
                kind,
                rod,
                (x0, y0),
                target,
                float(rng.uniform(*speeds_m_s)),
                float(rng.uniform(0.6, 1.0)),
                pull,
            )
        )
    return out


def _mirror_world(sim: SimTable) -> WorldModel:
    """The table as the opponent sees it (mirrored), for our rod response to run on."""
    ratios = sim.profile.opponent_ratios or sim.profile.ratios
    return WorldModel(Camera(1000.0, (100.0, 100.0), 0.0), ratios, sim.profile.ball_radius_dw)


@dataclass
class Opponent:
    """The opponent's rods: call :meth:`act` every control period (e.g. 10 ms of sim time)."""

    sim: SimTable
    lvl: OpponentLevel = field(default_factory=lambda: LEVELS[2])
    shot: ShotPlan | None = None
    _world: WorldModel = field(init=False)
    _hist: deque[tuple[float, np.ndarray, np.ndarray]] = field(default_factory=deque, init=False)
    _shot_t0: float = field(default=0.0, init=False)
    strike_s: float | None = field(default=None, init=False)  # sim time of the last strike
    _pulling: bool = field(default=False, init=False)
    attacks: bool = False  # in a game: strike whenever a slow ball is in reach of its attack or midfield
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    shots_taken: int = field(default=0, init=False)
    _plan: ShotPlan | None = field(default=None, init=False)  # the shot begin_shot set up

    def __post_init__(self) -> None:
        self._world = _mirror_world(self.sim)

    # -- what it sees -----------------------------------------------------------------
    def _seen(self) -> tuple[np.ndarray, np.ndarray]:
        """The true ball (xy d_w, v d_w/s) as it was ``reaction_s`` ago, mirrored to its side."""
        now = self.sim.time_s
        xy = self.sim.ball_xyz_dw()[:2].copy()
        v = self.sim.ball_velocity_xy_m_s() / self.sim.d_w_m
        self._hist.append((now, xy, v))
        while len(self._hist) > 1 and self._hist[1][0] <= now - self.lvl.reaction_s:
            self._hist.popleft()
        _, xy_seen, v_seen = self._hist[0]
        d_l = self.sim.profile.ratios.d_l
        return np.array([d_l - xy_seen[0], 1.0 - xy_seen[1]]), -v_seen

    # -- shots ------------------------------------------------------------------------
    def begin_shot(self, plan: ShotPlan) -> None:
        """Put the ball at the shooter's feet, the shooting foosman on it; the shot runs in :meth:`act`."""
        self.shot, self._shot_t0, self.strike_s, self._pulling = plan, self.sim.time_s, None, False
        self._plan = plan
        self.sim.place_ball(plan.start_xy_dw)
        self.sim.set_alphas({plan.rod: self._alpha_on(plan.rod, plan.start_xy_dw[1])}, team="opponent")
        self.sim.set_angles({plan.rod: ANGLE_BLOCK_RAD}, team="opponent")
        self._hist.clear()

    def rewind(self) -> None:
        """Forget the shot's progress (the simulator was put back to the moment of :meth:`begin_shot`)."""
        self.shot, self.strike_s, self._pulling = self._plan, None, False
        self._hist.clear()

    def _alpha_on(self, role: str, y_table_dw: float) -> float:
        """α putting the opponent foosman nearest ``y_table_dw`` on it (its α is mirrored)."""
        r = self.sim.profile.opponent_ratios or self.sim.profile.ratios
        rod = self.sim.profile.layout.rod("opponent", role)
        s, dlt = r.stroke(role), r.spacing(role)
        y_own = 1.0 - y_table_dw
        best = min(
            (float(np.clip((y_own - y0) / s, 0.0, 1.0)) for y0 in men_y(0.0, s, dlt, rod.n_men)),
            key=lambda a: float(np.min(np.abs(men_y(a, s, dlt, rod.n_men) - y_own))),
        )
        return best

    def _run_shot(self) -> bool:
        """Advance the scripted shot; True while the shooter's rod is scripted."""
        plan = self.shot
        if plan is None:
            return False
        t = self.sim.time_s - self._shot_t0
        xy = self.sim.ball_xyz_dw()[:2]
        if self.strike_s is not None:
            return self.sim.time_s - self.strike_s < 0.1  # the shooter stays put while the ball leaves
        pull_t = abs(plan.pull_dw) * self.sim.d_w_m / PULL_SPEED_M_S
        if t < plan.aim_s:
            self.sim.command_opponent(plan.rod, alpha=self._alpha_on(plan.rod, plan.start_xy_dw[1]))
            return True
        if plan.pull_dw != 0.0 and t < plan.aim_s + pull_t:
            if not self._pulling:
                self._pulling = True
                vy = math.copysign(PULL_SPEED_M_S, plan.pull_dw)
                self.sim.place_ball((float(xy[0]), float(xy[1])), (0.0, vy))
            self.sim.command_opponent(plan.rod, alpha=self._alpha_on(plan.rod, float(xy[1])))
            return True
        if abs(float(xy[0]) - plan.start_xy_dw[0]) > 0.05 or abs(
            float(xy[1]) - plan.start_xy_dw[1]
        ) > 0.1 + abs(plan.pull_dw):
            self.shot = None  # the ball is gone from the shooter's feet: no shot
            return False
        v = strike_velocity_m_s(
            self.sim, (float(xy[0]), float(xy[1])), plan.target_y_dw, plan.speed_m_s, plan.kind == "bank"
        )
        self.sim.place_ball((float(xy[0]), float(xy[1])), v)
        self.strike_s = self.sim.time_s
        return True

    # -- every control period -----------------------------------------------------------
    def act(self) -> None:
        """Drive every opponent rod for the next period: a scripted shooter, the rest by its defence."""
        scripted = self.shot.rod if self._run_shot() and self.shot is not None else None
        if scripted is None:
            self.shot = None
        xy, v = self._seen()
        alphas = self.sim.alphas("opponent")
        if not self.lvl.predicts:
            v = np.zeros(2)
        # METHOD §6 as it was measured for the levels: no guarded kicks, no cover of a held ball
        cmds = respond(
            self._world, xy, alphas, v, horizon_s=0.6, cover=self.lvl.covers, guard=False, cover_held=False
        )
        if self.attacks and scripted is None:
            scripted = self._maybe_shoot(cmds)
        for role, cmd in cmds.items():
            if role == scripted:
                continue
            self.sim.command_opponent(role, alpha=cmd.alpha, angle_rad=cmd.angle_rad)

    def _maybe_shoot(self, cmds: dict[str, RodCommand]) -> str | None:
        """A slow ball in reach of its attack or midfield: line up and strike at our goal (a game)."""
        xy = self.sim.ball_xyz_dw()[:2]
        speed = float(np.hypot(*self.sim.ball_velocity_xy_m_s()))
        for role in ("attack", "midfield"):
            if cmds.get(role) is None or cmds[role].action != "kick" or speed > 0.5:
                continue
            g = goal_half_dw(self.sim) - self.sim.profile.ball_radius_dw
            kind = str(self.rng.choice(["straight", "angled", "bank"]))
            target = float(xy[1]) if kind == "straight" and abs(xy[1] - 0.5) < g else 0.5
            if kind != "straight" or target == 0.5:
                target = float(self.rng.uniform(0.5 - 0.9 * g, 0.5 + 0.9 * g))
            plan = ShotPlan(
                kind,
                role,
                (float(xy[0]), float(xy[1])),
                target,
                float(self.rng.uniform(*self.lvl.shot_speed_m_s)),
                float(self.rng.uniform(0.2, 0.5)),
            )
            self.shot, self._shot_t0, self.strike_s, self._pulling = plan, self.sim.time_s, None, False
            self.shots_taken += 1
            return role
        return None
