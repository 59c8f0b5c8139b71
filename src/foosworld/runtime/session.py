"""From a calibrated table to a running player: ball first, then the loop (METHOD §7).

``start_play`` is what ``foosworld demo`` and ``foosworld play`` call after calibration:
it identifies the ball by shape (learning its colour and size), then wires the ball
tracker, the rod response and the world-model updater into a :class:`PlayLoop`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np

from foosworld.calibration.pipeline import CalibrationResult, spot_patch
from foosworld.interfaces import Clock, Frame, FrameSource, Rods
from foosworld.runtime.model_ref import ModelRef
from foosworld.runtime.play import PlayLoop, PlaySettings
from foosworld.runtime.update import DeferredUpdater, FoosmenDetector, ThreadedUpdater, UpdateSettings
from foosworld.topology import TableLayoutError
from foosworld.vision.ball import (
    BallIdentification,
    BallTracker,
    BallTrackerConfig,
    CircularMarking,
    centre_markings_px,
    identify_ball,
)
from foosworld.vision.blobs import detect_colour_blobs
from foosworld.vision.colour import ColourModel
from foosworld.vision.foosmen import identify_foosmen
from foosworld.vision.tracking import FoosmenTracker
from foosworld.world import WorldModel

# The centre spot is as calibration saw it unless this fraction of the pixels around it
# changed by more than this many grey levels (sensor noise is a few levels).
SPOT_CHANGED_GREY, SPOT_CHANGED_FRACTION = 40, 0.04


def px_per_dw(world: WorldModel, xy_dw: np.ndarray) -> float:
    """Image scale (px per d_w) on the ball plane near ``xy_dw`` (2,)."""
    d = 0.01
    pts = world.ball_px(np.array([xy_dw, xy_dw + [d, 0.0], xy_dw + [0.0, d]]))
    return float(0.5 * (np.linalg.norm(pts[1] - pts[0]) + np.linalg.norm(pts[2] - pts[0])) / d)


def ball_radius_px_at(ref: ModelRef) -> Callable[[np.ndarray], float]:
    """The ball's expected image radius at a pixel (2,), from whichever model is current."""

    return lambda uv: ball_radius_px(ref.current, uv)


def ball_radius_px(world: WorldModel, uv_px: np.ndarray) -> float:
    """The ball's image radius (px) where its centre images at ``uv_px`` (2,); NaN off the table."""
    xy = world.ball_xy(np.asarray(uv_px, float)[None])[0]
    return world.ball_radius_dw * px_per_dw(world, xy) if np.all(np.isfinite(xy)) else float("nan")


def _without_rods(image: np.ndarray, world: WorldModel, ball_r_px: float) -> np.ndarray:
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


