"""The simulator against its own ground truth: camera model ↔ renderer, ROI, seeds, rods, ball."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pytest

from foosworld.interfaces import Clock, FrameSource, Rods
from foosworld.sim.options import add_scene_arguments, camera_from_args, parse_resolution
from foosworld.sim.poses import POSES, corners_in_view, default_intrinsics, pose_from_look_at, reference_pose
from foosworld.sim.profiles import BUILTIN_TABLES, ProfileError, load_profile
from foosworld.sim.render import label_centroids
from foosworld.sim.scene import LABEL_MARKER0, LABEL_ROD0, MARKER_RADIUS_DW
from foosworld.sim.table import SLIDE_SPEED_MAX_M_S, SimTable
from foosworld.topology import rod_men_xy

EUTAFT = load_profile("eutaft")
R = EUTAFT.ratios


@pytest.fixture(scope="module")
def tables():
    """One table per reference pose, with markers; shared by the rendering tests."""
    out = {p: SimTable(EUTAFT, reference_pose(p, EUTAFT), seed=3, n_markers=8) for p in POSES}
    yield out
    for t in out.values():
        t.close()


def _marker_points() -> np.ndarray:
    """Table points (8, 3), d_w: above the walls near the corners, and in the open over the field."""
    z_above = -0.07
    return np.array(
        [
            [-0.12, -0.02, z_above],
            [R.d_l + 0.12, -0.02, z_above],
            [-0.12, 1.02, z_above],
            [R.d_l + 0.12, 1.02, z_above],
            [0.5 * R.d_r, 0.5, 0.06],
            [3.5 * R.d_r, 0.2, 0.08],
            [5.5 * R.d_r, 0.75, 0.04],
            [R.d_l / 2, 0.5, -0.1],
        ]
    )


@pytest.mark.parametrize("pose", POSES)
def test_markers_project_where_camera_model_says(tables, pose):
    """camera.project (eq. 3–5) of marker centres vs their rendered label centroids: < 0.5 px."""
    t = tables[pose]
    pts = _marker_points()
    for k, p in enumerate(pts):
        t.set_marker(k, p)
    labels = t.labels()
    cent = label_centroids(labels, t.scene.n_labels)
    counts = np.bincount(labels.ravel(), minlength=t.scene.n_labels)
    uv = t.camera.project(pts)
    depth = t.camera.to_cam(pts)[:, 2]
    area_px = np.pi * (MARKER_RADIUS_DW * t.camera.focal_px / depth) ** 2
    seen = counts[LABEL_MARKER0 : LABEL_MARKER0 + len(pts)] > 0.85 * area_px  # not occluded
    assert seen.sum() >= 6, f"pose {pose}: only {seen.sum()} markers unoccluded"
    err = np.linalg.norm(cent[LABEL_MARKER0 : LABEL_MARKER0 + len(pts)] - uv, axis=1)[seen]
    assert err.max() < 0.5, f"pose {pose}: reprojection errors {err.round(3)} px"


@pytest.mark.parametrize("pose", POSES)
def test_ball_centre_projects_to_its_centroid(tables, pose):
    t = tables[pose]
    t.place_ball((3.5 * R.d_r, 0.42))
    truth = t.truth()
    assert truth["ball_px"] is not None
    uv = t.camera.project(np.array([truth["ball_xyz_dw"]]))[0]
    assert np.linalg.norm(np.array(truth["ball_px"]) - uv) < 0.5
    assert len(truth["foosmen_px"]) == 11 and all(p is not None for p in truth["foosmen_px"])
    assert truth["ball_visible_frac"] > 0.9  # in the open: all of it (the outline to a few %)
    t.place_ball((3.0 * R.d_r, 0.1))  # under the midfield rod, by the wall
    frac = t.truth()["ball_visible_frac"]
    assert 0.0 <= frac <= 1.0
    if pose == 1:  # straight above, the rod crosses the ball's middle
        assert frac < 0.9


@pytest.mark.parametrize("pose", [1, 2, 3])
def test_rod_axes_are_drawn_on_the_rods(tables, pose):
    """Points on each rod's axis, between foosmen, land on that rod's pixels."""
    t = tables[pose]
    t.set_alphas({r: 0.0 for r in t.rods.roles})
    labels = t.labels()
    for rod in EUTAFT.layout.rods:
        i = rod.index
        men = np.sort(rod_men_xy(rod, 0.0, R)[:, 1])
        edges = np.concatenate([[0.0], men, [1.0]])
        gaps = np.argsort(np.diff(edges))[-2:]  # the two widest gaps between foosmen (or walls)
        ys = (edges[gaps] + edges[gaps + 1]) / 2
        pts = np.column_stack([np.full(len(ys), i * R.d_r), ys, np.zeros(len(ys))])
        uv = np.rint(t.camera.project(pts)).astype(int)
        got = labels[uv[:, 1], uv[:, 0]]
        assert np.all(got == LABEL_ROD0 + i), f"pose {pose} rod {i}: labels {got} at {uv.tolist()}"


def test_foosmen_centroids_follow_alpha(tables):
    """Truth foosmen_px are in METHOD §3 order: the keeper moves with the keeper's α only."""
    t = tables[1]
    t.set_alphas({"keeper": 0.0, "defence": 0.5, "midfield": 0.5, "attack": 0.5})
    a = np.array(t.truth()["foosmen_px"], float)
    t.set_alphas({"keeper": 1.0})
    b = np.array(t.truth()["foosmen_px"], float)
    moved = np.linalg.norm(b - a, axis=1)
    assert moved[0] > 50 and np.all(moved[1:] < 1.0)
    # Pose 1: image u runs along table Y, so the keeper moves to the right.
    assert b[0, 0] > a[0, 0]


