"""Projective and metric geometry (METHOD eq. 1, 6–9, 16)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from foosworld.camera import Camera, look_at
from foosworld.geometry import (
    collinearity_rms,
    cross_ratio,
    fit_circle,
    fit_circle_kasa,
    fit_circle_taubin,
    homogeneous_cross_ratio,
    line_coordinates,
    rectangle_aspect_sq,
    rectangle_focal,
    signed_cross_ratio,
)


def _apply_h(H, pts):
    p = np.column_stack([pts, np.ones(len(pts))]) @ H.T
    return p[:, :2] / p[:, 2:3]


@settings(max_examples=200, deadline=None)
@given(
    h=st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8),
    start=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
    angle=st.floats(0, 2 * math.pi),
    step=st.floats(0.1, 3.0),
)
def test_cross_ratio_of_equally_spaced_points_is_four_thirds_under_any_homography(h, start, angle, step):
    H = np.eye(3) + 0.5 * np.array([[h[0], h[1], h[2]], [h[3], h[4], h[5]], [0.2 * h[6], 0.2 * h[7], 0.0]])
    d = np.array([math.cos(angle), math.sin(angle)])
    pts = np.array(start) + np.outer(np.arange(4) * step, d)
    w = np.column_stack([pts, np.ones(4)]) @ H.T
    if abs(np.linalg.det(H)) < 1e-2 or np.any(np.abs(w[:, 2]) < 0.05) or np.ptp(np.sign(w[:, 2])) > 0:
        return  # degenerate map, or the line crosses the horizon between the points
    img = w[:, :2] / w[:, 2:3]
    assert cross_ratio(*img) == pytest.approx(4 / 3, rel=1e-6)
    t = line_coordinates(img)
    assert signed_cross_ratio(*t) == pytest.approx(4 / 3, rel=1e-6)


def test_the_three_cross_ratios_are_one_eq_1() -> None:
    """2-D points in any order, their signed positions, and homogeneous points with w = 1 agree."""
    rng = np.random.default_rng(0)
    direction = np.array([0.6, -0.8])
    for _ in range(20):
        t = rng.uniform(-3, 3, 4)
        pts = np.array([1.0, 2.0]) + np.outer(t, direction)
        cr = signed_cross_ratio(*t)
        assert cross_ratio(*pts) == pytest.approx(cr, rel=1e-9)
        assert homogeneous_cross_ratio(*(np.array([x, 1.0]) for x in t)) == pytest.approx(cr, rel=1e-9)
    # 0, 1, 2 and the point at infinity (a vanishing point): Cr = 2
    hom = [np.array([0.0, 1.0]), np.array([1.0, 1.0]), np.array([2.0, 1.0]), np.array([1.0, 0.0])]
    assert homogeneous_cross_ratio(*hom) == pytest.approx(2.0)


def test_signed_cross_ratio_distinguishes_stroke_shorter_than_spacing():
    s, d = 0.3, 0.34  # stroke shorter than spacing (tables A–C): eq. 11 is negative
    assert signed_cross_ratio(0, d, s, s + d) == pytest.approx(s**2 / (s**2 - d**2))


def test_collinearity_rms_is_perpendicular_rms():
    rng = np.random.default_rng(0)
    x = rng.uniform(-100, 100, 500)
    off = rng.choice([-1.0, 1.0], 500)
    pts = np.column_stack([x, 0.5 * x + off * math.sqrt(1.25)])  # offsets of ±1 perpendicular
    assert collinearity_rms(pts) == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize("span", [0.3, 1.0, 3.0, 2 * math.pi])
def test_circle_fit_exact_on_noise_free_arcs(span):
    c, r = np.array([320.0, -4100.0]), 4300.0
    t = np.linspace(1.0, 1.0 + span, 300) if span < 6 else np.linspace(0, span, 300, endpoint=False)
    pts = c + r * np.column_stack([np.cos(t), np.sin(t)])
    for coeffs in (fit_circle_taubin(pts), fit_circle(pts).coeffs):
        A, bu, bv, _ = coeffs
        assert -bu / (2 * A) == pytest.approx(c[0], abs=1e-4 * r)
        assert -bv / (2 * A) == pytest.approx(c[1], abs=1e-4 * r)
    cu, cv, cr = fit_circle(pts).cu_cv_cr
    assert (cu, cv, cr) == pytest.approx((c[0], c[1], r), rel=1e-8, abs=1e-6)
    assert fit_circle(pts).rms_px < 1e-6


def test_kasa_fit_on_a_ball_outline() -> None:
    """A closed, ball-sized outline: exact without noise; with contour-pixel noise the centre
    is off by far less than the 0.5 px the tracker's partial fits are judged by."""
    c, r = np.array([101.3, 57.8]), 9.5
    t = np.linspace(0, 2 * math.pi, 60, endpoint=False)
    pts = c + r * np.column_stack([np.cos(t), np.sin(t)])
    centre, radius, rms = fit_circle_kasa(pts)
    assert np.allclose(centre, c, atol=1e-9) and radius == pytest.approx(r, rel=1e-9) and rms < 1e-9
    noisy = pts + np.random.default_rng(2).uniform(-0.5, 0.5, pts.shape)
    centre, radius, rms = fit_circle_kasa(noisy)
    assert np.linalg.norm(centre - c) < 0.15 and radius == pytest.approx(r, abs=0.15) and rms < 0.5


