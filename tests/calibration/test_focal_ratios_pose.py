"""Focal length (eq. 7–9, 16), ratios (eq. 10–14, keeper) and SQPnP pose: synthetic round trips."""

import math

import cv2
import numpy as np
import pytest

from foosworld.calibration.focal import estimate_focal
from foosworld.calibration.pose import intrinsic_matrix, solve_pose
from foosworld.calibration.ratios import (
    cross_ratio_from_stroke,
    estimate_ratios,
    rod_ratios_from_cross_ratios,
    stroke_spacing_from_cross_ratio,
)
from foosworld.errors import CalibrationError
from foosworld.topology import spacing_from_stroke

KEYS = ("s_k", "s_d", "s_m", "s_a", "delta_k", "delta_d", "delta_m", "delta_a")


def _max_ratio_error(est, truth):
    e, t = est.as_dict(), truth.as_dict()
    return max(abs(e[k] - t[k]) for k in KEYS)


@pytest.mark.parametrize("n_men", [2, 3, 5])
@pytest.mark.parametrize("stroke", [0.2, 0.31, 0.416, 0.648, 0.9])
def test_eq13_14_invert_eq11(stroke, n_men):
    spacing = spacing_from_stroke(stroke, n_men)
    for k in range(1, n_men):
        if abs(stroke - k * spacing) < 1e-9:
            continue
        cr = cross_ratio_from_stroke(stroke, spacing, k)
        s, d = stroke_spacing_from_cross_ratio(cr, n_men, k)
        assert (s, d) == pytest.approx((stroke, spacing), abs=1e-12)


@pytest.mark.parametrize("pose", ["oblique_a", "oblique_b", "oblique_c"])
def test_oblique_noise_free_round_trip(scene, pose):
    cam = scene.camera(pose)
    uv_L, uv_R = scene.lr_pixels(cam)
    fe = estimate_focal(uv_L, uv_R, scene.pp_px)
    assert fe.focal_observable, fe.reason
    assert fe.f_px == pytest.approx(scene.f_px, rel=0.01)
    assert fe.d_l == pytest.approx(1.64, abs=1e-3)
    for method in ("pnp", "homography"):
        est = estimate_ratios(
            uv_L, uv_R, d_l=fe.d_l, K=intrinsic_matrix(fe.f_px, scene.pp_px), keeper_method=method
        )
        assert _max_ratio_error(est.ratios, scene.ratios) < 1e-3
        assert est.ratios.d_l == pytest.approx(1.64, abs=1e-3)


@pytest.mark.parametrize("pose", ["oblique_a", "oblique_b", "oblique_c"])
def test_oblique_with_pixel_noise(scene, pose):
    rng = np.random.default_rng(2024)
    cam = scene.camera(pose)
    worst_f, worst_r = 0.0, 0.0
    for _ in range(5):
        uv_L, uv_R = scene.lr_pixels(cam, noise_px=0.3, rng=rng)
        fe = estimate_focal(uv_L, uv_R, scene.pp_px, n_samples=200, rng=rng)
        assert fe.focal_observable, fe.reason
        worst_f = max(worst_f, abs(fe.f_px / scene.f_px - 1))
        # the reported std is honest: the error is within 4 sigma
        assert abs(fe.f_px - scene.f_px) < 4 * fe.f_std_px
        est = estimate_ratios(uv_L, uv_R, d_l=fe.d_l, K=intrinsic_matrix(fe.f_px, scene.pp_px))
        worst_r = max(worst_r, _max_ratio_error(est.ratios, scene.ratios))
        assert est.ratios.d_l == pytest.approx(1.64, abs=0.02)
    assert worst_f < 0.03
    assert worst_r < 0.004


@pytest.mark.parametrize("noise_px", [0.0, 0.3])
def test_perpendicular_camera_is_not_focal_observable(scene, noise_px):
    cam = scene.camera("perpendicular")
    uv_L, uv_R = scene.lr_pixels(cam, noise_px, np.random.default_rng(5))
    fe = estimate_focal(uv_L, uv_R, scene.pp_px)
    assert not fe.focal_observable
    assert "perpendicular" in fe.reason
    # no perspective: the image aspect ratio is the world one
    assert fe.d_l_observable and fe.d_l_focal == "none"
    assert fe.d_l == pytest.approx(1.64, abs=0.01)
    est = estimate_ratios(uv_L, uv_R, d_l=fe.d_l)  # keeper by homography, needs no f
    assert _max_ratio_error(est.ratios, scene.ratios) < 0.004


