"""The calibration solver on exact synthetic observations (no simulator, no images).

Foosmen are projected by a known camera at the blob depth the model assumes, at the
seven rod positions calibration uses; the solver must give back the truth where it is
observable, and say what is not (METHOD §6–7).
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from foosworld.calibration.distortion import DistortionEstimate
from foosworld.calibration.solve import (
    BALL_RADIUS_RANGE_DW,
    DEFAULT_BALL_RADIUS_DW,
    FoosmanWidth,
    Observations,
    Sightings,
    SolveSettings,
    ball_radius_guess,
    solve,
)
from foosworld.camera import Camera
from foosworld.errors import CalibrationError
from foosworld.world import WorldModel, default_blob_depth

ALPHAS = (0.0, 1.0, 0.15, 0.35, 0.5, 0.65, 0.85)
LAM = -1.5e-7
SIZE = (1080, 1440)


def _observations(
    scene: SimpleNamespace, pose: str, alphas: tuple[float, ...] = ALPHAS, lam: float = LAM
) -> Observations:
    cam = scene.camera(pose, lam=lam)
    cam = Camera(cam.focal_px, cam.principal_point_px, lam, cam.rvec, cam.tvec, image_size_px=SIZE)
    truth = WorldModel(cam, scene.ratios, 0.02, blob_depth_dw=default_blob_depth(scene.ratios))
    uv = np.stack([truth.predict_foosmen_px(dict.fromkeys(scene.roles, a)) for a in alphas])
    lens = DistortionEstimate(lam, 1e-9, 1e-10, 10, 0, ())
    return Observations(Sightings.all_seen(alphas, uv), lens, SIZE)


def _ratio_errors(scene: SimpleNamespace, world: WorldModel) -> dict[str, float]:
    est, true = world.ratios.as_dict(), scene.ratios.as_dict()
    return {k: est[k] - true[k] for k in true}


CENTRE_KNOWN = SolveSettings(principal_point_std_frac=0.0)


@pytest.mark.parametrize("pose", ["oblique_a", "oblique_b", "oblique_c"])
def test_exact_oblique_views_give_the_truth(scene: SimpleNamespace, pose: str) -> None:
    sol = solve(_observations(scene, pose), CENTRE_KNOWN)
    # noise-free: what is left is the solvers' own numerics (homography, SQPnP)
    err = _ratio_errors(scene, sol.world)
    assert max(abs(v) for v in err.values()) < 1e-6, err
    assert sol.focal.focal_observable and sol.focal_used == "estimated"
    assert abs(sol.world.camera.focal_px / scene.f_px - 1) < 1e-6
    true_eye = scene.camera(pose).position
    assert np.linalg.norm(sol.world.camera.position - true_eye) < 1e-5
    assert sol.pose.rms_px < 1e-6
    assert sol.not_estimated == ()


def test_a_view_without_perspective_says_f_is_not_estimated(scene: SimpleNamespace) -> None:
    sol = solve(_observations(scene, "perpendicular"))
    assert not sol.focal.focal_observable
    assert "focal_px" in sol.not_estimated
    assert sol.focal_used.startswith("unobservable")
    assert any("focal length not estimated" in n for n in sol.notes)
    # the ratios do not depend on f (eq. 10–14)
    err = _ratio_errors(scene, sol.world)
    assert max(abs(v) for k, v in err.items() if k != "d_l") < 1e-6, err


def test_a_known_focal_length_is_used(scene: SimpleNamespace) -> None:
    obs = _observations(scene, "perpendicular")
    sol = solve(Observations(obs.sightings, obs.lens, SIZE, known_focal_px=scene.f_px))
    assert sol.focal_used == "known" and sol.world.camera.focal_px == scene.f_px
    assert abs(sol.world.ratios.d_l / scene.ratios.d_l - 1) < 1e-6


def test_hidden_sightings_are_left_out(scene: SimpleNamespace) -> None:
    obs = _observations(scene, "oblique_a")
    s = obs.sightings
    hidden = s.partly_hidden.copy()
    hidden[0, 3] = True  # a defender pressed against the wall at L
    uv = s.uv_px.copy()
    uv[0, 3] += (25.0, -10.0)  # ... whose blob centroid is off the foosman
    uv[4, 8] = np.nan  # a midfielder not found at α = 0.5
    sol = solve(Observations(Sightings(s.alphas, uv, hidden, s.off_axis), obs.lens, SIZE))
    err = _ratio_errors(scene, sol.world)
    assert max(abs(v) for v in err.values()) < 1e-6, err
    assert any("2 partly hidden" in n for n in sol.notes)


def test_without_the_walls_it_says_what_is_missing(scene: SimpleNamespace) -> None:
    obs = _observations(scene, "oblique_a", alphas=(0.15, 0.5, 0.85))
    with pytest.raises(CalibrationError, match="L .α = 0. and R .α = 1."):
        solve(obs)


def test_the_noise_floor_sets_the_focal_uncertainty(scene: SimpleNamespace) -> None:
    obs = _observations(scene, "oblique_a")
    loose = solve(obs, replace(CENTRE_KNOWN, noise_px=1.0)).focal.f_std_px
    tight = solve(obs, replace(CENTRE_KNOWN, noise_px=0.1)).focal.f_std_px
    assert tight < loose


def test_ball_radius_from_the_foosmen_width(scene: SimpleNamespace) -> None:
    r = scene.ratios
    # midfielders 100 px apart and 30 px wide: the ball is half a foosman's width
    assert ball_radius_guess(FoosmanWidth(30.0, 100.0), r) == pytest.approx(0.5 * 30.0 * r.delta_m / 100.0)
    assert ball_radius_guess(None, r) == DEFAULT_BALL_RADIUS_DW


def test_a_ball_radius_guess_stays_within_real_balls(scene: SimpleNamespace) -> None:
    # a slim figure's chest, 6 px across where the midfielders are 100 px apart, would mean
    # a ball 0.6 % of the table's width in radius: no real table has one that small
    r = scene.ratios
    lo, hi = BALL_RADIUS_RANGE_DW
    assert 0.5 * 6.0 * r.delta_m / 100.0 < lo
    assert ball_radius_guess(FoosmanWidth(6.0, 100.0), r) == pytest.approx(lo)
    assert ball_radius_guess(FoosmanWidth(90.0, 100.0), r) == pytest.approx(hi)
    assert lo < DEFAULT_BALL_RADIUS_DW < hi


def test_a_lens_the_division_model_does_not_fit_gives_no_confident_focal_length(
    scene: SimpleNamespace,
) -> None:
    """f's error bars are for pixel noise in a division-model image: with edges left far from
    straight (the arcs' λ trending with their radius), f is a guess, said so, and still used."""
    obs = _observations(scene, "oblique_a")
    fits = solve(obs, CENTRE_KNOWN)
    assert fits.focal.focal_observable
    bent = Observations(obs.sightings, replace(obs.lens, misfit_px=8.0), SIZE)
    sol = solve(bent, CENTRE_KNOWN)
    assert not sol.focal.focal_observable and "focal_px" in sol.not_estimated
    assert (
        "does not follow the one-parameter division model" in sol.focal.reason and "8 px" in sol.focal.reason
    )
    assert sol.world.camera.focal_px == pytest.approx(
        fits.world.camera.focal_px
    )  # the estimate, for the pose


def test_a_rod_seen_only_near_the_middle_uses_the_shorter_move_and_says_so(scene: SimpleNamespace) -> None:
    obs = _observations(scene, "oblique_a")
    s = obs.sightings
    hidden = s.partly_hidden.copy()
    far = ~np.isin(s.alphas, (0.35, 0.65))
    hidden[far, 1:3] = True  # the two defenders hidden (a hand at their handle) but near the middle
    sol = solve(Observations(Sightings(s.alphas, s.uv_px, hidden, s.off_axis), obs.lens, SIZE))
    err = _ratio_errors(scene, sol.world)
    assert max(abs(err[k]) for k in ("s_d", "delta_d")) < 1e-6, err
    assert any("defence rod's cross-ratios come from positions only 0.30 apart" in n for n in sol.notes)


def test_blobs_that_are_not_all_foosmen_are_refused_not_fitted(scene: SimpleNamespace) -> None:
    """Each rod's blobs collinear and equally spaced, but the attack's taken from the wrong
    place (another team's rod): no one table explains them all, and it says so."""
    obs = _observations(scene, "oblique_a")
    uv = obs.sightings.uv_px.copy()
    step = np.linalg.norm(uv[:, 9] - uv[:, 8], axis=-1).mean()
    uv[:, 8:11] += (2.0 * step, 0.0)
    with pytest.raises(CalibrationError, match="the foosmen found do not fit one table"):
        solve(Observations(Sightings.all_seen(obs.sightings.alphas, uv), obs.lens, SIZE))


@pytest.mark.parametrize("pose", ["oblique_a", "oblique_b", "oblique_c"])
def test_f_error_bars_include_the_principal_point(scene: SimpleNamespace, pose: str) -> None:
    """METHOD §4 takes the principal point at the image centre; a real camera's lies off it.
    With that allowed for, f's std grows by what a 2 % offset moves f by in this view, and f
    is observable only where the total stays within 3 %; the estimate itself is unchanged."""
    obs = _observations(scene, pose, lam=0.0)  # no lens: moving the pixels moves the centre exactly
    known = solve(obs, CENTRE_KNOWN)
    allowed = solve(obs)
    assert allowed.world.camera.focal_px == pytest.approx(known.world.camera.focal_px, rel=1e-9)
    assert allowed.focal.f_std_px > known.focal.f_std_px
    # the share is what moving the centre by 2 % of the image does to eq. 9's f
    shifts = []
    for du, dv in ((0.02 * SIZE[0], 0.0), (0.0, 0.02 * SIZE[1])):
        moved = replace(obs, sightings=replace(obs.sightings, uv_px=obs.sightings.uv_px - [du, dv]))
        # the same foosmen seen by a camera whose centre lies (du, dv) further: shift the pixels
        shifts.append(solve(moved, CENTRE_KNOWN).focal.f_px - known.focal.f_px)
    expected = np.hypot(known.focal.f_std_px, np.hypot(*shifts))
    assert allowed.focal.f_std_px == pytest.approx(expected, rel=0.05)
    if allowed.focal.focal_observable:
        assert allowed.focal.f_std_px <= 0.03 * allowed.focal.f_px
    else:
        assert "principal point" in allowed.focal.reason and "focal_px" in allowed.not_estimated
