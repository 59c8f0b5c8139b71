"""The ball tracked by colour and position, one ROI per frame (METHOD §5, "Ball, afterwards").

Each step (:class:`BallTracker`) looks only at a region of interest (ROI) around the
predicted pixel position and measures the ball there by its colour
(:func:`~foosworld.vision.ball.measure.measure_ball`); an alpha–beta filter smooths
position and velocity. A ball not seen is held at its last position for a few frames
(``occluded``), then searched for by cycling the ROI over tiles covering the field
(``lost``) until seen again (``found``).

Known limitation (measured on synthetic frames and the MuJoCo sim, see
``benchmarks/bench_ball.py``): light-grey rods hide a *white* ball entirely (occluded)
while it passes under them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from foosworld.interfaces import Frame, FrameError, FrameSource
from foosworld.vision.ball.identify import BallIdentification
from foosworld.vision.ball.measure import (
    BallMeasurement,
    BlobLimits,
    RodAxes,
    look_near,
    measure_ball,
    ruled_out_as_distractor,
)
from foosworld.vision.blobs import polygon_mask
from foosworld.vision.colour import ColourModel

log = logging.getLogger(__name__)


class BallState(StrEnum):
    """Where the tracker stands (METHOD §5, §7 step 2)."""

    TRACKING = "tracking"  # seen in the ROI around the prediction
    FOUND = "found"  # seen again after being lost (by the ROI scan)
    OCCLUDED = "occluded"  # not seen for a few frames; last position held
    LOST = "lost"  # not seen for longer; the ROI cycles over the field


RADIUS_DRIFT_MAX = 1.2
"""How far the tracker's expected ball size may drift, learning from whole-ball blobs, from the
size the first identification measured (relative to the world model's expectation where the
ball is, so perspective does not count): a whole ball does not shrink or grow. Shading takes a
white ball's dark side out of its colour mask by some 10 %, and that is already in the first
identification's size; a ball sinking from view a little more each frame (rolling under a
foosman) gives blobs each close enough to the expectation to teach it. Unbounded, such blobs
drifted the expectation to 0.62 of the ball's (match seed 4): the real ball, 2.6 × the expected
area, was then refused by every scan (:attr:`BlobLimits.acquire_area_ratio` up to 1.6), and
the player saw the ball 17 % of the game."""


@dataclass(frozen=True)
class BallTrackerConfig(BlobLimits):
    """Tuning of :class:`BallTracker`; defaults hold for 100–500 Hz and any table.

    The blob limits (:class:`~foosworld.vision.ball.measure.BlobLimits`) say which blobs of
    the ball's colour may be the ball in each ROI.

    ``max_speed_px_s``: fastest image speed the ROI must allow; ``None`` derives it from
    the ball's size: a ~34 mm ball at up to ~6 m/s moves ``max_speed_diameters_s``
    (180) diameters per second, whatever the camera's scale.
    """

    max_speed_px_s: float | None = None
    max_speed_diameters_s: float = 180.0
    roi_radius_factor: float = 1.6  # ROI half-size = this × r + possible motion
    first_look_factor: float | None = 1.6  # look first within this × r of the prediction (None: never)
    max_roi_side_px: int = 400
    occluded_frames: int = 8  # misses before "lost"
    gain_pos: float = 0.85  # tracking-filter gains on position and velocity ("alpha-beta" filter)
    gain_vel: float = 0.5
    nominal_period_s: float = 0.01
    # default: 24 r, at least 96 and at most 480 px: a 1440 x 1080 view in a third of the frames
    # that tiles of 12 r need (54 frames), so a rolling ball is found again sooner in play
    scan_tile_px: int | None = None
    revisit_every: int = 4  # during the scan, every n-th ROI looks at the last position again


@dataclass(frozen=True)
class BallObservation:
    """The tracker's answer for one frame (full-frame px, s).

    ``uv_px``: measured centre when ``visible``, else the last known one (None before the
    ball was ever seen). ``predicted_uv_px``: where the next grab will centre its ROI.
    ``partial``: the ball was only partly visible (centre from a fixed-radius outline fit).
    ``skipped``: the frame was unreadable; nothing else changed.
    """

    state: BallState
    uv_px: np.ndarray | None
    visible: bool
    partial: bool
    radius_px: float
    velocity_px_s: np.ndarray
    predicted_uv_px: np.ndarray | None
    timestamp_s: float
    roi_px: tuple[int, int, int, int]
    skipped: bool = False


class BallTracker:
    """Colour + position tracking of the ball in ROIs (METHOD §5, "Ball, afterwards").

    Parameters
    ----------
    colour : the ball's colour model (``BallIdentification.colour``).
    radius_px : the ball's image radius (updated from whole-ball measurements).
    field_polygon_px : (N, 2) px, where the ball can be; the scan tiles cover it.
    image_size_px : (W, H) of a full frame.
    uv_px : last known centre (2,), e.g. from :func:`identify_ball`; None starts "lost".
    timestamp_s : time of ``uv_px``.
    distractors_px : (M, 3) (u, v, r) static ball-like blobs a scan must not acquire.
    radius_at : optional expected image radius at a pixel (2,) (from the world model:
        in an oblique view the ball images much bigger near the camera than far from
        it). The tracker then expects ``radius_at(roi centre) × k`` in every ROI, and
        learns the one factor ``k`` from whole-ball measurements; without it, one radius.
    rod_axes : the rods' axes in the image (from the world model, :class:`RodAxes`): a whole
        blob centred on one is a piece of a rod, never the ball. None: not used.
    """

    def __init__(
        self,
        colour: ColourModel,
        radius_px: float,
        field_polygon_px: np.ndarray,
        image_size_px: tuple[int, int],
        *,
        uv_px: np.ndarray | None = None,
        timestamp_s: float | None = None,
        distractors_px: np.ndarray | None = None,
        config: BallTrackerConfig | None = None,
        radius_at: Callable[[np.ndarray], float] | None = None,
        rod_axes: RodAxes | None = None,
    ) -> None:
        if not radius_px > 0:
            raise ValueError(f"radius_px must be positive, got {radius_px}")
        self.colour = colour
        self.config = config or BallTrackerConfig()
        self.radius_px = float(radius_px)
        self.radius_at = radius_at
        self.rod_axes = rod_axes
        self._radius_k = 1.0
        if radius_at is not None and uv_px is not None:
            self._radius_k = float(radius_px) / max(float(radius_at(np.asarray(uv_px, float))), 1e-6)
        self._radius_k0 = self._radius_k  # the size as first identified: what the learning stays near
        self.field_polygon_px = np.asarray(field_polygon_px, float).reshape(-1, 2)
        self.image_size_px = (int(image_size_px[0]), int(image_size_px[1]))
        self.distractors_px = (
            np.zeros((0, 3)) if distractors_px is None else np.asarray(distractors_px, float).reshape(-1, 3)
        )
        # The filter's state in plain floats (px, px/s): a frame's arithmetic on 2-vectors
        # costs less in Python than numpy's per-call overhead.
        self._x: tuple[float, float] | None = None if uv_px is None else _pair(uv_px)  # filtered position
        self._v = (0.0, 0.0)
        self._v_seen = (0.0, 0.0)
        self._t = timestamp_s
        self._t_seen = timestamp_s
        self._last_uv = self._x
        self._period = self.config.nominal_period_s
        self._t_frame = timestamp_s  # the last frame's time: the period is frame to frame
        self._misses = 0
        self.state = BallState.TRACKING if uv_px is not None else BallState.LOST
        self._scan_i = 0
        self._scan_calls = 0
        self._pending_roi: tuple[int, int, int, int] | None = None
        self._pending_scan = False
        self.scan_tiles_px = self._make_tiles()

    @classmethod
    def from_identification(
        cls,
        ident: BallIdentification,
        field_polygon_px: np.ndarray,
        image_size_px: tuple[int, int],
        *,
        timestamp_s: float | None = None,
        config: BallTrackerConfig | None = None,
        radius_at: Callable[[np.ndarray], float] | None = None,
        rod_axes: RodAxes | None = None,
    ) -> BallTracker:
        """A tracker starting at the identified ball, with its learned colour."""
        return cls(
            ident.colour,
            ident.radius_px,
            field_polygon_px,
            image_size_px,
            uv_px=ident.uv_px,
            timestamp_s=timestamp_s,
            distractors_px=ident.distractors_px,
            config=config,
            radius_at=radius_at,
            rod_axes=rod_axes,
        )

    # -- quantities ------------------------------------------------------------------
    @property
    def max_speed_px_s(self) -> float:
        c = self.config
        return (
            c.max_speed_px_s if c.max_speed_px_s is not None else c.max_speed_diameters_s * 2 * self.radius_px
        )

    @property
    def uv_px(self) -> np.ndarray | None:
        """Last measured centre (2,) px, or None if never seen."""
        return None if self._last_uv is None else np.array(self._last_uv)

    @property
    def velocity_px_s(self) -> np.ndarray:
        return np.array(self._v)

    @property
    def period_s(self) -> float:
        """Estimated frame period (s), from timestamps."""
        return self._period

    def predicted_uv_px(self, dt_s: float | None = None) -> np.ndarray | None:
        """Where the ball should be ``dt_s`` (default: one frame period) after the last update."""
        p = self._predicted(dt_s)
        return None if p is None else np.array(p)

    def _predicted(self, dt_s: float | None = None) -> tuple[float, float] | None:
        if self._x is None:
            return None
        if self.state in (BallState.OCCLUDED, BallState.LOST):
            return self._x  # hidden: hold, don't extrapolate into the unknown
        dt = self._period if dt_s is None else dt_s
        return (self._x[0] + self._v[0] * dt, self._x[1] + self._v[1] * dt)

    # -- ROI choice ------------------------------------------------------------------
    def _clip_roi(self, cu: float, cv: float, half: float) -> tuple[int, int, int, int]:
        W, H = self.image_size_px
        half = min(half, self.config.max_roi_side_px / 2)
        x0 = math.floor(cu - half)
        y0 = math.floor(cv - half)
        side = math.ceil(2 * half) + 1
        x0 = min(max(x0, 0), max(W - side, 0))
        y0 = min(max(y0, 0), max(H - side, 0))
        return (x0, y0, min(side, W), min(side, H))

    def next_roi(self, predicted_uv_px: np.ndarray | None = None) -> tuple[int, int, int, int]:
        """The ROI (x0, y0, w, h) px for the next grab; also remembered for :meth:`update`.

        Tracking: centred on the prediction (the caller's, if given), half-size
        ``roi_radius_factor × r`` plus the distance the ball can deviate in one frame at
        the maximum speed. Occluded: centred on the last position, growing with the time
        since it was seen. Lost: the next scan tile (every ``revisit_every``-th call the
        last position again).
        """
        r = self.radius_px
        vmax = self.max_speed_px_s
        c = self.config
        self._pending_scan = False
        if self.state == BallState.LOST or self._x is None:
            self._scan_calls += 1
            if self._x is not None and c.revisit_every > 0 and self._scan_calls % c.revisit_every == 0:
                roi = self._clip_roi(self._x[0], self._x[1], c.roi_radius_factor * r + vmax * self._period)
            else:
                roi = self.scan_tiles_px[self._scan_i % len(self.scan_tiles_px)]
                self._scan_i += 1
            self._pending_scan = True
        elif self.state == BallState.OCCLUDED:
            dt = self._period * (self._misses + 1)
            cu, cv = self._x if predicted_uv_px is None else _pair(predicted_uv_px)
            roi = self._clip_roi(cu, cv, c.roi_radius_factor * r + vmax * dt)
        else:
            p = self._predicted() if predicted_uv_px is None else _pair(predicted_uv_px)
            assert p is not None
            roi = self._clip_roi(p[0], p[1], c.roi_radius_factor * r + vmax * self._period)
        self._pending_roi = roi
        if self.radius_at is not None:
            r_here = float(self.radius_at(np.array([roi[0] + 0.5 * roi[2], roi[1] + 0.5 * roi[3]])))
            if r_here > 0:  # (not NaN: the ROI's centre is on the table)
                self.radius_px = self._radius_k * r_here
        return roi

    def _make_tiles(self) -> list[tuple[int, int, int, int]]:
        """Tiles (x0, y0, w, h) covering the field polygon, overlapping by a ball diameter + margin,
        in serpentine row order (deterministic)."""
        W, H = self.image_size_px
        r = self.radius_px
        c = self.config
        side = c.scan_tile_px or int(np.clip(24 * r, 96, 480))
        side = min(side, W, H)
        overlap = int(np.ceil(2.4 * r)) + 2
        step = max(side - overlap, 1)
        poly = self.field_polygon_px
        u0, v0 = max(0, int(np.floor(poly[:, 0].min() - r))), max(0, int(np.floor(poly[:, 1].min() - r)))
        u1, v1 = min(W, int(np.ceil(poly[:, 0].max() + r))), min(H, int(np.ceil(poly[:, 1].max() + r)))
        xs = list(range(u0, max(u1 - side, u0) + 1, step))
        if xs[-1] + side < u1:
            xs.append(max(u1 - side, 0))
        ys = list(range(v0, max(v1 - side, v0) + 1, step))
        if ys[-1] + side < v1:
            ys.append(max(v1 - side, 0))
        fmask = polygon_mask((H, W), poly)
        tiles = []
        for j, y in enumerate(ys):
            row = xs if j % 2 == 0 else xs[::-1]
            for x in row:
                if fmask[y : y + side, x : x + side].any():
                    tiles.append((x, y, min(side, W - x), min(side, H - y)))
        return tiles or [(0, 0, W, H)]

    # -- one step --------------------------------------------------------------------
    def step(self, source: FrameSource, predicted_uv_px: np.ndarray | None = None) -> BallObservation:
        """Choose the ROI, grab it from ``source`` and update (METHOD §7, step 2)."""
        roi = self.next_roi(predicted_uv_px)
        try:
            frame = source.grab_roi(*roi)
        except FrameError as e:
            return self._skip(f"frame error: {e}")
        return self.update(frame)

    def update(self, frame: Frame | None) -> BallObservation:
        """Locate the ball in ``frame`` (an ROI from :meth:`next_roi`, or a full frame).

        A full (or larger) frame is cropped to the pending ROI, so the cost stays that of
        the ROI. An unreadable frame (None, empty image) is skipped with a warning.
        """
        if frame is None or frame.image is None:
            return self._skip("no image")
        img = np.asarray(frame.image)
        if img.size == 0:
            return self._skip("no image")
        if img.ndim != 3 or img.shape[2] != 3:
            return self._skip(f"image of shape {img.shape} is not BGR (h, w, 3)")
        roi = self._pending_roi if self._pending_roi is not None else self.next_roi()
        scanning = self._pending_scan
        self._pending_roi = None
        fx0, fy0, fw, fh = frame.roi_px
        # Crop the frame to the ROI it was asked for (no-op when the source did it).
        ax0, ay0 = max(roi[0], fx0), max(roi[1], fy0)
        ax1, ay1 = min(roi[0] + roi[2], fx0 + img.shape[1]), min(roi[1] + roi[3], fy0 + img.shape[0])
        if ax1 <= ax0 or ay1 <= ay0:
            ax0, ay0, ax1, ay1 = fx0, fy0, fx0 + img.shape[1], fy0 + img.shape[0]
        sub = img[ay0 - fy0 : ay1 - fy0, ax0 - fx0 : ax1 - fx0]
        used_roi = (ax0, ay0, ax1 - ax0, ay1 - ay0)
        t = float(frame.timestamp_s)
        c = self.config
        r = self.radius_px
        p = self._predicted()
        gate = r + self.max_speed_px_s * self._period
        meas = None
        # taken up again after it was hidden: not at a known static ball-like thing (the
        # centre spot), as a scan does not (the tracker held the spot for 70 s of a match)
        reacquiring = self.state == BallState.OCCLUDED
        if c.first_look_factor is not None and p is not None and not scanning and not reacquiring:
            half = c.first_look_factor * r
            meas = look_near(
                sub, (ax0, ay0), self.colour, r, c, p, half, gate_px=gate, rods=self.rod_axes,
                distractors_px=self.distractors_px,
            )  # fmt: skip
        if meas is None:
            meas = measure_ball(
                sub,
                np.array([ax0, ay0], float),
                self.colour,
                r,
                c,
                scanning=scanning,
                predicted_uv_px=None if p is None else np.array(p),
                gate_px=gate,
                distractors_px=self.distractors_px,
                rods=self.rod_axes,
                field_px=self.field_polygon_px,
                reacquiring=reacquiring,
            )
        if (
            meas is not None
            and meas.partial
            and self.state == BallState.OCCLUDED
            and self._x is not None
            and math.hypot(meas.uv_px[0] - self._x[0], meas.uv_px[1] - self._x[1])
            > 2.0 * r + 1.2 * math.hypot(*self._v_seen) * max(t - (self._t_seen or t), 0.0)
        ):
            # While the ball is hidden the ROI grows; a fragment farther from where it
            # vanished than it could have rolled is more likely a piece of a line or rod
            # of its colour than the ball: wait for a whole ball there.
            meas = None
        return self._advance(meas, t, used_roi)

    def _skip(self, why: str) -> BallObservation:
        log.warning(
            "ball tracker: skipping an unreadable frame (%s); keeping state %s", why, self.state.value
        )
        self._pending_roi = None
        if self._pending_scan:  # that tile was never looked at: look at it next time
            self._scan_i = max(self._scan_i - 1, 0)
        return self._not_seen(float("nan") if self._t is None else self._t, (0, 0, 0, 0), skipped=True)

    def _not_seen(self, t: float, roi: tuple[int, int, int, int], skipped: bool = False) -> BallObservation:
        """The observation of a frame without the ball: the last known centre, held."""
        return BallObservation(
            self.state,
            self.uv_px,
            False,
            False,
            self.radius_px,
            self.velocity_px_s,
            self.predicted_uv_px(),
            t,
            roi,
            skipped=skipped,
        )

    def _advance(
        self, meas: BallMeasurement | None, t: float, roi: tuple[int, int, int, int]
    ) -> BallObservation:
        c = self.config
        # The frame period from one frame to the next, never from the last sighting: while the
        # ball is lost the filter's time stands still, and a period grown over the scan made
        # the ROI of a ball just found 400 px wide, where the tracker took up a line piece.
        if self._t_frame is not None and t > self._t_frame:
            self._period += 0.2 * (min(t - self._t_frame, 0.1) - self._period)
        self._t_frame = t if self._t_frame is None else max(self._t_frame, t)
        if meas is not None:
            was_lost = self.state == BallState.LOST or self._x is None
            mu, mv = float(meas.uv_px[0]), float(meas.uv_px[1])
            if was_lost or self._t is None or not t > self._t:
                self._x, self._v = (mu, mv), (0.0, 0.0)
            else:
                assert self._x is not None  # tracking implies a position
                dt = t - self._t
                (xu, xv), (vu, vv) = self._x, self._v
                pu, pv = xu + vu * dt, xv + vv * dt
                ru, rv = mu - pu, mv - pv
                a, b = (c.gain_pos, c.gain_vel) if not meas.partial else (0.6, 0.2)
                self._x = (pu + a * ru, pv + a * rv)
                vu, vv = vu + (b / dt) * ru, vv + (b / dt) * rv
                vmax = self.max_speed_px_s
                sp = math.hypot(vu, vv)
                if sp > vmax:
                    vu, vv = vu * (vmax / sp), vv * (vmax / sp)
                self._v = (vu, vv)
            self._t = t
            self._t_seen = t
            self._v_seen = self._v
            self._last_uv = (mu, mv)
            self._misses = 0
            if not meas.partial and 0.85 < meas.area_ratio < 1.2:
                gain = 0.1 * (meas.radius_px - self.radius_px)
                k0 = self._radius_k0
                k = min(
                    max(self._radius_k * (1.0 + gain / self.radius_px), k0 / RADIUS_DRIFT_MAX),
                    k0 * RADIUS_DRIFT_MAX,
                )
                self.radius_px *= k / self._radius_k
                self._radius_k = k
            self.state = BallState.FOUND if was_lost else BallState.TRACKING
            return BallObservation(
                self.state,
                meas.uv_px,  # the measurement's own array: nothing else holds it
                True,
                meas.partial,
                meas.radius_px,
                self.velocity_px_s,
                self.predicted_uv_px(),
                t,
                roi,
            )
        self._misses += 1
        if self.state != BallState.LOST:
            if self._misses > c.occluded_frames:
                self.state = BallState.LOST
                self._scan_i = self._nearest_tile()
                self._scan_calls = 0
            else:
                self.state = BallState.OCCLUDED
            if self._x is not None and self._t is not None and t > self._t:
                # Held, not extrapolated: a hidden ball is most often stopped by what hides it.
                self._t = t
            self._v = (0.0, 0.0) if self.state == BallState.LOST else (0.5 * self._v[0], 0.5 * self._v[1])
        return self._not_seen(t, roi)

    def set_field(
        self,
        field_polygon_px: np.ndarray,
        rod_axes: RodAxes | None = None,
        moved_px: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        """The field moved in the image (the camera was bumped): new outline, new scan tiles.

        ``rod_axes``: the rods' axes in the new view (None: none are used any more).
        ``moved_px``: where a pixel (N, 2) of the old view is in the new one (through the
        table: the old pose's back-projection, the new pose's projection). The distractors
        (static things on the field: the centre spot) move with it; without it they are
        dropped, and a scan may then take the centre spot up before a still ball.
        """
        self.rod_axes = rod_axes
        self.field_polygon_px = np.asarray(field_polygon_px, float).reshape(-1, 2)
        self.scan_tiles_px = self._make_tiles()
        self._scan_i = 0
        if moved_px is None or not len(self.distractors_px):
            self.distractors_px = np.zeros((0, 3))
        else:
            uv = np.asarray(moved_px(self.distractors_px[:, :2]), float).reshape(-1, 2)
            keep = np.isfinite(uv).all(axis=1)
            self.distractors_px = np.column_stack([uv, self.distractors_px[:, 2]])[keep]
            # what is followed is where it is in today's image (the camera moved before the
            # model did): one of them, seen from the new pose, is no ball
            spots = self.distractors_px[:, :2].tolist()
            if (
                self._x is not None
                and self.state != BallState.LOST
                and ruled_out_as_distractor(*self._x, spots, self.radius_px, None)
            ):
                self.lose()

    def rule_out(self, uv_px: np.ndarray, radius_px: float) -> None:
        """What the tracker holds at ``uv_px`` (2,) is no ball (the caller knows where no ball
        can be): a distractor from now on, so the scan never takes it up again, and the ball
        lost. Without the distractor the scan, starting where it lost the ball, would take
        the same thing up first every time.

        The scan goes on from the tile after the one that took the thing up, and looks no
        more where it was: the ball is elsewhere. Restarting there instead traps the scan
        beside anything long and of the ball's colour (a wall's dark inner face for a black
        ball): each new piece of it is ruled out, and the scan restarts beside it again."""
        row = [float(uv_px[0]), float(uv_px[1]), float(radius_px)]
        self.distractors_px = np.vstack([self.distractors_px, row])
        resume = self._scan_i
        self.lose()
        self._scan_i, self._x = resume, None

    def lose(self, near_uv_px: np.ndarray | None = None) -> None:
        """Forget where the ball is (it was picked up and put down elsewhere): scan again.

        The scan accepts only a whole ball, never a fragment near the old position. With
        ``near_uv_px`` (2,) px, where the ball was put down (a kick-off from the centre
        spot), the scan starts at that tile and its revisits look there, not at the ball's
        last position (the goal it went into: after a goal a scan from the far end took
        up to 2 s to reach the served ball).
        """
        if near_uv_px is not None:
            self._x = _pair(near_uv_px)
        self.state = BallState.LOST
        self._scan_i = self._nearest_tile()
        self._scan_calls = 0
        self._misses = self.config.occluded_frames + 1
        self._v = (0.0, 0.0)

    def _nearest_tile(self) -> int:
        """Start the scan at the tile holding the last position (the ball is most likely near)."""
        if self._x is None:
            return 0
        centres = np.array([[x + w / 2, y + h / 2] for x, y, w, h in self.scan_tiles_px])
        return int(np.argmin(np.linalg.norm(centres - np.array(self._x), axis=1)))


def _pair(uv_px: np.ndarray) -> tuple[float, float]:
    """A pixel (2,) as two floats."""
    return float(uv_px[0]), float(uv_px[1])
