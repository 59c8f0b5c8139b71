"""Distortion λ from curved straight edges (METHOD §6, eq. 6) on synthetic table images."""

import numpy as np
import pytest

from foosworld.calibration.distortion import (
    ArcLambda,
    arc_lambda,
    combine_arcs,
    estimate_distortion,
    frame_arcs,
)
from foosworld.camera import distort_px
from foosworld.errors import CalibrationError
from foosworld.geometry import fit_circle


@pytest.mark.parametrize("lam", [-153e-9, -400e-9])
def test_lambda_within_five_percent_on_synthetic_table_images(scene, lam):
    rng = np.random.default_rng(7)
    frames = [scene.image(lam, rng=rng) for _ in range(2)]
    est = estimate_distortion(frames)
    assert est.lam == pytest.approx(lam, rel=0.05)
    assert est.n_arcs >= 20
    assert est.lam_std < 0.05 * abs(lam)


@pytest.mark.parametrize("roll_deg", [30.0, 45.0, 60.0, 90.0])
def test_lambda_does_not_depend_on_the_camera_roll(scene, roll_deg):
    """Nothing in eq. 6 knows the image axes: a table seen rolled gives the same λ.

    Canny draws diagonal edges as staircases whose step pixels have three neighbours;
    taken for junctions they used to cut every diagonal edge into pieces (issue 11:
    "0 usable edge arcs" for a table lying diagonally in the image).
    """
    lam = -153e-9
    rng = np.random.default_rng(7)
    frames = [scene.image(lam, rng=rng, roll_deg=roll_deg) for _ in range(2)]
    est = estimate_distortion(frames)
    assert est.lam == pytest.approx(lam, rel=0.05)
    assert est.n_arcs >= 20


def test_no_distortion_gives_small_lambda(scene):
    est = estimate_distortion(scene.image(0.0, rng=np.random.default_rng(3)))
    assert abs(est.lam) < 3e-9  # |λ| below ~2e-9 has only sub-pixel effect (METHOD §4)


def test_centre_circle_is_rejected(scene):
    # The 150 px centre circle would imply |λ| ~ 4e-5; none of the used arcs may come from it.
    arcs = frame_arcs(scene.image(-153e-9, rng=np.random.default_rng(4)))
    assert all(a.radius_px > 540 for a in arcs)
    assert all(abs(a.lam) < 2e-6 for a in arcs)


def test_arc_lambda_is_eq6_and_exact_for_a_distorted_line():
    lam, p0 = -250e-9, np.array([540.0, 720.0])
    t = np.linspace(-600, 600, 500)
    line_u = np.column_stack([t + 540, 0.3 * t + 720 + 450])  # undistorted straight line
    pts = distort_px(line_u, lam, p0)
    fit = fit_circle(pts)
    est, std = arc_lambda(fit, p0)
    assert est == pytest.approx(lam, rel=1e-6)
    cu, cv, cr = fit.cu_cv_cr
    u0, v0 = p0
    inv = u0**2 + v0**2 - 2 * cu * u0 - 2 * cv * v0 + cu**2 + cv**2 - cr**2  # eq. 6 as written
    assert 1 / inv == pytest.approx(lam, rel=1e-6)


def test_too_few_arcs_is_an_error_that_says_what_to_do():
    blank = np.full((200, 300), 90, np.uint8)
    with pytest.raises(CalibrationError, match="straight edges"):
        estimate_distortion(blank)
    with pytest.raises(CalibrationError, match="usable edge arcs"):
        combine_arcs([])


def test_same_seed_same_estimate(scene):
    a = estimate_distortion(scene.image(-153e-9, rng=np.random.default_rng(11)))
    b = estimate_distortion(scene.image(-153e-9, rng=np.random.default_rng(11)))
    assert a.lam == b.lam and a.n_arcs == b.n_arcs


def _arcs_at_radii(lam_of_r, rng, n=40, lam_sem=2e-9):
    r = rng.uniform(150.0, 800.0, n)
    return [
        ArcLambda(float(lam_of_r(ri) + rng.normal(0, lam_sem)), lam_sem, 200, 5000.0, 0.3, 0, float(ri))
        for ri in r
    ]


def test_a_division_lens_has_no_misfit_and_a_lens_with_higher_terms_has_one():
    """One λ fits a division lens's edges wherever they lie; a lens whose arcs' λ trends with
    their distance from the centre (Brown–Conrady k2, a fisheye) is flagged, in pixels."""
    rng = np.random.default_rng(4)
    division = combine_arcs(_arcs_at_radii(lambda r: -150e-9, rng))
    assert division.misfit_px == 0.0
    trend = combine_arcs(_arcs_at_radii(lambda r: -150e-9 - 1e-13 * r**2, rng))
    # λ spans 1e-13·(800² − 150²) ≈ 6e-8 over the arcs: at r = 800 px that is about 30 px
    assert 10.0 < trend.misfit_px < 60.0
