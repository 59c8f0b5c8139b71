"""Calibration on rendered MuJoCo frames of the simulated EUTAFT table (reference poses 2, 3)."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from foosworld.calibration.distortion import estimate_distortion  # noqa: E402
from foosworld.calibration.focal import estimate_focal  # noqa: E402
from foosworld.calibration.ratios import estimate_ratios  # noqa: E402
from foosworld.camera import undistort_px  # noqa: E402
from foosworld.sim.poses import reference_pose  # noqa: E402
from foosworld.sim.table import SimTable  # noqa: E402

ROLES = ("keeper", "defence", "midfield", "attack")


def _lr(pose):
    table = SimTable("eutaft", seed=0)
    cam = reference_pose(pose, table.profile)
    table.set_camera(cam)
    table.set_alphas({r: 0.0 for r in ROLES})
    table.step(0.3)
    frame, _ = table.render()
    uv_L = np.array(table.truth()["foosmen_px"], float)
    table.set_alphas({r: 1.0 for r in ROLES})
    table.step(0.3)
    uv_R = np.array(table.truth()["foosmen_px"], float)
    truth = table.profile.ratios
    table.close()
    return cam, frame, uv_L, uv_R, truth


def test_lambda_focal_and_ratios_on_sim_pose_2():
    cam, frame, uv_L, uv_R, truth = _lr(2)
    dist = estimate_distortion(frame)
    assert dist.lam == pytest.approx(cam.lam, rel=0.05)
    # foosmen blob centroids (label-image truth), undistorted with the estimated λ
    center = cam.center_px
    L, R = undistort_px(uv_L, dist.lam, center), undistort_px(uv_R, dist.lam, center)
    fe = estimate_focal(L, R, cam.principal_point_px)
    assert fe.focal_observable, fe.reason
    assert fe.f_px == pytest.approx(cam.focal_px, rel=0.03)
    est = estimate_ratios(L, R, d_l=fe.d_l, keeper_method="homography")
    e, t = est.ratios.as_dict(), truth.as_dict()
    assert max(abs(e[k] - t[k]) for k in t if k != "d_l") < 0.004
    assert e["d_l"] == pytest.approx(t["d_l"], abs=0.03)


def test_little_perspective_pose_3_is_flagged():
    cam, _, uv_L, uv_R, _ = _lr(3)
    fe = estimate_focal(cam.undistort(uv_L), cam.undistort(uv_R), cam.principal_point_px)
    assert not fe.focal_observable
    assert fe.reason