def test_roi_equals_crop_of_full_frame(tables):
    t = tables[2]
    t.place_ball((0.9, 0.6))
    full, _ = t.render(noise=False)
    uv = t.camera.project(t.ball_xyz_dw()[None])[0]
    W, H = t.camera.image_size_px
    for x0, y0, w, h in [
        (int(uv[0]) - 48, int(uv[1]) - 48, 96, 96),
        (0, 0, 96, 96),
        (W - 60, H - 40, 96, 96),
    ]:
        roi_img, (rx, ry, rw, rh) = t.render((x0, y0, w, h), noise=False)
        assert (rx, ry) == (max(x0, 0), max(y0, 0)) and rx + rw <= W and ry + rh <= H
        crop = full[ry : ry + rh, rx : rx + rw].astype(int)
        diff = np.abs(roi_img.astype(int) - crop)
        assert np.mean(diff > 3) < 0.01, f"ROI {(x0, y0, w, h)} differs in {np.mean(diff > 3):.3%} px"
    frame = t.frames.grab_roi(10, 20, 96, 64)
    assert frame.image.shape == (64, 96, 3) and frame.roi_px == (10, 20, 96, 64)
    assert frame.timestamp_s == t.time_s


def test_same_seed_same_image_different_seed_different_noise():
    cam = reference_pose(2, EUTAFT)
    a, b, c = (SimTable(EUTAFT, cam, seed=s) for s in (7, 7, 8))
    try:
        ia, ib, ic = (x.frames.grab().image for x in (a, b, c))
        assert np.array_equal(ia, ib)
        assert not np.array_equal(ia, ic)
        assert np.array_equal(a.render(noise=False)[0], c.render(noise=False)[0])
        noise = ia.astype(float) - a.render(noise=False)[0]
        assert 1.0 < noise.std() < 3.5
    finally:
        for x in (a, b, c):
            x.close()


def test_interfaces_and_clock():
    t = SimTable(EUTAFT, seed=1)
    assert isinstance(t.frames, FrameSource) and isinstance(t.rods, Rods) and isinstance(t.clock, Clock)
    assert t.frames.image_size_px == (1080, 1440)
    t0 = t.clock.now()
    t.clock.sleep(0.05)
    assert t.clock.now() == pytest.approx(t0 + 0.05)
    assert set(t.rods.roles) == {"keeper", "defence", "midfield", "attack"}


