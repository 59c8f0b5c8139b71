import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from foosworld.camera import (
    Camera,
    ball_xy_perpendicular,
    distort_px,
    look_at,
    perpendicular_camera,
    undistort_px,
)

PP = np.array([540.0, 720.0])


@settings(max_examples=200, deadline=None)
@given(u=st.floats(-100, 1180), v=st.floats(-100, 1540), lam=st.sampled_from([0.0, -153e-9, -400e-9, 80e-9]))
def test_undistort_inverts_distort(u, v, lam):
    uv = np.array([u, v])
    back = undistort_px(distort_px(uv, lam, PP), lam, PP)
    if np.all(np.isfinite(back)):
        np.testing.assert_allclose(back, uv, atol=1e-6)


def test_distortion_round_trip_vectorised():
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [1080, 1440], size=(10_000, 2))
    for lam in (0.0, -153e-9, -400e-9):
        np.testing.assert_allclose(undistort_px(distort_px(uv, lam, PP), lam, PP), uv, atol=1e-6)
        np.testing.assert_allclose(distort_px(undistort_px(uv, lam, PP), lam, PP), uv, atol=1e-6)


def test_barrel_lambda_is_negative():
    # METHOD §4: with eq. 4 as written, barrel distortion compresses the periphery: r_u > r_d
    corner = np.array([0.0, 0.0])
    und = undistort_px(corner, -153e-9, PP)
    assert np.linalg.norm(und - PP) > np.linalg.norm(corner - PP)


def _oblique_camera() -> Camera:
    rvec, tvec = look_at(np.array([-0.6, -0.3, -1.4]), np.array([0.82, 0.5, 0.1]), np.array([-1.0, 0, 0]))
    return Camera(1152.0, (540.0, 720.0), -153e-9, rvec, tvec)


def test_look_at_points_the_optical_axis():
    cam = _oblique_camera()
    uv = cam.project(np.array([[0.82, 0.5, 0.1]]))
    np.testing.assert_allclose(uv[0], PP, atol=1e-9)
    np.testing.assert_allclose(cam.position, [-0.6, -0.3, -1.4], atol=1e-12)


@pytest.mark.parametrize("z", [0.0, 0.095])
def test_ball_backprojection_is_exact(z):
    cam = _oblique_camera()
    rng = np.random.default_rng(1)
    xy = rng.uniform([0, 0], [1.64, 1.0], size=(50, 2))
    uv = cam.project(np.column_stack([xy, np.full(len(xy), z)]))
    np.testing.assert_allclose(cam.backproject_to_plane(uv, z), xy, atol=1e-6)


def test_perpendicular_backprojection_paths_agree():
    cam = perpendicular_camera(0.4, (-0.7, -0.4), 1.6 / 1152.0, 1152.0, (540.0, 720.0), -153e-9)
    rng = np.random.default_rng(2)
    xy = rng.uniform([0, 0], [1.64, 1.0], size=(50, 2))
    z = 0.117
    uv = cam.project(np.column_stack([xy, np.full(len(xy), z)]))
    np.testing.assert_allclose(ball_xy_perpendicular(uv, cam, z), xy, atol=1e-6)
    np.testing.assert_allclose(cam.backproject_to_plane(uv, z), xy, atol=1e-6)
    with pytest.raises(ValueError, match="straight down"):
        ball_xy_perpendicular(uv, _oblique_camera(), z)


@pytest.mark.parametrize("z", [0.0, 0.117])
def test_one_pixel_backprojection_is_the_batched_one(z):
    # the play loop's per-frame path (plain floats, Cramer's rule) against the batched solve
    cam = _oblique_camera()
    rng = np.random.default_rng(3)
    uv = rng.uniform([0, 0], [1080, 1440], size=(50, 2))
    batched = cam.backproject_to_plane(uv, z)
    one = np.array([cam.backproject_point(float(u), float(v), z) for u, v in uv])
    np.testing.assert_allclose(one, batched, rtol=1e-9, atol=1e-12)
    xy = np.array([[0.3, 0.2], [1.4, 0.9]])
    px = cam.project(np.column_stack([xy, np.full(2, z)]))
    np.testing.assert_allclose([cam.backproject_point(*p, z) for p in px.tolist()], xy, atol=1e-6)
