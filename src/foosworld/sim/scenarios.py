"""Situations to put a simulated table in: static balls, shots, a bumped camera.

Simulator-only (it moves the ball and the opponent's rods directly) and ground truth
for judging what the player did; the player itself never sees any of this.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from foosworld.camera import Camera, rotation_matrix, rotation_vector
from foosworld.sim.table import SimTable
from foosworld.topology import men_y


@dataclass(frozen=True)
class StaticBall:
    """A ball lying still at ``xy_dw``, in the reach (Y range) of controlled rod ``role``."""

    xy_dw: tuple[float, float]
    role: str


def static_ball_positions(sim: SimTable) -> list[StaticBall]:
    """Six positions spread over the field, each in front of (and in reach of) one rod.

    As in the original evaluation (METHOD §8): half a rod spacing in front of the rod,
    out of reach of its sliding feet and visible between the rods (the midfield's a little
    further, off the centre line and circle), at Y values that make each rod use another foosman.
    """
    r = sim.profile.ratios
    d_r = r.d_r
    spec = [
        ("keeper", 0, 0.5, 0.42),
        ("defence", 1, 0.5, 0.22),
        ("defence", 1, 0.5, 0.74),
        ("midfield", 3, 0.65, 0.25),
        ("midfield", 3, 0.65, 0.9),
        ("attack", 5, 0.5, 0.6),
    ]
    return [StaticBall((i * d_r + dx * d_r, y), role) for role, i, dx, y in spec]


def alignment_cm(sim: SimTable, role: str) -> float:
    """|Y(ball) − Y(nearest foosman of the rod)| in cm, from the simulator's truth."""
    r = sim.profile.ratios
    rod = sim.profile.layout.rod("controlled", role)
    alpha = sim.alphas()[role]
    ys = men_y(alpha, r.stroke(role), r.spacing(role), rod.n_men)
    y_ball = float(sim.ball_xyz_dw()[1])
    return float(np.min(np.abs(ys - y_ball))) * sim.profile.width_cm


def lift_opponents(sim: SimTable) -> None:
    """Turn every opponent rod up, so a shot from their half passes them."""
    for rod in sim.profile.layout.opponent:
        sim.command_opponent(rod.role, angle_rad=math.pi / 2)


@dataclass(frozen=True)
class Shot:
    """A ball struck from ``start_xy_dw`` towards ``target_y_dw`` on our goal line."""

    start_xy_dw: tuple[float, float]
    target_y_dw: float
    speed_m_s: float

    def velocity_m_s(self, sim: SimTable) -> tuple[float, float]:
        goal_x = -0.5 * sim.profile.ratios.d_r
        d = np.array([goal_x - self.start_xy_dw[0], self.target_y_dw - self.start_xy_dw[1]])
        d /= np.linalg.norm(d)
        return float(d[0] * self.speed_m_s), float(d[1] * self.speed_m_s)


def random_shots(
    sim: SimTable, n: int, speeds_m_s: tuple[float, float], rng: np.random.Generator
) -> list[Shot]:
    """Shots from the opponent's attack and midfield rods at our goal, at speeds in the range."""
    r = sim.profile.ratios
    goal_half = 0.5 * (r.s_k + sim.profile.foot_width_dw)
    shots = []
    for _ in range(n):
        rod_x = float(rng.choice([2.0, 4.0])) * r.d_r
        start = (rod_x - 0.25 * r.d_r, float(rng.uniform(0.2, 0.8)))
        target = float(rng.uniform(0.5 - 0.8 * goal_half, 0.5 + 0.8 * goal_half))
        shots.append(Shot(start, target, float(rng.uniform(*speeds_m_s))))
    return shots


def shot_outcome(sim: SimTable, shot_started_s: float, timeout_s: float = 2.5) -> str | None:
    """'goal', 'blocked' or None (still under way), judged from the ball's true state."""
    r = sim.profile.ratios
    x, y, _ = sim.ball_xyz_dw()
    v = sim.ball_velocity_xy_m_s()
    goal_half = 0.5 * (r.s_k + sim.profile.foot_width_dw)
    if x < -0.5 * r.d_r and abs(y - 0.5) < goal_half + 0.02:
        return "goal"
    t = sim.time_s - shot_started_s
    if t > 0.05 and v[0] > 0.05:
        return "blocked"  # turned back
    if t > 0.2 and np.hypot(*v) < 0.05:
        return "blocked"  # stopped
    if t > timeout_s:
        return "blocked"
    return None