def _calibrate(t: SimTable) -> tuple[dict[str, float], dict[str, float]]:
    """Eq. 2 by the book: drive left until the encoders settle, then right."""
    ends = []
    for v in (-0.3, 0.3):
        for role in t.rods.roles:
            t.rods.drive(role, v)
        last = t.rods.read_encoders()
        for _ in range(100):
            t.clock.sleep(0.05)
            now = t.rods.read_encoders()
            if all(abs(now[r] - last[r]) <= 2 for r in now):
                break
            last = now
        ends.append(now)
    return ends[0], ends[1]


def test_encoders_linear_unknown_and_walls_give_alpha():
    t, u = SimTable(EUTAFT, seed=11), SimTable(EUTAFT, seed=12)
    p_l, p_r = _calibrate(t)
    q_l, _ = _calibrate(u)
    assert any(abs(p_l[r] - q_l[r]) > 100 for r in p_l), "offsets must depend on the seed"
    assert t.alphas() == pytest.approx({r: 1.0 for r in t.rods.roles}, abs=1e-4)
    for alpha in (0.0, 0.23, 0.61, 1.0):
        t.set_alphas({r: alpha for r in t.rods.roles})
        enc = t.rods.read_encoders()
        for r in t.rods.roles:
            assert (enc[r] - p_l[r]) / (p_r[r] - p_l[r]) == pytest.approx(alpha, abs=2e-3)
    # move_to in counts lands on the α it means.
    for r in t.rods.roles:
        t.rods.move_to(r, p_l[r] + 0.3 * (p_r[r] - p_l[r]))
    t.step(0.6)
    assert t.alphas() == pytest.approx({r: 0.3 for r in t.rods.roles}, abs=2e-3)


def test_rods_respect_speed_limits_and_wall_stops():
    t = SimTable(EUTAFT, seed=2)
    t.set_alphas({r: 0.5 for r in t.rods.roles})
    for r in t.rods.roles:
        t.rods.drive(r, 1.0 if r != "defence" else -1.0)
    hi = {r: t._hi[t._axes(r)[0]] for r in t.rods.roles}
    prev = t.alphas()
    v_max = 0.0
    for _ in range(300):
        t.step(0.002)
        a = t.alphas()
        assert all(-5e-4 <= a[r] <= 1 + 5e-4 for r in a)  # servo overshoot < 0.1 mm
        v_max = max(v_max, max(abs(a[r] - prev[r]) * hi[r] / 0.002 for r in a))
        prev = a
    assert v_max <= 1.05 * SLIDE_SPEED_MAX_M_S
    assert v_max > 0.9 * SLIDE_SPEED_MAX_M_S
    assert t.alphas()["defence"] == pytest.approx(0.0, abs=1e-4)
    assert t.alphas()["keeper"] == pytest.approx(1.0, abs=1e-4)
    t.rods.stop()
    t.step(0.1)
    a = t.alphas()
    t.step(0.1)
    assert t.alphas() == pytest.approx(a, abs=1e-5)


def test_ball_rolls_and_bounces_off_the_side_wall():
    t = SimTable(EUTAFT, seed=0)
    t.set_angles({r: 1.5 for r in t.rods.roles})
    t.set_angles({r: 1.5 for r in ("keeper", "defence", "midfield", "attack")}, team="opponent")
    t.place_ball((R.d_l / 2, 0.5), (0.0, 1.0))
    t.step(0.1)
    y1 = t.ball_xyz_dw()[1]
    assert y1 > 0.6 and t.ball_velocity_xy_m_s()[1] > 0.8  # rolls, little friction
    t.step(0.5)
    v = t.ball_velocity_xy_m_s()
    xyz = t.ball_xyz_dw()
    assert v[1] < -0.1, "bounced back"
    assert xyz[1] < 1.0 and xyz[2] == pytest.approx(R.d_h - EUTAFT.ball_radius_dw, abs=2e-3)