def test_circle_fit_handles_a_straight_line_and_noise():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 1000, 400)
    pts = np.column_stack([x, 0.2 * x + 30]) + rng.normal(0, 0.3, (400, 2))
    fit = fit_circle(pts)
    assert fit.radius_px > 1e5
    assert fit.rms_px == pytest.approx(0.3, rel=0.15)
    # noisy arc: geometric fit recovers the radius to well under a percent
    t = np.linspace(0.2, 1.0, 400)
    arc = np.array([0, 0]) + 2000 * np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0, 0.3, (400, 2))
    assert fit_circle(arc).radius_px == pytest.approx(2000, rel=2e-3)


def test_circle_fit_jacobians_are_the_derivatives_of_what_they_differentiate() -> None:
    """The LM's analytic Jacobian (distance w.r.t. (A, θ, C)) and the one that carries its
    covariance to pixel coefficients, against central differences."""
    from foosworld.geometry import _CircleResidual, _to_px_with_jacobian

    rng = np.random.default_rng(4)
    for _ in range(20):
        p = np.array([rng.normal(0, 0.3), rng.uniform(-3, 3), rng.normal(0, 0.5)])
        y = rng.normal(size=(40, 2))
        mean, scale = rng.normal(0, 500, 2), float(rng.uniform(5, 300))
        numeric_d, numeric_px = np.empty((40, 3)), np.empty((4, 3))
        for i in range(3):
            h = np.zeros(3)
            h[i] = 1e-6
            numeric_d[:, i] = (_CircleResidual(y).resid(p + h) - _CircleResidual(y).resid(p - h)) / 2e-6
            hi, lo = _to_px_with_jacobian(p + h, mean, scale)[0], _to_px_with_jacobian(p - h, mean, scale)[0]
            numeric_px[:, i] = (hi - lo) / 2e-6
        assert np.allclose(_CircleResidual(y).jac(p), numeric_d, rtol=1e-5, atol=1e-7)
        coeffs, G = _to_px_with_jacobian(p, mean, scale)
        assert np.abs(G - numeric_px).max() <= 1e-6 * np.abs(G).max()  # its entries span 7 decades
        A, bu, bv, C = coeffs
        assert bu * bu + bv * bv - 4 * A * C == pytest.approx(1.0)


def test_fit_circles_is_fit_circle_for_many_arcs_at_once() -> None:
    from foosworld.geometry import fit_circles

    rng = np.random.default_rng(7)
    chains = []
    for _ in range(30):
        c, r = rng.normal(0, 3000, 2), float(rng.uniform(50, 1e5))
        t = rng.uniform(0, 6) + np.linspace(
            0, rng.uniform(0.01, 2) * min(1.0, 400 / r), int(rng.integers(3, 400))
        )
        chains.append(c + r * np.column_stack([np.cos(t), np.sin(t)]) + rng.normal(0, 0.4, (len(t), 2)))
    chains += [np.zeros((2, 2)), np.ones((5, 2)), np.column_stack([np.arange(50.0), 3 * np.arange(50.0)])]
    many = fit_circles(chains)
    for pts, fit in zip(chains, many, strict=True):
        try:
            one = fit_circle(pts)
        except ValueError:
            assert fit is None
            continue
        assert fit is not None
        assert fit.rms_px == pytest.approx(one.rms_px, rel=1e-6, abs=1e-9)
        assert np.allclose(fit.coeffs, one.coeffs, rtol=1e-5, atol=1e-9 * np.abs(one.coeffs).max())
        assert np.allclose(fit.cov_unit, one.cov_unit, rtol=1e-4, atol=1e-6 * np.abs(one.cov_unit).max())


def _rect_image(eye, f=1152.0, w=0.47, h=1.0):
    rvec, tvec = look_at(np.array(eye), np.array([0.8, 0.5, 0]), np.array([-1.0, 0, 0]))
    cam = Camera(f, (540.0, 720.0), 0.0, rvec, tvec)
    corners = np.array([[0.5, 0, 0], [0.5 + w, 0, 0], [0.5, h, 0], [0.5 + w, h, 0]])
    return cam.project_undistorted(corners)


@pytest.mark.parametrize("eye", [(0.3, -0.8, -1.4), (1.5, 1.7, -1.2), (-0.3, -0.3, -1.5)])
def test_rectangle_focal_closed_form_and_aspect(eye):
    m = _rect_image(eye)
    r = rectangle_focal(m, (540.0, 720.0))
    assert r.f_px == pytest.approx(1152.0, rel=1e-9)
    assert r.conditioning > 0.01
    assert rectangle_aspect_sq(r.n_w, r.n_h, r.f_px) == pytest.approx(0.47**2, rel=1e-9)


def test_rectangle_focal_degenerate_views():
    perp = rectangle_focal(_rect_image((0.8, 0.5, -1.9)), (540.0, 720.0))
    assert math.isnan(perp.f2_px2) or perp.conditioning == 0.0
    assert rectangle_aspect_sq(perp.n_w, perp.n_h, None) == pytest.approx(0.47**2, rel=1e-9)
    edge = rectangle_focal(_rect_image((0.8, -0.8, -1.6)), (540.0, 720.0))
    assert edge.conditioning < 1e-6
