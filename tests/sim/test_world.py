"""The varied simulated world against its own truth: lenses, camera effects, tables, people, light."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from foosworld.camera import Camera
from foosworld.sim.effects import CameraEffects
from foosworld.sim.lens import Lens, LensCamera, best_division_lambda, make_camera, monotonic_over
from foosworld.sim.poses import corners_in_view, reference_pose
from foosworld.sim.profiles import ProfileError, load_profile, profile_from_dict
from foosworld.sim.render import label_centroids
from foosworld.sim.scene import LABEL_MARKER0, LIGHTS, MARKER_RADIUS_DW, People
from foosworld.sim.table import SimTable
from foosworld.topology import Eq12Warning, TableLayoutError, TopologyRatios

EUTAFT = load_profile("eutaft")
R = EUTAFT.ratios
BROWN = Lens("brown", k=(-0.22, 0.05, -0.004), p=(0.0012, -0.0008))
FISHEYE = Lens("fisheye", max_theta_deg=70.0)


def _points() -> np.ndarray:
    z = -0.07
    return np.array(
        [
            [-0.12, -0.02, z],
            [R.d_l + 0.12, -0.02, z],
            [-0.12, 1.02, z],
            [R.d_l + 0.12, 1.02, z],
            [0.5 * R.d_r, 0.5, 0.06],
            [3.5 * R.d_r, 0.2, 0.08],
            [5.5 * R.d_r, 0.75, 0.04],
            [R.d_l / 2, 0.5, -0.1],
        ]
    )


@pytest.mark.parametrize("lens, focal", [(BROWN, 800.0), (FISHEYE, 520.0)])
@pytest.mark.parametrize("pose", [2, 4])
def test_lens_frames_put_table_points_where_the_sim_says(lens, focal, pose):
    """Markers at known table points, rendered through a Brown–Conrady or fisheye lens with the
    principal point off centre: their label centroids lie where ``camera.project`` puts them."""
    intr = make_camera(focal, (540 + 0.035 * 1080, 720 - 0.03 * 1440), lens, (1080, 1440))
    cam = reference_pose(pose, EUTAFT, intr)
    assert isinstance(cam, LensCamera) and corners_in_view(cam, EUTAFT)
    sim = SimTable(EUTAFT, cam, seed=1, n_markers=8)
    try:
        pts = _points()
        for k, p in enumerate(pts):
            sim.set_marker(k, p)
        labels = sim.labels()
        cent = label_centroids(labels, sim.scene.n_labels)[LABEL_MARKER0 : LABEL_MARKER0 + len(pts)]
        counts = np.bincount(labels.ravel(), minlength=sim.scene.n_labels)[LABEL_MARKER0:]
        uv = cam.project(pts)
        depth = cam.to_cam(pts)[:, 2]
        # the lens shrinks a blob towards the edge: compare with the area it has there
        scale = np.array([_local_scale(cam, p) for p in uv])
        area = np.pi * (MARKER_RADIUS_DW * cam.focal_px / depth) ** 2 * scale
        seen = counts[: len(pts)] > 0.85 * area
        assert seen.sum() >= 6, f"only {seen.sum()} markers unoccluded"
        err = np.linalg.norm(cent - uv, axis=1)[seen]
        assert err.max() < 0.5, f"reprojection errors {err.round(3)} px"
        assert sim.truth()["camera"]["lens"]["model"] == lens.model
    finally:
        sim.close()


def _local_scale(cam: Camera, uv: np.ndarray) -> float:
    """Area ratio distorted/undistorted of the lens at pixel ``uv`` (the Jacobian's determinant)."""
    h = 0.5
    und = cam.undistort(np.array([uv, uv + [h, 0], uv + [0, h]]))
    J = np.column_stack([und[1] - und[0], und[2] - und[0]]) / h
    return float(1.0 / abs(np.linalg.det(J)))


def test_lens_models_invert_and_the_division_path_is_the_plain_camera():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.9, 0.9, (500, 2))
    for lens in (BROWN, FISHEYE):
        back = lens.undistort_normalised(lens.distort_normalised(x))
        assert np.nanmax(np.abs(back - x)) < 1e-9
    div = make_camera(1152.0, (540.0, 720.0), Lens("division", lam=-153e-9), (1080, 1440))
    assert type(div) is Camera and div.lam == -153e-9
    # a barrel lens's best division λ is negative and maps the image close to its truth
    cam = make_camera(800.0, (540.0, 720.0), BROWN, (1080, 1440))
    assert cam.lam < 0 and cam.lam == pytest.approx(best_division_lambda(cam))
    assert not monotonic_over(Lens("brown", k=(-0.6, 0.0, 0.0)), 1.2)
    # beyond its image circle a fisheye images nothing
    fish = make_camera(300.0, (540.0, 720.0), FISHEYE, (1080, 1440))
    assert not np.all(np.isfinite(fish.undistort(np.array([[0.0, 0.0]]))))


