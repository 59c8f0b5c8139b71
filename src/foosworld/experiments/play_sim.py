"""The player on the simulator, judged by the simulator's truth (METHOD §8, Tables VI/VIII).

Everything the player does goes through FrameSource and Rods; the truth (where the
ball and the foosmen really are) is read only here, to score it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from foosworld.calibration.pipeline import CalibrationResult, CalibrationSettings, calibrate
from foosworld.camera import Camera
from foosworld.control.limits import RodLimits
from foosworld.progress import Progress
from foosworld.runtime.play import PlayLoop, PlaySettings
from foosworld.runtime.session import start_play
from foosworld.runtime.tick import Tick
from foosworld.sim import scenarios
from foosworld.sim.poses import reference_pose
from foosworld.sim.profiles import TableProfile, load_profile
from foosworld.sim.table import SimTable


@dataclass
class Session:
    """A calibrated simulated table with its player."""

    sim: SimTable
    calib: CalibrationResult
    loop: PlayLoop
    ticks: list[Tick] = field(default_factory=list)


def new_session(
    sim: SimTable,
    *,
    focal_px: float | None = None,
    play: PlaySettings | None = None,
    progress: Progress | None = None,
    principal_point_std_frac: float | None = None,
) -> Session:
    """Calibrate ``sim`` (from :func:`new_sim`) from scratch, put a ball down and identify it.

    ``sim`` stays the caller's, so it keeps the table when calibration fails.
    ``principal_point_std_frac``: as :class:`CalibrationSettings` (None: its default).
    """
    profile = sim.profile
    cfg = CalibrationSettings(layout=profile.layout, focal_px=focal_px)
    if principal_point_std_frac is not None:
        cfg = replace(cfg, principal_point_std_frac=principal_point_std_frac)
    calib = calibrate(sim.frames, sim.rods, sim.clock, cfg, progress=progress)
    # the ball goes on the field where nothing hides it: in front of our midfield
    sim.place_ball((3.5 * profile.ratios.d_r, 0.5))
    sim.step(0.05)
    loop, _ = start_play(sim.frames, sim.rods, sim.clock, calib, play)
    return Session(sim, calib, loop)


def new_sim(
    table: str | TableProfile = "eutaft",
    pose: int = 2,
    seed: int = 0,
    *,
    light: str = "bright",
    camera: Camera | None = None,
    rod_limits: RodLimits | None = None,
) -> SimTable:
    """The simulated table at a reference pose (or ``camera``), its rods within ``rod_limits``."""
    profile = table if isinstance(table, TableProfile) else load_profile(table)
    sim = SimTable(
        profile, camera if camera is not None else reference_pose(pose, profile), light=light, seed=seed
    )
    if rod_limits is not None:
        sim.set_slide_limits(rod_limits.speed_m_s, rod_limits.accel_m_s2)
    return sim


def static_ball_alignment(
    table: str | TableProfile = "eutaft",
    pose: int = 2,
    seed: int = 0,
    *,
    focal_px: float | None = None,
    light: str = "bright",
    settle_s: float = 1.2,
    session: Session | None = None,
) -> dict[str, Any]:
    """Rod alignment error with the ball still at six positions (METHOD §8, Table VI).

    For each position the player runs ``settle_s`` of simulated time (the ROI scan finds
    the ball first, then the rods move); then the distance
    in Y between the ball and the nearest foosman of the rod in reach is measured from
    the simulator's truth, in cm. The ball's estimated table position is reported too
    (as the original's Fig. 11).
    """
    s = session or new_session(new_sim(table, pose, seed, light=light), focal_px=focal_px)
    out = []
    for sb in scenarios.static_ball_positions(s.sim):
        s.sim.place_ball(sb.xy_dw)
        s.loop.tracker.lose()  # the ball was put down elsewhere: the player has to find it
        s.loop.run(settle_s)
        tk = s.loop.tick()
        est = None if tk.ball_xy_dw is None else [float(v) for v in tk.ball_xy_dw]
        true = [float(v) for v in s.sim.ball_xyz_dw()[:2]]
        out.append(
            {
                "ball_xy_true_dw": true,
                "ball_xy_est_dw": est,
                "rod": sb.role,
                "alignment_cm": scenarios.alignment_cm(s.sim, sb.role),
            }
        )
    errs = np.array([p["alignment_cm"] for p in out])
    return {
        "table": s.sim.profile.name,
        "pose": pose,
        "seed": seed,
        "positions": out,
        "mean_cm": float(errs.mean()),
        "max_cm": float(errs.max()),
    }
