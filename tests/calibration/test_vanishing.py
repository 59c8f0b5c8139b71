"""f from the vanishing points of the table's axes, and the check it puts on eq. 9.

Synthetic: a camera at a corner of the table looks down at 35°; the foosmen's tracks run along
Y, the side walls' edges along X, cut by the rods that cross them. The table breaks eq. 12
(its rods reach 3 % unequally far), which the vanishing points do not care about.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from foosworld.calibration.focal import FocalEstimate
from foosworld.calibration.solve import checked_by_vanishing_points
from foosworld.calibration.vanishing import (
    VanishingFocal,
    focal_from_vanishing_points,
    track_lines,
    x_lines,
)
from foosworld.camera import Camera, look_at

D_L = 1.6
W, H = 1920, 1080
F = 1400.0


def _camera() -> Camera:
    rvec, tvec = look_at(np.array([-0.5, -0.6, -1.3]), np.array([0.8, 0.5, 0.0]), np.array([0.0, 0.0, -1.0]))
    return Camera(F, (W / 2, H / 2), 0.0, rvec, tvec, (W, H))


def _tracks(cam: Camera) -> np.ndarray:
    """(M, 11, 2) px of eleven foosmen of rods reaching unequally far (eq. 12 broken), at
    a depth below the rods that differs by rod."""
    alphas = np.linspace(0.0, 1.0, 7)
    d_r = D_L / 7
    rods = [
        (0, [0.35], 0.03),
        (1, [0.0, 0.39], 0.05),
        (3, [0.0, 0.2, 0.4, 0.6, 0.8], 0.02),
        (5, [0.0, 0.33, 0.66], 0.04),
    ]
    strokes = {0: 0.3, 1: 0.62, 3: 0.2, 5: 0.35}
    out = []
    for a in alphas:
        pts = [(i * d_r, y0 + a * strokes[i] * 1.03 ** (i == 3), z) for i, ys, z in rods for y0 in ys]
        out.append(cam.project(np.array(pts)))
    return np.array(out)


def _homography(cam: Camera) -> np.ndarray:
    """Rod plane (rod index, Y) → px, as the foosmen's fit gives it."""
    src = np.array([[i, y] for i in (0.0, 3.0, 7.0) for y in (0.0, 1.0)])
    xyz = np.column_stack([src[:, 0] * D_L / 7, src[:, 1], np.zeros(len(src))])
    Hm, _ = cv2.findHomography(src, cam.project(xyz))
    return Hm


def _picture(cam: Camera) -> np.ndarray:
    """The field's edges along the side walls (and a painted line), cut by the eight rods."""
    img = np.full((H, W, 3), 40, np.uint8)
    for y in (-0.04, 1.04, 0.2):
        xs = np.linspace(-0.1, D_L + 0.1, 200)
        uv = cam.project(np.column_stack([xs, np.full(len(xs), y), np.full(len(xs), 0.05)]))
        cv2.polylines(img, [np.round(uv).astype(np.int32)], False, (230, 230, 230), 3, cv2.LINE_AA)
    for i in range(8):
        ys = np.linspace(-0.2, 1.2, 50)
        uv = cam.project(np.column_stack([np.full(len(ys), i * D_L / 7), ys, np.zeros(len(ys))]))
        cv2.polylines(img, [np.round(uv).astype(np.int32)], False, (40, 40, 40), 9)
    return img


def test_vanishing_points_give_f_where_eq12_is_broken() -> None:
    cam = _camera()
    uv = _tracks(cam)
    hidden = np.zeros(uv.shape[:2], bool)
    xs = x_lines(_picture(cam), 0.0, np.array([W / 2, H / 2]), _homography(cam))
    assert len(xs) >= 3  # each edge whole (both sides of a painted line), across the rods that cut it
    assert min(x.length_px for x in xs) > 500
    vf = focal_from_vanishing_points(xs, track_lines(uv, hidden), (W, H))
    assert vf.f_px == pytest.approx(F, rel=0.01)
    assert 0 < vf.f_rel_std < 0.02
    assert abs(vf.f_px - F) < 3 * vf.f_std_px + 2.0


def test_too_few_lines_say_so() -> None:
    cam = _camera()
    uv = _tracks(cam)
    vf = focal_from_vanishing_points([], track_lines(uv, np.zeros(uv.shape[:2], bool)), (W, H))
    assert math.isnan(vf.f_px) and "too few" in vf.reason


def _eq9(f: float, std: float) -> FocalEstimate:
    return FocalEstimate(f, std, True, "", 1.6, 0.01, True, "estimated", ())


def test_eq9_disagreeing_with_the_vanishing_points_is_not_observable() -> None:
    vp = VanishingFocal(1400.0, 14.0, 3, 11)
    wrong = checked_by_vanishing_points(_eq9(1512.0, 15.0), vp)  # 8 % off, "1 %" error bars
    assert not wrong.focal_observable and "eq. 12" in wrong.reason
    right = checked_by_vanishing_points(_eq9(1420.0, 15.0), vp)
    assert right.focal_observable
    # no usable vanishing points: eq. 9 stands
    none = VanishingFocal(math.nan, math.inf, 1, 11, "too few")
    assert checked_by_vanishing_points(_eq9(1512.0, 15.0), none).focal_observable
    assert checked_by_vanishing_points(_eq9(1512.0, 15.0), replace(vp, f_std_px=math.inf)).focal_observable
