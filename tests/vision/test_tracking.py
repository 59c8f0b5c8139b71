"""FoosmenTracker: re-detection near predictions, missing foosmen (METHOD §5, §7.3)."""

from __future__ import annotations

import numpy as np
from vision_synth import COLOURS_BGR, EUTAFT, bgr_to_hex, camera_pose, render_scene

from foosworld.interfaces import Frame
from foosworld.topology import controlled_men_xy
from foosworld.vision.colour import ColourModel
from foosworld.vision.tracking import FoosmenTracker


def _predict(cam, alphas) -> np.ndarray:
    xy = controlled_men_xy(EUTAFT, alphas)
    return cam.project(np.column_stack([xy, np.zeros(len(xy))]))


def test_tracks_after_the_rods_move_and_reports_a_hidden_foosman() -> None:
    cam = camera_pose("oblique_corner")
    colour = ColourModel.from_hex(bgr_to_hex(COLOURS_BGR["red"]))
    a0 = {"keeper": 0.2, "defence": 0.3, "midfield": 0.4, "attack": 0.5}
    s0 = render_scene(cam, "red", np.random.default_rng(0), alphas=a0)
    tracker = FoosmenTracker(colour, s0.truth_uv_px)
    r0 = tracker.update(Frame(s0.image, 0.0, (0, 0, *cam.image_size_px)))
    assert r0.found.all()
    assert np.linalg.norm(r0.uv_px - s0.truth_uv_px, axis=1).max() < 1.0

    # The world model predicts the new α's (slightly off); foosman 6 is under a hand.
    a1 = {"keeper": 0.25, "defence": 0.35, "midfield": 0.45, "attack": 0.55}
    s1 = render_scene(cam, "red", np.random.default_rng(0), alphas=a1, hide=(6,))
    pred = _predict(cam, a1) + np.random.default_rng(1).normal(0, 3.0, (11, 2))
    r1 = tracker.update(Frame(s1.image, 0.5, (0, 0, *cam.image_size_px)), pred)
    assert r1.missing.tolist() == [6]
    ok = r1.found
    assert np.linalg.norm(r1.uv_px[ok] - s1.truth_uv_px[ok], axis=1).max() < 1.0
    assert np.isnan(r1.uv_px[6]).all()


def test_tracks_in_a_region_of_interest() -> None:
    cam = camera_pose("top")
    s = render_scene(cam, "teal", np.random.default_rng(2))
    x0, y0, w, h = 100, 200, 800, 1000
    roi = Frame(s.image[y0 : y0 + h, x0 : x0 + w].copy(), 0.0, (x0, y0, w, h))
    tracker = FoosmenTracker(ColourModel.from_hex(bgr_to_hex(COLOURS_BGR["teal"])), s.truth_uv_px + 2.0)
    r = tracker.update(roi)
    inside = (
        (s.truth_uv_px[:, 0] > x0 + 20)
        & (s.truth_uv_px[:, 0] < x0 + w - 20)
        & (s.truth_uv_px[:, 1] > y0 + 20)
        & (s.truth_uv_px[:, 1] < y0 + h - 20)
    )
    assert r.found[inside].all()
    assert np.linalg.norm(r.uv_px[inside] - s.truth_uv_px[inside], axis=1).max() < 1.0
