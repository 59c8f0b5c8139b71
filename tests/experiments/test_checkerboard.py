"""Checkerboard baseline: the rendered board is where the camera model puts it, and OpenCV recovers f."""

from __future__ import annotations

import numpy as np
import pytest

from foosworld.experiments import checkerboard as cb
from foosworld.sim.poses import default_intrinsics


def test_rendered_corners_are_where_the_camera_projects_them() -> None:
    cam = default_intrinsics()
    rng = np.random.default_rng(3)
    rvec, tvec = cb.random_board_pose(cam, rng)
    img = cb.render_board(cam, rvec, tvec, rng)
    corners = cb.detect_corners(img)
    assert corners is not None
    uv_true = cam.with_pose(rvec, tvec).project(cb.board_corners())
    c = corners.reshape(-1, 2)
    # OpenCV may number the symmetric grid from either end
    err = min(np.abs(c - uv_true).max(), np.abs(c[::-1] - uv_true).max())
    assert err < 0.3


def test_same_seed_same_image() -> None:
    cam = default_intrinsics()
    a = cb.render_board(cam, *cb.random_board_pose(cam, np.random.default_rng(1)), np.random.default_rng(2))
    b = cb.render_board(cam, *cb.random_board_pose(cam, np.random.default_rng(1)), np.random.default_rng(2))
    assert np.array_equal(a, b)


def test_lambda_equivalent_of_a_pure_division_lens_is_close() -> None:
    cam = default_intrinsics()
    res = cb.calibrate_checkerboard(cam, n_views=6, seed=5)
    assert res["estimate"]["focal_px"] == pytest.approx(cam.focal_px, rel=0.01)
    assert res["estimate"]["lambda_fit_rms_px"] < 0.5
    assert res["estimate"]["lambda_equivalent"] == pytest.approx(cam.lam, rel=0.1)