@pytest.mark.parametrize("pose", ["tilt_x", "tilt_y"])
def test_tilt_about_one_edge_axis_is_flagged(scene, pose):
    cam = scene.camera(pose)
    for noise_px in (0.0, 0.3):
        uv_L, uv_R = scene.lr_pixels(cam, noise_px, np.random.default_rng(6))
        fe = estimate_focal(uv_L, uv_R, scene.pp_px)
        # never a confident wrong number: either flagged, or accurate
        if fe.focal_observable:
            assert fe.f_px == pytest.approx(scene.f_px, rel=0.03)
        else:
            assert "edge" in fe.reason
            assert not fe.d_l_observable
        # a known focal length rescues d_l
        known = estimate_focal(uv_L, uv_R, scene.pp_px, known_focal_px=scene.f_px)
        assert known.d_l_observable and known.d_l == pytest.approx(1.64, abs=0.01)
        # the f-free keeper still works
        est = estimate_ratios(uv_L, uv_R, d_l=known.d_l, keeper_method="homography")
        assert _max_ratio_error(est.ratios, scene.ratios) < 0.004


def test_cross_ratio_rods_need_no_camera_and_are_collinear(scene):
    cam = scene.camera("oblique_b", lam=0.0)
    uv_L, uv_R = scene.lr_pixels(cam)
    rods = rod_ratios_from_cross_ratios(uv_L, uv_R)
    assert set(rods) == {"defence", "midfield", "attack"}
    assert rods["midfield"].stroke == pytest.approx(0.247, abs=1e-9)
    assert rods["midfield"].collinearity_rms_px < 1e-6
    assert len(rods["midfield"].rho_pairs) == 10


def test_missing_foosman_is_an_error(scene):
    uv_L, uv_R = scene.lr_pixels(scene.camera("oblique_a"))
    uv_L[4] = np.nan
    with pytest.raises(CalibrationError, match="not detected"):
        rod_ratios_from_cross_ratios(uv_L, uv_R)


@pytest.mark.parametrize("pose", ["oblique_a", "oblique_c", "perpendicular"])
def test_sqpnp_pose_round_trip(scene, pose):
    cam = scene.camera(pose)
    xyz = np.vstack([scene.men_xyz(0.0), scene.men_xyz(1.0)])
    uv = cam.project_undistorted(xyz)
    est = solve_pose(xyz, uv, cam.K)
    assert est.rms_px < 1e-6
    assert np.allclose(est.R, cam.R, atol=1e-7)
    assert np.allclose(est.tvec, cam.tvec, atol=1e-7)
    noisy = solve_pose(xyz, uv + np.random.default_rng(0).normal(0, 0.3, uv.shape), cam.K)
    assert noisy.rms_px < 0.5
    assert math.degrees(np.linalg.norm(cv_angle(noisy.R, cam.R))) < 0.5


def cv_angle(R1, R2):
    return cv2.Rodrigues(R1 @ R2.T)[0]


def test_pose_needs_four_points():
    with pytest.raises(CalibrationError, match="≥ 4"):
        solve_pose(np.zeros((3, 3)), np.zeros((3, 2)), np.eye(3))


@pytest.mark.parametrize("pose", ["oblique_a", "oblique_b", "oblique_c"])
@pytest.mark.parametrize(("man", "off"), [(2, 0.02), (7, 0.02), (10, -0.02), (2, 0.01)])
def test_a_rod_off_eq12_widens_f_to_cover_its_error(scene, pose, man, off):
    # One rod reaches 1-2 % further or shorter than eq. 12 says (its last man at α = 1 at
    # Y = 1 + off): its rectangles are trapezoids, and eq. 9's f moves by 2-10 %, far more
    # than pixel noise explains. The rectangles then disagree, and the std scales with their
    # spread (the Birge ratio): f is reported unobservable, or its std covers the error.
    cam = scene.camera(pose)
    xyz_R = scene.men_xyz(1.0)
    xyz_R[man, 1] += off  # the defence's (2), the midfield's (7) or the attack's (10) last man
    uv_L = cam.project_undistorted(scene.men_xyz(0.0))
    fe = estimate_focal(uv_L, cam.project_undistorted(xyz_R), scene.pp_px)
    if fe.focal_observable:
        assert abs(fe.f_px - scene.f_px) < 3 * fe.f_std_px
    else:
        assert "disagree" in fe.reason or "ill-conditioned" in fe.reason
