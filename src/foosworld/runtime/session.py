"""From a calibrated table to a running player: ball first, then the loop (METHOD §7).

``start_play`` is what ``foosworld demo`` and ``foosworld play`` call after calibration:
it identifies the ball by shape (learning its colour and size), then wires the ball
tracker, the rod response and the world-model updater into a :class:`PlayLoop`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np

from foosworld.calibration.pipeline import CalibrationResult, spot_patch, spot_patch_centre
from foosworld.interfaces import Clock, Frame, FrameSource, Rods
from foosworld.runtime.model_ref import ModelRef
from foosworld.runtime.play import PlayLoop, PlaySettings, ball_field_px, rod_axes_px
from foosworld.runtime.update import DeferredUpdater, FoosmenDetector, ThreadedUpdater, UpdateSettings
from foosworld.topology import TableLayoutError
from foosworld.vision.ball.identify import (
    BallIdentification,
    CircularMarking,
    centre_markings_px,
)
from foosworld.vision.ball.tracker import BallTracker, BallTrackerConfig
from foosworld.vision.blobs import detect_colour_blobs
from foosworld.vision.colour import ColourModel
from foosworld.vision.first_ball import find_ball as first_ball
from foosworld.vision.first_ball import tracked_ball_radii_px, tracked_ball_radius_px
from foosworld.vision.foosmen import identify_foosmen
from foosworld.vision.opponents import OpponentView
from foosworld.vision.tracking import FoosmenTracker
from foosworld.world import WorldModel

log = logging.getLogger(__name__)

# The centre spot is as calibration saw it unless its disc changed: the median change over
# the disc (the largest of the three channels) beyond SPOT_NOISE_FACTOR times what the rest of
# its patch changed by (sensor noise, compression, a flicker of the light: the 90th
# percentile outside two spot radii), and beyond SPOT_CHANGED_MIN_GREY grey levels.
SPOT_NOISE_FACTOR, SPOT_CHANGED_MIN_GREY = 2.0, 8.0

# The fastest ball the tracker's ROI must keep up with, in ball diameters per second: a
# 30 mm ball (the simulated EUTAFT's) at 10 m/s, the fastest shots of issue 13 (a 35 mm
# ball: 12 m/s; real shots reach 10-15 m/s). The tracker's default, 180 (5.4 m/s for that
# ball), caps its velocity estimate there, so its ROI falls behind a faster ball by the
# difference every frame, and the ROI of a ball it missed grows slower than the ball runs.
MAX_BALL_SPEED_DIAMETERS_S = 340.0


def play_tracker_config() -> BallTrackerConfig:
    """The ball tracker's settings in play (:func:`start_play`).

    Within one ROI the ball's expected size still varies a little: a "whole" ball is one
    above 65 % of the expected area.
    """
    return BallTrackerConfig(full_area_ratio=0.65, max_speed_diameters_s=MAX_BALL_SPEED_DIAMETERS_S)


class ExpectedBallRadius:
    """The ball's expected image radius (px) at a pixel (2,), from whichever model is current.

    :func:`~foosworld.vision.first_ball.tracked_ball_radius_px` (a sphere's image) sampled on a
    grid of ``cell_px`` over the image once per model, then interpolated bilinearly: the tracker
    asks for it at every ROI, where the exact back-projection and four projections cost more
    than the rest of the ball's tracking, and the radius changes only with perspective, smoothly
    (bilinear error under 0.1 % on the reference poses: tests/runtime/test_expected_radius.py).
    NaN off the table (where a corner of the pixel's cell is), as the exact function.
    """

    def __init__(self, ref: ModelRef, cell_px: int = 16) -> None:
        self.ref = ref
        self.cell_px = int(cell_px)
        self._world: WorldModel | None = None
        self._grid: list[list[float]] = []

    def _build(self, world: WorldModel) -> None:
        w, h = world.camera.image_size_px
        c = self.cell_px
        us, vs = np.arange(0, w + c, c, dtype=float), np.arange(0, h + c, c, dtype=float)
        uv = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
        r = tracked_ball_radii_px(world, uv)
        self._grid = r.reshape(len(vs), len(us)).tolist()
        self._world = world

    def __call__(self, uv_px: np.ndarray) -> float:
        world = self.ref.current
        if world is not self._world:
            self._build(world)
        g = self._grid
        fu, fv = float(uv_px[0]) / self.cell_px, float(uv_px[1]) / self.cell_px
        i, j = math.floor(fv), math.floor(fu)
        if not (0 <= i < len(g) - 1 and 0 <= j < len(g[0]) - 1):
            return tracked_ball_radius_px(world, np.asarray(uv_px, float))  # off the image: exact
        a, b = fu - j, fv - i
        top = g[i][j] + a * (g[i][j + 1] - g[i][j])
        bottom = g[i + 1][j] + a * (g[i + 1][j + 1] - g[i + 1][j])
        return top + b * (bottom - top)


def ball_radius_px_at(ref: ModelRef) -> Callable[[np.ndarray], float]:
    """The ball's expected image radius at a pixel (2,), from whichever model is current."""
    return ExpectedBallRadius(ref)


def find_ball(image: np.ndarray, calib: CalibrationResult) -> tuple[BallIdentification, WorldModel]:
    """First identification of the ball by shape (METHOD §5), and its radius in d_w.

    :func:`foosworld.vision.first_ball.find_ball` with this calibration's centre spot and
    team colour.
    """
    return first_ball(image, calib.world, _markings(calib, image), [calib.team_colour])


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
        if now.shape == calib.centre_spot_patch.shape and not spot_covered(
            now, calib.centre_spot_patch, spot_patch_centre(u, v, r), r
        ):
            out.append(CircularMarking((u, v), r, "centre spot"))
    return out


def spot_covered(now: np.ndarray, before: np.ndarray, centre: tuple[int, int], radius_px: float) -> bool:
    """Has something covered the centre spot? Two patches of it (:func:`spot_patch`), now and
    as calibration saw it, centred at ``centre`` (column, row) with the spot's radius.

    Covered when the spot's disc changed well beyond the rest of the patch: a ball on the
    spot changes all of its disc, by little when ball and spot are alike (a white ball on
    a white spot in dim light: 14 grey levels), while noise, compression and the light
    change the whole patch alike.
    """
    change = cv2.absdiff(now, before).max(axis=2).astype(np.float32)
    yy, xx = np.mgrid[: change.shape[0], : change.shape[1]]
    rad = np.hypot(xx - centre[0], yy - centre[1])
    disc, rest = change[rad <= radius_px], change[rad > 2.0 * radius_px]
    if disc.size == 0:
        return False
    noise = float(np.percentile(rest, 90)) if rest.size else 0.0
    return float(np.median(disc)) > max(SPOT_CHANGED_MIN_GREY, SPOT_NOISE_FACTOR * noise)


def _with_covered_spot(ident: BallIdentification, calib: CalibrationResult) -> BallIdentification:
    """The identification with the centre spot among its distractors, if the ball covered it.

    The identification lists the other ball-coloured, ball-sized round things on the field
    as distractors a scan must not take for the ball. A ball found on the centre spot
    (put there for a kick-off) hides the spot, so the spot is not among them; once the ball
    has gone, a spot of the ball's colour is the one ball-like thing a scan would lock onto
    for good. The spot as calibration saw it (its own size) is added when at least half
    of its disc has the ball's colour. A scan then acquires a ball lying still on the spot
    only once it has left it; a ball being tracked over the spot is not affected.
    """
    if calib.centre_spot_px is None or calib.centre_spot_patch is None:
        return ident
    u, v, r = calib.centre_spot_px
    if math.hypot(ident.uv_px[0] - u, ident.uv_px[1] - v) > max(r, ident.radius_px):
        return ident  # the spot was in view: the identification has judged it
    patch = calib.centre_spot_patch
    cu, cv_ = spot_patch_centre(u, v, r)
    yy, xx = np.mgrid[: patch.shape[0], : patch.shape[1]]
    disc = (xx - cu) ** 2 + (yy - cv_) ** 2 <= (0.8 * r) ** 2
    if not disc.any() or float(np.mean(ident.colour.mask(patch)[disc] > 0)) < 0.5:
        return ident
    spot = np.array([[u, v, max(r, ident.radius_px)]])
    return replace(ident, distractors_px=np.vstack([ident.distractors_px.reshape(-1, 3), spot]))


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
    ident = _with_covered_spot(ident, calib)
    ref = ModelRef(world)
    # The tracker expects the ball's size where each ROI is, from the current model (in an
    # oblique view the ball images ~2x bigger near the camera).
    tracker = BallTracker.from_identification(
        ident,
        ball_field_px(world),  # end wall to end wall: behind the keepers too
        frames.image_size_px,
        timestamp_s=frame.timestamp_s,
        config=play_tracker_config(),
        radius_at=ball_radius_px_at(ref),
        rod_axes=rod_axes_px(world),  # no whole ball on a rod: a rod's highlight is not followed
    )
    detect = foosmen_detector(calib.team_colour, calib)
    updater = (ThreadedUpdater if threaded_update else DeferredUpdater)(ref, detect, update)
    settings = settings or PlaySettings()
    opponents = None
    if settings.strike is not None:
        try:  # the opponent's colour by its layout along its rods (invariants 2, 8)
            opponents = OpponentView.learn(frame.image, world, [calib.team_colour])
        except ValueError as exc:
            log.warning("the opponent's men will not be seen (strikes aim at the goal's middle): %s", exc)
    loop = PlayLoop(frames, rods, clock, ref, calib.encoders, tracker, updater, settings, opponents=opponents)
    return loop, ident
