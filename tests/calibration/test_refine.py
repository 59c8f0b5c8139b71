"""Joint refinement of f, λ, pose, ratios, d_l and blob height (METHOD §8, Beyond)."""

from dataclasses import replace

import numpy as np
import pytest

from foosworld.calibration.refine import KnownPoints, MenObservations, RefineSettings, refine
from foosworld.errors import CalibrationError
from foosworld.topology import TopologyRatios

LAM = -153e-9
INIT_RATIOS = TopologyRatios.from_strokes(
    {"keeper": 0.28, "defence": 0.64, "midfield": 0.25, "attack": 0.41}, 1.60
)


def _observations(scene, cam, rng, n_frames=30, noise_px=0.3, blob_z_over_dr=0.0):
    alphas = rng.uniform(0, 1, (n_frames, 4))
    alphas[0], alphas[-1] = 0.0, 1.0
    z = blob_z_over_dr * scene.ratios.d_r
    uv = np.stack(
        [cam.project(scene.men_xyz(dict(zip(scene.roles, a, strict=True)), z_dw=z)) for a in alphas]
    )
    return MenObservations(alphas, uv + rng.normal(0, noise_px, uv.shape))


def _centre_spot(scene, cam):
    r = scene.ratios
    uv = cam.project(np.array([[0.5 * r.d_l, 0.5, r.d_h]]))
    return KnownPoints(np.array([0.5]), np.array([0.5]), np.array([1.0]), uv)


def _perturbed(cam):
    return replace(
        cam, focal_px=cam.focal_px * 1.05, lam=cam.lam * 0.9, rvec=cam.rvec + 0.01, tvec=cam.tvec * 1.02
    )


@pytest.mark.parametrize("pose", ["oblique_a", "oblique_b", "oblique_c"])
def test_oblique_joint_refinement(scene, pose):
    rng = np.random.default_rng(10)
    cam = scene.camera(pose, lam=LAM)
    res = refine(
        _perturbed(cam), INIT_RATIOS, _observations(scene, cam, rng), settings=RefineSettings(noise_px=0.3)
    )
    assert res.success and res.focal_observable
    assert res.rms_px == pytest.approx(0.3, rel=0.15)
    assert res.camera.focal_px == pytest.approx(scene.f_px, rel=0.01)
    assert abs(res.camera.focal_px - scene.f_px) < 4 * res.std["f_px"]
    assert res.camera.lam == pytest.approx(LAM, rel=0.05)
    est, true = res.ratios.as_dict(), scene.ratios.as_dict()
    assert max(abs(est[k] - true[k]) for k in TopologyRatios.KEYS if k != "d_l") < 1e-3
    assert est["d_l"] == pytest.approx(true["d_l"], abs=0.01)


def test_one_edge_tilt_f_unobservable_from_foosmen_alone_but_not_with_the_centre_spot(scene):
    rng = np.random.default_rng(11)
    cam = scene.camera("tilt_x", lam=LAM)
    obs = _observations(scene, cam, rng)
    alone = refine(_perturbed(cam), INIT_RATIOS, obs, settings=RefineSettings(noise_px=0.3))
    assert not alone.focal_observable
    assert alone.std["f_px"] > 0.1 * scene.f_px
    assert "do not determine f" in alone.reason
    spot = refine(
        _perturbed(cam),
        INIT_RATIOS,
        obs,
        known_points=_centre_spot(scene, cam),
        settings=RefineSettings(noise_px=0.3),
    )
    assert spot.focal_observable
    assert spot.camera.focal_px == pytest.approx(scene.f_px, rel=0.03)
    assert spot.ratios.d_l == pytest.approx(1.64, abs=0.02)


def test_known_focal_fixes_d_l_in_the_degenerate_pose(scene):
    rng = np.random.default_rng(12)
    cam = scene.camera("tilt_y", lam=LAM)
    init = replace(_perturbed(cam), focal_px=scene.f_px)
    res = refine(init, INIT_RATIOS, _observations(scene, cam, rng), settings=RefineSettings(fix_focal=True))
    assert res.camera.focal_px == scene.f_px and res.std["f_px"] == 0.0
    assert res.ratios.d_l == pytest.approx(1.64, abs=0.01)


def test_blob_height_needs_off_plane_features_and_then_is_recovered(scene):
    rng = np.random.default_rng(13)
    cam = scene.camera("oblique_a", lam=LAM)
    obs = _observations(scene, cam, rng, blob_z_over_dr=0.25)
    settings = RefineSettings(noise_px=0.3, fit_blob_height=True)
    alone = refine(_perturbed(cam), INIT_RATIOS, obs, settings=settings)
    assert alone.std["blob_z_over_dr"] > 1.0  # a gauge of the camera translation
    assert alone.notes
    spot = refine(_perturbed(cam), INIT_RATIOS, obs, known_points=_centre_spot(scene, cam), settings=settings)
    assert spot.blob_z_over_dr == pytest.approx(0.25, abs=0.02)
    # ignoring the blob height puts the camera several cm (of d_w = 64 cm) off
    ignored = refine(_perturbed(cam), INIT_RATIOS, obs, settings=RefineSettings(noise_px=0.3))
    err_fit = np.linalg.norm(spot.camera.position - cam.position)
    err_ignored = np.linalg.norm(ignored.camera.position - cam.position)
    assert err_fit < 0.3 * err_ignored


def test_too_few_observations_is_an_error(scene):
    cam = scene.camera("oblique_a", lam=LAM)
    obs = _observations(scene, cam, np.random.default_rng(0), n_frames=2)
    obs = MenObservations(obs.alphas, np.where(np.arange(11)[None, :, None] < 2, obs.uv_px, np.nan))
    with pytest.raises(CalibrationError, match="observe more frames"):
        refine(cam, INIT_RATIOS, obs)