def test_a_turning_foosman_kicks_the_ball_forward():
    t = SimTable(EUTAFT, seed=0)
    t.set_alphas({"midfield": 0.5})
    y_man = 0.5 * R.s_m + 2 * R.delta_m  # the middle midfielder
    x_rod = 3 * R.d_r
    t.set_angles({"midfield": -1.2})  # wound back
    t.place_ball((x_rod + 0.045, y_man))
    t.rods.set_angle("midfield", 0.8)
    t.step(0.15)
    assert t.ball_velocity_xy_m_s()[0] > 0.5


@pytest.mark.parametrize("name", BUILTIN_TABLES)
@pytest.mark.parametrize("pose", POSES)
def test_reference_poses_see_every_table_corner(name, pose):
    profile = load_profile(name)
    cam = reference_pose(pose, profile)
    assert cam.lam == pytest.approx(-153e-9)
    assert corners_in_view(cam, profile, margin_frac=0.03)
    if pose == 1:
        assert cam.R[2] == pytest.approx([0, 0, 1], abs=1e-9)  # optical axis along table +Z
    if pose == 3:  # tilted about an axis parallel to Y only: the optical axis has no Y part
        assert abs(cam.R[2, 1]) < 1e-9 and 0.03 < abs(cam.R[2, 0]) < 0.12


def test_look_at_pose_and_errors():
    d = EUTAFT.d_w_m
    cam = pose_from_look_at([R.d_l * d / 2, 0.5 * d, -1.1], [R.d_l * d / 2, 0.5 * d, 0], [1, 0, 0], EUTAFT)
    assert cam.position[2] == pytest.approx(-1.1 / d)
    with pytest.raises(ValueError, match="does not see the whole table"):
        pose_from_look_at([0.5, 0.3, -0.2], [0.5, 0.3, 0.0], [1, 0, 0], EUTAFT)
    with pytest.raises(ValueError, match="WIDTHxHEIGHT"):
        parse_resolution("1080by1440")
    assert parse_resolution("640x480") == (640, 480)
    with pytest.raises(ProfileError, match="no table"):
        load_profile("no-such-table")
    p = argparse.ArgumentParser()
    add_scene_arguments(p)
    with pytest.raises(ValueError, match="not both"):
        camera_from_args(p.parse_args(["--pose", "2", "--eye", "0,0,-1", "--look-at", "0,0,0"]), EUTAFT)
    cam = camera_from_args(
        p.parse_args(["--pose", "4", "--focal-px", "900", "--resolution", "720x960"]), EUTAFT
    )
    assert cam.image_size_px == (720, 960) and cam.focal_px == 900 and cam.principal_point_px == (360, 480)
    assert default_intrinsics().principal_point_px == (540.0, 720.0)


def test_render_cli_writes_png_and_truth(tmp_path):
    import cv2

    from foosworld.cli import main

    out, truth = tmp_path / "f.png", tmp_path / "t.json"
    assert (
        main(
            [
                "render",
                "--table",
                "b",
                "--pose",
                "3",
                "--light",
                "dim",
                "--resolution",
                "540x720",
                "--out",
                str(out),
                "--truth",
                str(truth),
            ]
        )
        == 0
    )
    img = cv2.imread(str(out))
    assert img.shape == (720, 540, 3)
    data = json.loads(truth.read_text())
    assert data["camera"]["focal_px"] == 1152 and len(data["foosmen_px"]) == 11
    assert main(["render", "--table", "nope", "--out", str(out)]) == 2