def test_camera_effects_vignetting_white_balance_jpeg_and_motion_blur():
    cam = reference_pose(1, EUTAFT)
    plain = SimTable(EUTAFT, cam, seed=2, noise_sigma=0.0)
    fx = CameraEffects(exposure_s=1 / 100, vignetting=0.4, white_balance_rgb=(1.2, 1.0, 0.8), jpeg_quality=40)
    odd = SimTable(EUTAFT, cam, seed=2, noise_sigma=0.0, effects=fx)
    try:
        a = plain.render()[0].astype(float)
        b = odd.render()[0].astype(float)
        H, W = a.shape[:2]
        centre = (slice(H // 2 - 40, H // 2 + 40), slice(W // 2 - 40, W // 2 + 40))
        corner = (slice(0, 60), slice(0, 60))
        ratio_centre = b[centre].mean() / a[centre].mean()
        ratio_corner = b[corner].mean() / a[corner].mean()
        assert ratio_corner < 0.75 * ratio_centre  # vignetting: the corners lose light
        assert (
            b[centre][..., 2].mean() / a[centre][..., 2].mean()
            > b[centre][..., 0].mean() / a[centre][..., 0].mean()
        )
    finally:
        plain.close()
        odd.close()
    # a ball rolling at 4 m/s smears along its motion over a 1/100 s exposure (4 cm)
    sim = SimTable(EUTAFT, cam, seed=2, noise_sigma=0.0, effects=CameraEffects(exposure_s=1 / 100))
    try:
        sim.place_ball((2.5 * R.d_r, 0.3))  # on the green, between rods
        sharp = sim.render()[0].astype(float)
        sim.place_ball((2.5 * R.d_r, 0.3), (0.0, 4.0))
        blurred = sim.render()[0].astype(float)
        ball = sim.ball_xyz_dw()
        trail = ball - np.array([0.0, 0.04 / EUTAFT.d_w_m * 0.5, 0.0])  # half way back
        ahead = ball + np.array([0.0, 0.04 / EUTAFT.d_w_m * 0.6, 0.0])
        diff = np.abs(blurred - sharp).sum(axis=-1)
        (ut, vt), (ua, va) = np.rint(cam.project(np.array([trail, ahead]))).astype(int)
        assert diff[vt - 1 : vt + 2, ut - 1 : ut + 2].mean() > 30  # the trail shows the ball
        assert diff[va - 1 : va + 2, ua - 1 : ua + 2].mean() < 3  # nothing ahead of it
    finally:
        sim.close()


def test_eq_12_off_by_a_few_percent_is_a_warning_and_far_off_an_error():
    bent = TopologyRatios(**{**R.as_dict(), "delta_d": (1.02 - R.s_d)})  # 2 % off
    with pytest.warns(Eq12Warning, match="defence rod breaks eq. 12 by 2.00%"):
        bent.validate()
    broken = TopologyRatios(**{**R.as_dict(), "delta_d": (1.09 - R.s_d)})
    with pytest.raises(TableLayoutError, match="defence rod breaks eq. 12"), warnings.catch_warnings():
        warnings.simplefilter("ignore", Eq12Warning)
        broken.validate()


def _table_dict(**extra: object) -> dict:
    base = {
        "name": "t",
        "width_cm": 66.0,
        "length_ratio": 1.7,
        "ball_diameter_cm": 3.4,
        "foot_width_cm": 2.2,
        "strokes": {"keeper": 0.36, "defence": 0.6, "midfield": 0.21, "attack": 0.35},
        "colors": {"controlled": "#f2f2f2", "opponent": "#1c1c1c", "ball": "#ff6d00", "field": "#1e4e8c"},
    }
    base.update(extra)
    return base


@pytest.mark.parametrize("style", ["classic", "round", "slim"])
def test_table_realism_figures_hardware_and_a_three_man_keeper(style):
    from foosworld.topology import DEFAULT_LAYOUT

    rods = [
        {"team": r.team, "role": r.role, "men": 3 if r.role == "keeper" else r.n_men}
        for r in DEFAULT_LAYOUT.rods
    ]
    strokes = {"keeper": 0.38, "defence": 0.6, "midfield": 0.21, "attack": 0.35}
    prof = profile_from_dict(
        _table_dict(
            foosman_width_cm=2.6,
            foosman_style=style,
            hardware={"bumpers": "team", "handles": "#151515"},
            rods=rods,
            strokes=strokes,
        )
    )
    assert prof.layout.controlled[0].n_men == 3 and prof.foosman_width_dw == pytest.approx(2.6 / 66)
    sim = SimTable(prof, reference_pose(2, prof), seed=0)
    try:
        sim.set_alphas({"keeper": 0.3, "midfield": 0.7})
        truth = sim.truth()
        assert len(truth["foosmen_px"]) == 13  # 3 + 2 + 5 + 3
        names = [sim.model.geom(g).name for g in range(sim.model.ngeom)]
        assert sum("bumper" in n for n in names) >= 16 and sum("handle" in n for n in names) == 8
        # the foosmen are where the topology says (their centroid near the projected rod point)
        cent = sim.label_centroids_px()
        from foosworld.topology import rod_men_xy

        spec = prof.layout.rod("controlled", "keeper")
        xy = rod_men_xy(spec, 0.3, prof.ratios)
        uv = sim.camera.project(np.column_stack([xy, np.full(3, 0.06)]))
        err = np.linalg.norm(cent[1:4] - uv, axis=1)
        assert err.max() < 15.0, err  # a figure's centroid, not a point: within its size
    finally:
        sim.close()
    with pytest.raises(ProfileError, match="foosman_style"):
        profile_from_dict(_table_dict(foosman_style="cubist"))
    with pytest.raises(ProfileError, match="bumpers must be"):
        profile_from_dict(_table_dict(hardware={"bumpers": "rubber"}))


def test_every_light_and_people_render_and_the_arms_move():
    prof = replace(EUTAFT, hardware={"handles": "team"})
    cam = reference_pose(2, prof, None)
    means = []
    for light in LIGHTS:
        sim = SimTable(prof, cam, light=light, seed=0, noise_sigma=0.0)
        try:
            means.append(sim.render()[0].mean())
        finally:
            sim.close()
    assert min(means) > 5 and len({round(m) for m in means}) >= 5  # all lit, and differently
    people = People("#8d5524", "#2050a0", held_rods=(0, 1, 6), reach=True)
    sim = SimTable(prof, cam, seed=0, noise_sigma=0.0, people=people)
    try:
        a = sim.render()[0]
        sim.step(0.8)
        sim.rods.drive("defence", 1.0)
        sim.step(0.2)
        b = sim.render()[0]
        assert np.abs(a.astype(int) - b.astype(int)).sum(axis=-1).astype(bool).sum() > 2000
        # the arms are scenery: the truth's foosmen are all still seen
        assert all(p is not None for p in sim.truth()["foosmen_px"][:3])
    finally:
        sim.close()