def find_ball(image: np.ndarray, calib: CalibrationResult) -> tuple[BallIdentification, WorldModel]:
    """First identification of the ball by shape (METHOD §5), and its radius in d_w.

    Returns the identification and the world model with the ball radius measured from
    the image (the calibration only had the foosmen's width, invariant 8, to go by).
    """
    world = calib.world
    centre = np.array([0.5 * world.ratios.d_l, 0.5])
    expected_r_px = world.ball_radius_dw * px_per_dw(world, centre)
    ident = identify_ball(
        _without_rods(image, world, expected_r_px),
        world.field_corners_px(margin_dw=0.02),
        lambda uv: ball_radius_px(world, uv),  # perspective: bigger near the camera
        markings=_markings(calib, image),
        exclude_colours=[calib.team_colour],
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


def _markings(calib: CalibrationResult, image: np.ndarray) -> list[CircularMarking]:
    """Round field markings a ball-sized candidate must not be taken for.

    The centre spot as the model predicts it at a typical size, and as the calibration
    saw it (its size is this table's own) — unless something now covers it: a ball put
    on the centre spot (a kick-off) hides it, and is then the one round thing there.
    """
    out = centre_markings_px(calib.world.camera, calib.world.ratios)
    if calib.centre_spot_px is not None and calib.centre_spot_patch is not None:
        u, v, r = calib.centre_spot_px
        now = spot_patch(image, u, v, r)
        if now.shape == calib.centre_spot_patch.shape:
            changed = cv2.absdiff(now, calib.centre_spot_patch).max(axis=2) > SPOT_CHANGED_GREY
            if float(np.mean(changed)) < SPOT_CHANGED_FRACTION:
                out.append(CircularMarking((u, v), r, "centre spot"))
    return out


def foosmen_detector(colour: ColourModel, calib: CalibrationResult) -> FoosmenDetector:
    """Detect the 11 controlled foosmen near where the model predicts them.

    Near the predictions first (cheap); when too few are found there — the camera was
    bumped and everything moved — identify them afresh by the invariants, ordering each
    rod along the image direction the current model gives for +Y.

    The calibration's mask of static team-coloured scenery is not used here: it is
    attached to the old camera pose, exactly what a check must not assume. A blob a wall
    merges with is one bad sighting, which the robust re-estimate drops.
    """
    layout = calib.world.layout

    def detect(image: np.ndarray, predicted_px: np.ndarray) -> np.ndarray:
        frame = Frame(image, 0.0, (0, 0, image.shape[1], image.shape[0]))
        res = FoosmenTracker(colour, predicted_px).update(frame, predicted_px)
        if res.found.sum() >= len(predicted_px) - 1:
            return res.uv_px
        blobs = detect_colour_blobs(image, colour)
        world = calib.world
        try:
            ident = identify_foosmen(blobs.uv_px, undistort=world.camera.undistort, layout=layout)
        except TableLayoutError:
            return res.uv_px  # a hand over the table: report what was seen near the predictions
        roles = [r.role for r in layout.controlled]
        at0 = world.camera.undistort(world.predict_foosmen_px(dict.fromkeys(roles, 0.0)))
        at1 = world.camera.undistort(world.predict_foosmen_px(dict.fromkeys(roles, 1.0)))
        ydir: dict[str, np.ndarray] = {}
        start = 0
        for rod in layout.controlled:  # +Y in the image, per rod, as the model sees it
            d = at1[start : start + rod.n_men].mean(axis=0) - at0[start : start + rod.n_men].mean(axis=0)
            ydir[rod.role] = d / np.linalg.norm(d)
            start += rod.n_men
        return ident.with_y_direction(ydir).uv_px

    return detect


def start_play(
    frames: FrameSource,
    rods: Rods,
    clock: Clock,
    calib: CalibrationResult,
    settings: PlaySettings | None = None,
    update: UpdateSettings | None = None,
    threaded_update: bool = False,
) -> tuple[PlayLoop, BallIdentification]:
    """Identify the ball and build the play loop with its world-model updater."""
    frame = frames.grab()
    image = frame.image
    if calib.static_mask is not None and calib.static_mask.shape == image.shape[:2]:
        image = image.copy()
        image[calib.static_mask] = 0
    ident, world = find_ball(image, calib)  # CalibrationError with what was seen, if no ball
    ref = ModelRef(world)
    # The tracker expects the ball's size where each ROI is, from the current model (in an
    # oblique view the ball images ~2x bigger near the camera); within one ROI the size
    # still varies a little: a "whole" ball is one above 65 % of the expected area.
    tracker = BallTracker.from_identification(
        ident,
        world.field_corners_px(margin_dw=0.02),
        frames.image_size_px,
        timestamp_s=frame.timestamp_s,
        config=BallTrackerConfig(full_area_ratio=0.65),
        radius_at=ball_radius_px_at(ref),
    )
    detect = foosmen_detector(calib.team_colour, calib)
    updater = (ThreadedUpdater if threaded_update else DeferredUpdater)(ref, detect, update)
    loop = PlayLoop(frames, rods, clock, ref, calib.encoders, tracker, updater, settings or PlaySettings())
    return loop, ident
