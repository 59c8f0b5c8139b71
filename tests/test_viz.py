"""Overlays land where the model projects, never touch their input, and videos read back."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from foosworld import viz
from foosworld.camera import Camera, look_at
from foosworld.control.response import RodCommand
from foosworld.runtime.tick import Tick
from foosworld.topology import TopologyRatios, rod_men_xy
from foosworld.vision.ball.tracker import BallObservation, BallState
from foosworld.world import WorldModel

FIELD_BGR = (40, 140, 40)
ALPHAS = {"keeper": 0.3, "defence": 0.6, "midfield": 0.5, "attack": 0.2}


@pytest.fixture(scope="module")
def world() -> WorldModel:
    ratios = TopologyRatios.from_strokes(
        {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
    )
    rvec, tvec = look_at(np.array([0.82, -0.4, -1.5]), np.array([0.82, 0.5, 0.1]), np.array([-1.0, 0, 0]))
    return WorldModel(Camera(1152.0, (540.0, 720.0), -153e-9, rvec, tvec), ratios, ball_radius_dw=1.5 / 64)


@pytest.fixture()
def frame() -> np.ndarray:
    img = np.empty((1440, 1080, 3), np.uint8)
    img[:] = FIELD_BGR
    return img


def make_tick(
    world: WorldModel, xy_dw=(0.95, 0.4), state: BallState = BallState.TRACKING, partial: bool = False
) -> Tick:
    xy = np.asarray(xy_dw, float)
    uv = world.ball_px(xy)[0]
    roi = (int(uv[0]) - 60, int(uv[1]) - 60, 120, 120)
    obs = BallObservation(state, uv, state != BallState.LOST, partial, 14.0, np.zeros(2), uv, 1.0, roi)
    commands = {
        "keeper": RodCommand("keeper", 0.5, 0.0, 0, "block"),
        "defence": RodCommand("defence", 0.4, 0.0, 1, "block"),
        "midfield": RodCommand("midfield", 0.43, 0.0, 2, "kick"),
        "attack": RodCommand("attack", 0.7, -1.57, None, "up"),
    }
    return Tick(12.345, obs, xy, np.array([1.2, -0.8]), dict(ALPHAS), commands, 3)


def changed(a: np.ndarray, b: np.ndarray, uv_px: np.ndarray, r_px: int = 0) -> bool:
    """Whether any pixel within ``r_px`` of ``uv_px`` differs between ``a`` and ``b``."""
    u, v = (round(float(x)) for x in uv_px)
    win = np.s_[max(0, v - r_px) : v + r_px + 1, max(0, u - r_px) : u + r_px + 1]
    return bool(np.any(a[win] != b[win]))


def test_overlay_keeps_shape_and_input(world, frame):
    before = frame.copy()
    out = viz.draw_overlay(frame, world, make_tick(world), fps=30.0, title="t")
    assert out.shape == frame.shape and out.dtype == np.uint8
    assert out is not frame
    np.testing.assert_array_equal(frame, before)


def test_overlay_scale_resizes(world, frame):
    out = viz.draw_overlay(frame, world, make_tick(world), scale=0.5)
    assert out.shape == (720, 540, 3)
    with pytest.raises(ValueError, match="scale must be positive"):
        viz.draw_overlay(frame, world, scale=0.0)


def test_ball_drawn_at_its_projection_in_state_colour(world, frame):
    tick = make_tick(world)
    uv = tick.ball.uv_px
    r = tick.ball.radius_px
    out = viz.draw_overlay(frame, world, tick)
    assert changed(out, frame, uv)  # the centre cross
    # the ring one radius out is drawn in the tracking colour
    ring = out[round(uv[1]), round(uv[0] + r) - 3 : round(uv[0] + r) + 5]
    assert np.any(np.all(np.abs(ring.astype(int) - viz.BALL_STATE_BGR["tracking"]) < 40, axis=1))


@pytest.mark.parametrize("state", [BallState.OCCLUDED, BallState.LOST])
def test_ball_state_colours(world, frame, state):
    tick = make_tick(world, state=state)
    out = viz.draw_overlay(frame, world, tick)
    colour = np.array(viz.BALL_STATE_BGR[str(state)])
    u, v = (round(float(x)) for x in tick.ball.uv_px)
    patch = out[v - 25 : v + 26, u - 25 : u + 26].reshape(-1, 3).astype(int)
    assert np.any(np.all(np.abs(patch - colour) < 40, axis=1))


def test_rods_drawn_along_projected_axes(world, frame):
    out = viz.draw_overlay(frame, world)  # tick=None: the static model only
    for rod in world.layout.rods:
        axis = viz.rod_axis_px(world, rod.index)
        mid = axis[len(axis) // 2]
        assert changed(out, frame, mid, r_px=1), f"rod {rod.index} not drawn at {mid}"
    # far from every rod, workspace and the info box the frame is untouched
    corner = np.array([1070.0, 1430.0])
    assert not changed(out, frame, corner, r_px=5)


def test_predicted_foosmen_and_commands_drawn(world, frame):
    tick = make_tick(world)
    out = viz.draw_overlay(frame, world, tick)
    plain = viz.draw_overlay(frame, world)
    men_px = world.predict_foosmen_px(ALPHAS)
    # a ring of 10 px at this size (5 px at 540 wide): look in a window that holds it
    assert all(changed(out, plain, uv, r_px=12) for uv in men_px)
    # the attack rod's three commanded foosmen (no man chosen) get diamonds
    rod = world.layout.rod("controlled", "attack")
    xy = rod_men_xy(rod, 0.7, world.ratios)
    target_px = world.camera.project(np.column_stack([xy, np.full(3, world.blob_z_dw)]))
    assert all(changed(out, plain, uv, r_px=10) for uv in target_px)  # hollow 28-px diamond


def test_overlay_accepts_grey_and_track(world, frame):
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    track = world.ball_px(np.column_stack([np.linspace(0.5, 0.95, 10), np.linspace(0.7, 0.4, 10)]))
    out = viz.draw_overlay(grey, world, make_tick(world, partial=True), track_px=track)
    assert out.shape == (*grey.shape, 3)
    assert changed(out, cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), track[4], r_px=2)


def test_top_view_and_side_by_side(world, frame):
    tv = viz.top_view(world, make_tick(world))
    assert tv.shape == (600, 360, 3) and tv.dtype == np.uint8
    assert viz.top_view(world, size_px=(200, 300)).shape == (300, 200, 3)
    both = viz.side_by_side(viz.draw_overlay(frame, world, scale=0.5), tv)
    assert both.shape == (720, 540 + 432, 3)


def test_video_writer_round_trip(tmp_path, world, frame):
    path = tmp_path / "run.mp4"
    small = viz.draw_overlay(frame, world, scale=0.25)  # 270 x 360
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the H.264 path must work, not fall back
        with viz.VideoWriter(path, fps=30) as out:
            for i in range(10):
                img = small.copy()
                cv2.circle(img, (20 + 10 * i, 20), 5, (0, 0, 255), -1)
                out.write(img)
            assert out.frames == 10
    assert out.backend == "imageio-ffmpeg" and out.path == path
    cap = cv2.VideoCapture(str(path))
    try:
        assert cap.isOpened()
        n = 0
        while True:
            ok, img = cap.read()
            if not ok:
                break
            assert img.shape == (360, 270, 3)
            n += 1
    finally:
        cap.release()
    assert n == 10


def test_video_writer_evens_size_and_refuses_after_close(tmp_path):
    out = viz.VideoWriter(tmp_path / "odd.mp4", fps=10, size=(101, 75))
    assert out.size == (100, 74)
    out.write(np.zeros((75, 101, 3), np.uint8))
    out.close()
    out.close()
    with pytest.raises(RuntimeError, match="closed"):
        out.write(np.zeros((74, 100, 3), np.uint8))


def test_video_writer_falls_back_to_mjpg(tmp_path, monkeypatch):
    import imageio_ffmpeg

    def broken(*args, **kwargs):
        raise OSError("no ffmpeg here")

    monkeypatch.setattr(imageio_ffmpeg, "write_frames", broken)
    with pytest.warns(RuntimeWarning, match="writing MJPG"):
        with viz.VideoWriter(tmp_path / "run.mp4", fps=10) as out:
            for _ in range(3):
                out.write(np.full((48, 64, 3), 128, np.uint8))
    assert out.backend == "cv2-mjpg" and out.path.suffix == ".avi"
    cap = cv2.VideoCapture(str(out.path))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    cap.release()
