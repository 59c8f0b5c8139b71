"""Calibrate a simulated table and compare the estimate with the simulator's truth.

The calibration itself (:func:`foosworld.calibration.pipeline.calibrate`) never sees the
truth; only :func:`compare` does, afterwards.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from foosworld.calibration.pipeline import CalibrationResult, CalibrationSettings, calibrate
from foosworld.camera import Camera
from foosworld.jsonio import json_safe
from foosworld.sim.profiles import TableProfile, load_profile


def truth_dict(profile: TableProfile, camera: Camera) -> dict[str, Any]:
    """The quantities calibration estimates, as the simulator set them."""
    return {
        "focal_px": float(camera.focal_px),
        "lambda": float(camera.lam),
        "principal_point_px": [float(x) for x in camera.principal_point_px],
        "ratios": profile.ratios.as_dict(),
        "rvec": camera.rvec.tolist(),
        "tvec": camera.tvec.tolist(),
    }


def compare(result: CalibrationResult, profile: TableProfile, camera: Camera) -> dict[str, Any]:
    """Errors of the estimate against the truth (relative for f, λ, d_l; absolute for ratios)."""
    est = result.world
    true_r = profile.ratios.as_dict()
    est_r = est.ratios.as_dict()
    ratio_err = {k: est_r[k] - true_r[k] for k in true_r if k != "d_l"}
    lam_rel = (est.camera.lam - camera.lam) / camera.lam if camera.lam != 0 else est.camera.lam
    # camera position error in cm: the pose is what the ball back-projection depends on
    pos_err_dw = float(np.linalg.norm(est.camera.position - camera.position))
    return {
        "focal_rel": float(est.camera.focal_px / camera.focal_px - 1.0),
        "lambda_rel": float(lam_rel),
        "ratios_max_abs": float(max(abs(v) for v in ratio_err.values())),
        "ratios": ratio_err,
        "d_l_rel": float(est.ratios.d_l / profile.ratios.d_l - 1.0),
        "reprojection_px": float(result.refined.rms_px if result.refined else result.pose.rms_px),
        "camera_position_cm": pos_err_dw * profile.width_cm,
    }


def run(
    table: str | TableProfile = "eutaft",
    camera: Camera | None = None,
    *,
    pose: int | None = 2,
    light: str = "bright",
    seed: int = 0,
    focal_px: float | None = None,
    team_colour: str | None = None,
    settings: CalibrationSettings | None = None,
    progress: Callable[[str], None] | None = None,
    sim_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Build the scene, calibrate it, and report estimate, truth, error and timing as a dict.

    ``sim_options`` are further :class:`foosworld.sim.table.SimTable` arguments (noise, camera
    effects, people; :func:`foosworld.sim.options.scene_options`); they override ``light``/``seed``.
    """
    from foosworld.sim.poses import reference_pose
    from foosworld.sim.table import SimTable

    profile = table if isinstance(table, TableProfile) else load_profile(table)
    cam = camera if camera is not None else reference_pose(pose or 2, profile)
    cfg = settings or CalibrationSettings(layout=profile.layout)
    cfg = replace(
        cfg,
        focal_px=focal_px if focal_px is not None else cfg.focal_px,
        team_colour=team_colour if team_colour is not None else cfg.team_colour,
    )
    sim = SimTable(profile, cam, **{"light": light, "seed": seed, **(sim_options or {})})
    try:
        result = calibrate(sim.frames, sim.rods, sim.clock, cfg, progress=progress)
    finally:
        sim.close()
    out = {
        "table": profile.name,
        "pose": pose,
        "light": light,
        "seed": seed,
        "estimate": result.estimate_dict(),
        "truth": truth_dict(profile, cam),
        "error": compare(result, profile, cam),
        "timing_s": {
            "total": result.total_s,
            "compute": result.compute_s,
            "compute_cpu": result.compute_cpu_s,
        },
        "notes": list(result.notes),
    }
    return json_safe(out)
