"""Shots at our goal, scored honestly (issue 13): ours beside two baselines on the very same shots.

Each shot is a :class:`foosworld.sim.opponent.ShotPlan` played by the scripted opponent
(its other rods defend as it always does). From the same simulator state — the ball at
the shooter's feet, our rods in the middle of their strokes, hanging — the shot is played
four times:

1. with our rods turned up, to learn the ball's true path (a shot that would not go in
   with nobody defending is replaced by another, and counted in ``replaced_off_target``);
2. ``no_move``: our rods never move;
3. ``oracle``: before the strike our rods cover the goal from the ball's true position,
   from the strike on they know the ball's true path and go, within the table's speed
   and acceleration limits, to where it will cross them (no latency, no noise);
4. ours: the player, seeing only the camera and the encoders.

Outcomes are ``blocked``, ``goal`` or ``undecided`` (:class:`foosworld.sim.scenarios.ShotJudge`);
rates come with a 95 % Wilson interval. A player that fails to start (calibration or the
first sight of the ball) blocks nothing: all its shots count against it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from foosworld.control.limits import REAL_TABLE, RodLimits
from foosworld.control.response import ANGLE_BLOCK_RAD, ANGLE_UP_RAD, command_for_y, respond
from foosworld.experiments.play_sim import Session, new_session, new_sim
from foosworld.jsonio import fields_dict
from foosworld.progress import Progress
from foosworld.runtime.play import PlayLoop, PlaySettings
from foosworld.sim import scenarios
from foosworld.sim.opponent import LEVELS, Opponent, OpponentLevel, ShotPlan, shot_plans
from foosworld.sim.options import SimChoice
from foosworld.sim.table import SimTable
from foosworld.topology import men_y
from foosworld.world import WorldModel

PERIOD_S = 0.01  # the opponent (and the baselines) act every 10 ms of simulated time
PLAYERS = ("ours", "no_move", "oracle")


@dataclass(frozen=True)
class ShotsConfig(SimChoice):
    speeds_m_s: tuple[float, float] = (3.0, 6.0)
    n: int = 50
    rate_hz: float = 100.0
    limits: RodLimits = REAL_TABLE
    opponent_level: int = 2  # how its other rods defend while it shoots

    def as_dict(self) -> dict[str, Any]:
        return fields_dict(self, rename={"limits": "rod_limits"})


def true_world(sim: SimTable) -> WorldModel:
    """Our side of the table as the simulator built it (for the baselines; never the player's)."""
    from foosworld.camera import Camera

    return WorldModel(Camera(1000.0, (100.0, 100.0), 0.0), sim.profile.ratios, sim.profile.ball_radius_dw)


def neutral(sim: SimTable) -> None:
    """Our rods at the middle of their strokes, hanging."""
    roles = sim.controlled_roles
    sim.set_alphas(dict.fromkeys(roles, 0.5))
    sim.set_angles(dict.fromkeys(roles, ANGLE_BLOCK_RAD))


@dataclass
class Oracle:
    """Our rods driven from the truth: cover before the strike, then meet the true path."""

    sim: SimTable
    opp: Opponent
    path: np.ndarray  # (n, 3) t, X, Y of the ball after the strike, our rods out of the way
    world: WorldModel = field(init=False)

    def __post_init__(self) -> None:
        self.world = true_world(self.sim)

    def __call__(self) -> None:
        sim, r = self.sim, self.sim.profile.ratios
        xy = sim.ball_xyz_dw()[:2]
        alphas = sim.alphas()
        if self.opp.strike_s is None:
            cmds = respond(self.world, xy, alphas, None)
        else:
            cmds = {}
            future = self.path[self.path[:, 0] >= sim.time_s]
            for rod in sim.profile.layout.controlled:
                x_rod = rod.index * r.d_r
                cross = np.nonzero(future[:, 1] <= x_rod)[0]
                if len(cross) == 0:
                    continue
                y = float(future[cross[0], 2])
                now_y = men_y(alphas[rod.role], r.stroke(rod.role), r.spacing(rod.role), rod.n_men)
                cmds[rod.role] = command_for_y(self.world, rod.role, y, now_y, x_rod + 1.0)
        for role, cmd in cmds.items():
            sim.command_alpha(role, cmd.alpha)
            sim._set_angle_target(role, cmd.angle_rad)


def play_out(
    sim: SimTable, opp: Opponent, advance: Callable[[float], None], control: Callable[[], None] | None = None
) -> tuple[str, np.ndarray]:
    """Run a shot to its outcome: the opponent and ``control`` act every period, ``advance`` moves time.

    Returns the outcome and the ball's path after the strike, (n, 3) t, X, Y.
    """
    judge = scenarios.ShotJudge(sim)
    path: list[tuple[float, float, float]] = []
    t0 = sim.time_s
    while True:
        opp.act()
        if control is not None:
            control()
        advance(PERIOD_S)
        if opp.strike_s is not None:
            x, y, _ = sim.ball_xyz_dw()
            path.append((sim.time_s, float(x), float(y)))
        out = judge(opp.strike_s)
        if out is None and opp.strike_s is None and opp.shot is None:
            out = "blocked"  # the ball was taken from the shooter's feet before the strike
        if out is None and opp.strike_s is None and sim.time_s - t0 > 5.0:
            out = "undecided"  # never struck
        if out is not None:
            return out, np.array(path).reshape(-1, 3)


def _ignore(tick: object) -> None:
    pass


def _runner(loop: PlayLoop) -> Callable[[float], None]:
    """``loop.run`` without keeping the ticks."""

    def advance(dt: float) -> None:
        loop.run(dt, _ignore)

    return advance


def run_shots(cfg: ShotsConfig, progress: Progress | None = None) -> dict[str, Any]:
    """Take ``cfg.n`` on-target shots and score ours, no_move and oracle on each (see the module doc)."""
    return run_bands(cfg, [cfg.speeds_m_s], progress)[0]


def run_bands(
    cfg: ShotsConfig, bands: list[tuple[float, float]], progress: Progress | None = None
) -> list[dict[str, Any]]:
    """:func:`run_shots` for several speed bands on one calibrated table (one result per band)."""
    say = progress or (lambda m: None)
    sim = new_sim(cfg.table, cfg.pose, cfg.seed, rod_limits=cfg.limits)
    session: Session | None = None
    failed_start = None
    try:
        session = new_session(sim, play=PlaySettings(rate_hz=cfg.rate_hz))
    except Exception as exc:  # a failed start is a result: every shot counts against us
        failed_start = f"{type(exc).__name__}: {exc}"[:300]
        say(f"player failed to start: {failed_start}")
    lvl: OpponentLevel = LEVELS[cfg.opponent_level]
    opp = Opponent(sim, lvl)
    out = []
    for band in bands:
        t_wall = time.perf_counter()
        c = replace(cfg, speeds_m_s=band)
        shots, replaced = _band(c, sim, opp, session, say)
        out.append(summarise(c, shots, replaced, failed_start, lvl, time.perf_counter() - t_wall))
    sim.close()
    return out


def _band(
    cfg: ShotsConfig, sim: SimTable, opp: Opponent, session: Session | None, say: Progress
) -> tuple[list[dict[str, Any]], int]:
    rng = np.random.default_rng([cfg.seed, int(10 * cfg.speeds_m_s[0])])
    shots: list[dict[str, Any]] = []
    replaced = 0
    plans: list[ShotPlan] = []
    while len(shots) < cfg.n:
        if not plans:
            plans = shot_plans(sim, cfg.n, cfg.speeds_m_s, rng)
        plan = plans.pop(0)
        neutral(sim)
        opp.begin_shot(plan)
        s0 = scenarios.snapshot(sim)
        # 1. the true path, our rods up out of the way
        sim.set_angles(dict.fromkeys(sim.controlled_roles, ANGLE_UP_RAD))
        free, path = play_out(sim, opp, sim.step, lambda: None)
        if free != "goal":
            replaced += 1
            scenarios.restore(sim, s0)
            if replaced > 5 * cfg.n:
                raise RuntimeError(f"only {len(shots)} of {replaced + len(shots)} shots went in undefended")
            continue
        res: dict[str, Any] = {"time_s": None, **plan.as_dict()}
        for player in ("no_move", "oracle"):
            scenarios.restore(sim, s0)
            opp.rewind()
            ctl = Oracle(sim, opp, path) if player == "oracle" else None
            res[player] = play_out(sim, opp, sim.step, ctl)[0]
        scenarios.restore(sim, s0)
        opp.rewind()
        if session is None:
            res["ours"] = "failed_start"
        else:
            session.loop.tracker.lose()  # the ball was put down at the shooter's feet: find it
            res["ours"] = play_out(sim, opp, _runner(session.loop))[0]
        res["time_s"] = float(sim.time_s)
        shots.append(res)
        say(
            f"shot {len(shots)}/{cfg.n} {plan.kind} from {plan.rod} at {plan.speed_m_s:.1f} m/s: "
            f"ours {res['ours']}, no_move {res['no_move']}, oracle {res['oracle']}"
        )
    return shots, replaced


def _counts(shots: list[dict[str, Any]], player: str) -> dict[str, Any]:
    n = len(shots)
    c = {k: sum(1 for s in shots if s[player] == k) for k in scenarios.OUTCOMES}
    lo, hi = scenarios.wilson_interval(c["blocked"], n)
    return {**c, "blocked_rate": c["blocked"] / max(n, 1), "ci95": [lo, hi]}


def summarise(
    cfg: ShotsConfig,
    shots: list[dict[str, Any]],
    replaced: int,
    failed_start: str | None,
    lvl: OpponentLevel,
    wall_s: float,
) -> dict[str, Any]:
    ours = _counts(shots, "ours")
    return {
        "config": cfg.as_dict(),
        "opponent": lvl.as_dict(),
        "shots": len(shots),
        "blocked": ours["blocked"],
        "goal": ours["goal"],
        "undecided": ours["undecided"],
        "failed_start": failed_start,
        "blocked_rate": ours["blocked_rate"],
        "ci95": ours["ci95"],
        "baselines": {p: _counts(shots, p) for p in ("no_move", "oracle")},
        "replaced_off_target": replaced,
        "by_kind": {
            k: {p: sum(1 for s in shots if s["kind"] == k and s[p] == "blocked") for p in PLAYERS}
            | {"n": sum(1 for s in shots if s["kind"] == k)}
            for k in sorted({s["kind"] for s in shots})
        },
        "wall_s": wall_s,
        "shot_list": shots,
    }


# -- our shots at the opponent's goal (issue 13, point 4) ---------------------------------


@dataclass(frozen=True)
class AttackConfig(SimChoice):
    """Our strikes at the opponent's goal: a still ball put in a strike window of ``rods``."""

    n: int = 30
    rods: tuple[str, ...] = ("attack",)
    rate_hz: float = 100.0
    limits: RodLimits = REAL_TABLE
    opponent_level: int = 2  # how its rods defend (it does not shoot here)
    timeout_s: float = 3.0  # a ball neither in the goal nor back at our side by then: 'undecided'
    strike: bool = True  # False: METHOD §6's plain kick only (the baseline)

    def as_dict(self) -> dict[str, Any]:
        return fields_dict(self, rename={"limits": "rod_limits"})


def attack_positions(
    sim: SimTable, cfg: AttackConfig, rng: np.random.Generator
) -> list[tuple[str, float, float]]:
    """``cfg.n`` still balls (rod, X, Y) in the strike windows of ``cfg.rods``, Y across the field."""
    r = sim.profile.ratios
    rods = {rod.role: rod for rod in sim.profile.layout.controlled}
    out = []
    for k in range(cfg.n):
        role = cfg.rods[k % len(cfg.rods)]
        x = rods[role].index * r.d_r + float(rng.uniform(0.19, 0.25)) * r.d_r
        out.append((role, x, float(rng.uniform(0.08, 0.92))))
    return out


def attack_outcome(sim: SimTable, t0_s: float, timeout_s: float) -> str | None:
    """'goal' (in the opponent's goal), 'conceded' (in ours), 'undecided' (timeout, off the table) or None."""
    from foosworld.sim.opponent import goal_half_dw

    r = sim.profile.ratios
    x, y, _ = sim.ball_xyz_dw()
    in_mouth = abs(y - 0.5) < goal_half_dw(sim)
    if x > r.d_l + 0.5 * r.d_r and in_mouth:
        return "goal"
    if x < -0.5 * r.d_r and in_mouth:
        return "conceded"
    off = not (-0.5 * r.d_r <= x <= r.d_l + 0.5 * r.d_r and -0.05 <= y <= 1.05)
    if off or sim.time_s - t0_s > timeout_s:
        return "undecided"
    return None


def run_attacks(cfg: AttackConfig, progress: Progress | None = None) -> dict[str, Any]:
    """Our player strikes ``cfg.n`` still balls at the level's defending opponent; outcomes counted.

    Every ball is put down still in a strike window, Y drawn across the field (seeded);
    our rods start hanging in the middle of their strokes. (The player's ball scan takes
    only a whole ball: one that a man in front of it hides in part may not be found at all;
    ``found`` counts the balls it saw.) The player finds the
    ball, and strikes (aimed through a gap, or METHOD §6's plain kick with
    ``cfg.strike`` off). A goal within ``cfg.timeout_s`` counts; everything else is not one.
    """
    say = progress or (lambda m: None)
    t_wall = time.perf_counter()
    sim = new_sim(cfg.table, cfg.pose, cfg.seed, rod_limits=cfg.limits)
    play = PlaySettings(rate_hz=cfg.rate_hz)
    if not cfg.strike:
        play = replace(play, strike=None)
    session = new_session(sim, play=play)
    opp = Opponent(sim, LEVELS[cfg.opponent_level])
    rng = np.random.default_rng([cfg.seed, 13])
    trials = []
    for k, (role, x, y) in enumerate(attack_positions(sim, cfg, rng)):
        neutral(sim)
        sim.place_ball((x, y))
        session.loop.tracker.lose()
        t0 = sim.time_s
        strikes0 = len(session.loop.striker.strikes) if session.loop.striker else 0
        out = None
        seen = False
        while out is None:
            opp.act()
            seen = any(tk.ball_xy_dw is not None for tk in session.loop.run(PERIOD_S)) or seen
            out = attack_outcome(sim, t0, cfg.timeout_s)
        st = session.loop.striker.strikes[strikes0:] if session.loop.striker else []
        trials.append(
            {
                "rod": role,
                "x_dw": x,
                "y_dw": y,
                "outcome": out,
                "found": seen,
                "time_s": float(sim.time_s - t0),
                "strikes": st,
            }
        )
        say(f"attack {k + 1}/{cfg.n} from {role} at Y {y:.2f}: {out} (seen: {seen}, {len(st)} aimed strikes)")
    sim.close()
    return {
        "config": cfg.as_dict(),
        "opponent": LEVELS[cfg.opponent_level].as_dict(),
        **attack_counts(trials),
        "wall_s": time.perf_counter() - t_wall,
        "trial_list": trials,
    }


def attack_counts(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """What :func:`run_attacks` counts over its trials: outcomes, balls found, aimed strikes, goal rate."""
    n = len(trials)
    goals = sum(t["outcome"] == "goal" for t in trials)
    lo, hi = scenarios.wilson_interval(goals, n)
    return {
        "trials": n,
        "goal": goals,
        "conceded": sum(t["outcome"] == "conceded" for t in trials),
        "undecided": sum(t["outcome"] == "undecided" for t in trials),
        "found": sum(t["found"] for t in trials),
        "aimed": sum(bool(t["strikes"]) for t in trials),
        "goal_rate": goals / max(n, 1),
        "ci95": [lo, hi],
    }
