"""The ball's first identification on a calibrated table (METHOD §5), for play and offline.

Before the ball is tracked it is found by its shape, anywhere between the rods, at the size
the world model expects where it lies: in an oblique view a ball near the camera images
about twice as big as one at the far end, so the expected radius follows perspective.
The runtime (:func:`foosworld.runtime.session.start_play`) and offline tracking
(:func:`foosworld.offline.track.track_video`) both start here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import cv2
import numpy as np

from foosworld.camera import Camera
from foosworld.vision.ball.identify import BallIdentification, CircularMarking, identify_ball
from foosworld.vision.colour import ColourModel
from foosworld.world import WorldModel


def sphere_px_per_dw(camera: Camera, xyz_dw: np.ndarray) -> np.ndarray:
    """The image radius (px) of a ball centred at ``xyz_dw`` (N, 3), per d_w of its radius: (N,).

    A sphere images as the circle of its outline seen from the camera, not as a disc lying on
    the field: in an oblique view a disc on the field is foreshortened along the line of sight
    (by the cosine of the view's angle from the vertical), the ball is not, and off the optical
    axis its image is stretched outwards. So the scale is taken across the line of sight: the
    images of two small steps at right angles to it span an ellipse (conjugate semi-diameters
    ``a``, ``b``, lens included), whose area-equivalent radius is ``sqrt(|a × b|)``. The field's
    own scale (:func:`px_per_dw`, the mean of its X and Y steps) is 5-13 % short of a ball's
    image in oblique views (EUTAFT poses 1-4, against the rendered ball's area); this is within
    2 % of it at most places, 4-8 % at the worst (pose 4, where the field's scale is 13 % short).
    The tracker expects this size (:func:`tracked_ball_radius_px`); the first identification
    keeps the field's scale, with its wide size gate, and the tracker learns the one factor
    between the two from it.
    """
    p = np.atleast_2d(np.asarray(xyz_dw, float))
    ray = p - camera.position
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    up = np.where(np.abs(ray[:, 2:3]) < 0.99, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = np.cross(ray, up)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(ray, e1)
    h = 0.01
    pts = camera.project(np.concatenate([p + h * e1, p - h * e1, p + h * e2, p - h * e2]))
    n = len(p)
    a = 0.5 * (pts[:n] - pts[n : 2 * n])
    b = 0.5 * (pts[2 * n : 3 * n] - pts[3 * n :])
    return np.sqrt(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])) / h


def px_per_dw(world: WorldModel, xy_dw: np.ndarray) -> float:
    """Image scale (px per d_w) on the ball plane near ``xy_dw`` (2,)."""
    d = 0.01
    pts = world.ball_px(np.array([xy_dw, xy_dw + [d, 0.0], xy_dw + [0.0, d]]))
    return float(0.5 * (np.linalg.norm(pts[1] - pts[0]) + np.linalg.norm(pts[2] - pts[0])) / d)


def ball_radius_px(world: WorldModel, uv_px: np.ndarray) -> float:
    """The ball's image radius (px) where its centre images at ``uv_px`` (2,); NaN off the table."""
    xy = world.ball_xy(np.asarray(uv_px, float)[None])[0]
    return world.ball_radius_dw * px_per_dw(world, xy) if np.all(np.isfinite(xy)) else float("nan")


def tracked_ball_radii_px(world: WorldModel, uv_px: np.ndarray) -> np.ndarray:
    """The ball's image radius (px) where its centre images at each of ``uv_px`` (N, 2), as a
    sphere's (:func:`sphere_px_per_dw`): (N,), NaN off the table."""
    xy = world.ball_xy(np.asarray(uv_px, float).reshape(-1, 2))
    ok = np.all(np.isfinite(xy), axis=1)
    r = np.full(len(xy), np.nan)
    xyz = np.column_stack([xy[ok], np.full(int(ok.sum()), world.ball_z_dw)])
    r[ok] = world.ball_radius_dw * sphere_px_per_dw(world.camera, xyz)
    return r


def tracked_ball_radius_px(world: WorldModel, uv_px: np.ndarray) -> float:
    """:func:`tracked_ball_radii_px` at one pixel (2,)."""
    return float(tracked_ball_radii_px(world, uv_px)[0])


def without_rods(image: np.ndarray, world: WorldModel, ball_r_px: float) -> np.ndarray:
    """The image with every rod's corridor painted in the field's colour.

    Foosmen's heads sit on the rods and are round and about ball-sized (invariant 8), and
    so are highlights on a steel rod: neither is the ball. For the first identification
    the ball must lie between rods, where nothing else round of its size and colour is.
    """
    out = image.copy()
    poly = world.field_corners_px(margin_dw=0.0).astype(np.int32)
    inside = np.zeros(image.shape[:2], np.uint8)
    cv2.fillConvexPoly(inside, poly, 1)
    field_bgr = np.median(image[inside > 0].reshape(-1, 3), axis=0) if inside.any() else (0, 0, 0)
    ys = np.linspace(-0.08, 1.08, 40)
    width = max(3, int(round(2.2 * ball_r_px)))
    for i in range(world.layout.n_rods):
        # heads (above the rod), the rod, the upper body; not down to the feet, which in an
        # oblique view would cover the space between the rods where the ball lies
        for z in np.linspace(-0.15 * world.ratios.d_r, 0.5 * world.ratios.d_h, 4):
            axis = np.column_stack([np.full(len(ys), i * world.ratios.d_r), ys, np.full(len(ys), z)])
            pts = world.camera.project(axis)
            pts = pts[np.all(np.isfinite(pts), axis=1)].astype(np.int32)
            if len(pts) > 1:
                cv2.polylines(out, [pts], False, tuple(int(c) for c in field_bgr), width)
    return out


def find_ball(
    image: np.ndarray,
    world: WorldModel,
    markings: Sequence[CircularMarking],
    exclude_colours: Sequence[ColourModel],
) -> tuple[BallIdentification, WorldModel]:
    """First identification of the ball by shape (METHOD §5), and its radius in d_w.

    ``markings``: round field markings a ball-sized candidate must not be taken for;
    ``exclude_colours``: the teams' colours (a foosman's head is no ball). Returns the
    identification and the world model with the ball radius measured from the image
    (calibration only had the foosmen's width, invariant 8, to go by).

    Raises
    ------
    BallIdentificationError
        No ball-shaped candidate on the field, with what was seen.
    """
    centre = np.array([0.5 * world.ratios.d_l, 0.5])
    expected_r_px = world.ball_radius_dw * px_per_dw(world, centre)
    ident = identify_ball(
        without_rods(image, world, expected_r_px),
        world.field_corners_px(margin_dw=0.02),
        lambda uv: ball_radius_px(world, uv),  # perspective: bigger near the camera
        markings=list(markings),
        exclude_colours=list(exclude_colours),
        radius_range=(0.5, 1.8),
    )
    r_dw = world.ball_radius_dw
    for _ in range(2):  # the ball plane depends on the radius: two passes settle it
        xy = world.ball_xy(ident.uv_px[None])[0]
        r_dw = float(
            np.clip(ident.radius_px / px_per_dw(world, xy), 0.2 * world.ratios.d_h, 0.9 * world.ratios.d_h)
        )
        world = replace(world, ball_radius_dw=r_dw)
    return ident, world