def shoot(
    sim: SimTable,
    shot: Shot,
    run: Callable[[float], None],
    *,
    aim_s: float = 0.4,
    lose: Callable[[], None] | None = None,
    step_s: float = 0.02,
) -> str:
    """Take one shot and play it out with ``run(dt)`` (the player's loop); 'goal' or 'blocked'.

    As in a game, the ball first rests at the shooter's feet for ``aim_s`` (the player sees
    it and lines up), then is struck. With ``aim_s = 0`` it appears already moving, and
    ``lose`` (e.g. the tracker's) makes the player find it cold: a harder test than a game.
    """
    lift_opponents(sim)
    if aim_s > 0:
        sim.place_ball(shot.start_xy_dw)
        if lose is not None:
            lose()
        run(aim_s)
        x, y, _ = sim.ball_xyz_dw()
        sim.place_ball((float(x), float(y)), shot.velocity_m_s(sim))
    else:
        sim.place_ball(shot.start_xy_dw, shot.velocity_m_s(sim))
        if lose is not None:
            lose()
    t0, out = sim.time_s, None
    while out is None:
        run(step_s)
        out = shot_outcome(sim, t0)
    return out


def bumped(
    camera: Camera, shift_m: float, angle_deg: float, d_w_m: float, rng: np.random.Generator
) -> Camera:
    """The camera knocked by ``shift_m`` and turned by ``angle_deg`` about a random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    d_rot = rotation_matrix(axis * math.radians(angle_deg))
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    # rotate about the camera centre, then move the centre
    R = d_rot @ camera.R
    centre = camera.position + direction * shift_m / d_w_m
    return camera.with_pose(rotation_vector(R), -R @ centre)


# -- honest shot scoring (issue 13) ---------------------------------------------------------

OUTCOMES = ("blocked", "goal", "undecided")


@dataclass
class SimState:
    """Everything needed to put a simulated table back exactly as it was (physics and drives)."""

    mj: np.ndarray
    drives: tuple[np.ndarray, ...]


def snapshot(sim: SimTable) -> SimState:
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(sim.model, spec))
    mujoco.mj_getState(sim.model, sim.data, state, spec)
    drives = tuple(a.copy() for a in (sim._p_ref, sim._v_ref, sim._v_cmd, sim._p_target, sim._pos_mode))
    return SimState(state, drives)


def restore(sim: SimTable, st: SimState) -> None:
    import mujoco

    mujoco.mj_setState(sim.model, sim.data, st.mj, mujoco.mjtState.mjSTATE_INTEGRATION)
    sim._p_ref, sim._v_ref, sim._v_cmd, sim._p_target, sim._pos_mode = (a.copy() for a in st.drives)
    mujoco.mj_forward(sim.model, sim.data)


@dataclass
class ShotJudge:
    """Decides a shot at our goal from the simulator's truth, once it has been struck.

    * ``goal``: the ball's centre crossed our goal line inside the mouth;
    * ``blocked``: it turned back (moving away from our goal) or came to rest in the field;
    * ``undecided``: neither within ``timeout_s`` of the strike (or it left the table).
    """

    sim: SimTable
    timeout_s: float = 2.5
    _still_since: float | None = None

    def __call__(self, strike_s: float | None) -> str | None:
        sim = self.sim
        r = sim.profile.ratios
        x, y, _ = sim.ball_xyz_dw()
        if strike_s is None:
            return None
        goal_half = 0.5 * (r.s_k + sim.profile.foot_width_dw)
        if x < -0.5 * r.d_r and abs(y - 0.5) < goal_half:
            return "goal"
        t = sim.time_s - strike_s
        off = not (-0.6 * r.d_r < x < r.d_l + 0.6 * r.d_r and -0.1 < y < 1.1)
        if off:
            return "undecided"
        v = sim.ball_velocity_xy_m_s()
        if t > 0.02 and v[0] > 0.1:
            return "blocked"
        if np.hypot(*v) < 0.05:
            self._still_since = sim.time_s if self._still_since is None else self._still_since
            if sim.time_s - self._still_since > 0.2:
                return "blocked"
        else:
            self._still_since = None
        return "undecided" if t > self.timeout_s else None


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % (z = 1.96) Wilson score interval of a rate k/n; (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, c - h), min(1.0, c + h)