def test_camera_bump_takes_effect_on_the_next_frame():
    t = SimTable(EUTAFT, reference_pose(1, EUTAFT), seed=5)
    try:
        t.place_ball((3.5 * R.d_r, 0.4))
        before = t.truth()["ball_px"]
        cam = reference_pose(4, EUTAFT)
        t.set_camera(cam)
        truth = t.truth()
        assert truth["camera"]["rvec"] == pytest.approx(list(cam.rvec))
        uv = cam.project(np.array([truth["ball_xyz_dw"]]))[0]
        assert np.linalg.norm(np.array(truth["ball_px"]) - uv) < 0.5
        assert np.linalg.norm(np.array(before) - uv) > 5
    finally:
        t.close()


def test_render_cpu_counts_frames_and_labels_and_a_render_in_progress(tables, monkeypatch):
    """generalize's CPU limit leaves the camera's frames out: a limit checked during a long
    render (a 1440p frame with exposure blur) must not charge it to the calibration."""
    t = tables[2]
    before, before_thread = t.render_cpu_s, t.render_thread_cpu_s
    t.render(noise=False)
    t.labels()
    after_two, after_two_thread = t.render_cpu_s, t.render_thread_cpu_s
    assert after_two > before and after_two_thread > before_thread
    view = t._ensure_view()
    seen_inside = []

    def slow_render(*args, **kwargs):
        end = time.process_time() + 0.3
        while time.process_time() < end:
            pass
        seen_inside.append((t.render_cpu_s, t.render_thread_cpu_s))
        return np.zeros((2, 2, 3), np.uint8), (0, 0, 2, 2)

    monkeypatch.setattr(view, "render", slow_render)
    t.render()
    # the render in progress already counts, on the process's clock and the rendering thread's
    assert seen_inside[0][0] - after_two >= 0.29 and seen_inside[0][1] - after_two_thread >= 0.29
    assert t.render_cpu_s - after_two >= 0.3 and t.render_thread_cpu_s - after_two_thread >= 0.3


def test_a_ball_images_as_a_sphere_not_as_a_disc_on_the_field(tables):
    """The ball's expected image radius (vision.first_ball.sphere_px_per_dw) against the rendered
    ball's area, where it is seen whole: within 5 % at every place of the four reference poses,
    where the field's own scale (px_per_dw, a disc lying on the field) is up to 13 % short."""
    from foosworld.vision.first_ball import sphere_px_per_dw

    worst_sphere = worst_field = 0.0
    for t in tables.values():
        cam = t._camera
        for xy in [(0.25, 0.15), (0.25, 0.85), (0.7, 0.5), (1.0, 0.3), (1.3, 0.85), (1.45, 0.15)]:
            t.place_ball(xy)
            labels = t.labels()
            if t._ball_visible_frac(labels) < 0.97:
                continue
            seen_r = np.sqrt(np.count_nonzero(labels == t.scene.label_ball) / np.pi)
            c = t.ball_xyz_dw()
            r_dw = t.profile.ball_radius_dw
            sphere = r_dw * sphere_px_per_dw(cam, c[None])[0]
            p0, px, py = cam.project(np.array([c, c + [0.01, 0, 0], c + [0, 0.01, 0]]))
            field = r_dw * 0.5 * (np.linalg.norm(px - p0) + np.linalg.norm(py - p0)) / 0.01
            worst_sphere = max(worst_sphere, abs(sphere / seen_r - 1))
            worst_field = max(worst_field, abs(field / seen_r - 1))
    assert worst_sphere < 0.05
    assert worst_field > 0.08  # what the sphere's model corrects


def test_the_ball_s_share_in_view_from_a_window_around_it_is_the_whole_frame_s(tables):
    # a match samples it during play: from the truth labels of a few ball diameters around
    # the ball, the same as from the whole frame's, in the open and under a rod
    t = tables[2]
    r = t.profile.ratios
    shares = []
    for xy in [(3.5 * r.d_r, 0.3), (3 * r.d_r, 0.4), (1.45, 0.15)]:  # between rods, under one, near a corner
        t.place_ball(xy)
        whole = t._ball_visible_frac(t.labels())
        assert t.ball_visible_fraction() == pytest.approx(whole, abs=1e-9)
        shares.append(whole)
    assert max(shares) > 0.9 and min(shares) < 0.5
