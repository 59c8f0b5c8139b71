"""The ball in a real video without a model: a small round moving blob of its own colour (METHOD §5).

The rods-first reading (:mod:`.scene`) gives, per stable segment, the rod lines, the
field's outline and its width along every rod, and the colour clusters of the field and
of both teams. The ball is looked for only inside the field and only where the whole
field is in view, in a small copy of the field (the ball a few pixels across), so the
cost per frame does not depend on the camera's resolution:

* its size is a property of real tables, not of a video: a ball's diameter is about 5 %
  of the field's width (ITSF: 35 mm over 700 mm; invariant 8: close to a foosman's
  width), and the field's width along the rods is measured at every rod, so the expected
  radius follows the perspective from the near end to the far one;
* its colour is distinct from both teams and from the field (invariant 8): at first a
  ball pixel is one further than :data:`DISTINCT_DELTA_E` (CIE76) from every team and
  field colour; then the ball's own colour (in light and shade) is learned from the
  densest colour of the convincing blobs (the ball recurs, glints and hands do not)
  and carried to the video's other segments;
* it moves: only what differs from the segment's still background (the median of frames
  spread over it), and not as a shadow does, counts, so field lines, the centre spot,
  light reflections and resting rods never become the ball; a blob where the background
  shows a foosman or the ball's colour, and that looks as one of the background frames
  shows that place, is that man (or a ball that rested there) moving away and uncovering
  what is beneath, not the ball arriving (a ball passing in front of a resting man looks
  as none of them);
* the rods' steel is no evidence (it is as bright as a white ball): a band about each rod
  line, a rod's diameter wide (16 mm over the ball's 35 mm), is left out;
* a ball is compact: 0.2–2× the area of its disc (partly hidden under a rod or a
  foosman, or blurred), neither a line nor a sliver;
* a ball over a marking of its own colour (a white line under a grey-white ball) is
  darker than the marking with its hue, as a shadow would be: such pixels complete a
  blob that truly moved, not one of their own.

Then a simple tracker with gating: near the last position a candidate continues the
track, or a still ball of its colour is kept there (a resting ball is part of no
background difference); elsewhere only a convincing blob starts a track, and a lit cap
alone only on trial, confirmed when the next frame finds it moved or whole.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.camera import distort_px, undistort_px
from foosworld.vision.blobs import label_components
from foosworld.vision.rodlines import RodLines
from foosworld.vision.rodteams import bgr_lut, bgr_to_lab, lut_lookup, nearest_cluster

BALL_OVER_FIELD_WIDTH = 0.05
"""A ball's diameter over the field's width (ITSF: 35 mm over 700 mm)."""

ROD_OVER_BALL = 0.45
"""A rod's diameter over the ball's (16 mm over 35 mm): the steel band left out about each rod."""

WORK_RADIUS_PX = 4.0
"""The ball's radius in the small copy of the field the search runs on."""

DISTINCT_DELTA_E = 20.0
"""CIE76 distance from every team and field colour beyond which a colour is clearly another."""

MOVED_OVER_NOISE = 4.0
"""A pixel moved when it differs from the background by this many times the median difference."""

AREA_RANGE = (0.2, 2.0)
"""A ball blob's area over its disc's: partly hidden … blurred."""

SEEN_SHARE = (0.3, 1.0)
"""Share of its disc a ball shows in its own colour, seen whole: lit from above, its lower side is
in its own shadow (and nearer the field's colour), so from its lit cap (about a third) to all of it."""

TRACKED_AREA_MIN = 0.1
"""Where a track expects the ball, a blob this share of its disc will do: most of a ball beside a
foosman is hidden by him (seen from one end, the man stands between the camera and the ball)."""

TRACKED_MAX_ASPECT = 3.0
"""Where a track expects the ball, a blob this elongated will do: a fast ball blurs along its path."""

MIN_FILL = 0.4
"""A blob's area over its bounding box's, at least (a disc fills π/4)."""

MAX_ASPECT = 2.2
"""A blob's bounding box's long side over its short one, at most (half a disc is 2). A fast
ball's blur is longer: allowing 3:1 finds ~3 % more balls on the development clips, and
about half as many false ones again."""

GHOST_SHARE = 0.5
"""A blob with more than this share of its pixels on a foosman (or on the ball's colour) in the
background, uncovering there what one of the background frames shows, is that man (or a ball
that rested there) moving away, not the ball arriving."""

SEED_SHARE = 0.5
"""Share of a blob that must have truly moved: the rest may only look as a shadow on a marking of
the ball's colour (a grey ball over a white line is darker than the line, with its hue)."""

ACQUIRE_SCORE = 0.3
"""Shape score (fill × size fit) a blob needs to start a track."""

GATE_RADII = 4.0
"""A candidate continues the track within this many ball radii (times the frames since seen)."""

CONFIRM_MOVE_RADII = 0.5
"""A start on trial (a lit cap only) is confirmed by a next sighting this many ball radii away or
more, or by the whole ball where it was: a bright speck that stays put is a glint on a resting
foosman or a piece of a marking, while a ball showing only its cap is on its way or shows itself
whole next (a resting ball that shows its whole disc starts a track at once)."""

KEEP_FRAMES = 3
"""Frames without a ball after which the track is forgotten."""

COLOUR_SIGMAS = 3.0
"""A pixel within this many standard deviations (Mahalanobis) of the learned ball colour is the ball's."""

COLOUR_FLOOR = 3.0
"""Lab units added in quadrature to the learned spread (JPEG and sensor noise)."""

LEARN_MIN_BLOBS = 3
"""Convincing blobs needed before the ball's colour is learned."""

MODE_DELTA_E = 10.0
"""Blobs whose median colours are this close (CIE76) are taken for one thing seen again."""

SHADOW_RATIO_MIN = 0.2
"""Darkest a shadow makes what is behind it (brightness ratio)."""

SHADOW_HUE_DEG = 6.0
"""Largest change of the BGR colour direction under a shadow (degrees)."""

NEUTRAL_DELTA_E = 2.0 * COLOUR_FLOOR
"""A chroma (a*, b*) further than this from the light's (the steel's) is a colour of its own, not
white or grey: twice the JPEG and sensor noise (:data:`COLOUR_FLOOR`)."""

BACKGROUND_FRAMES = 9
"""Frames of a segment whose median is its still background (the ball moves, markings do not)."""

MIN_OPACITY = 2.0 / 3.0
"""The least opacity (:meth:`SegmentBall.opacity`) of a ball whose position an image gives. A ball
of radius r that travels s during the exposure covers a point of its path for at most 2r/s of it:
under 2/3, it was smeared over more than 1.5 diameters (a streak 2.5 diameters long), and where
it was at the frame's time is not known to within a radius."""

MAN_PIECE_GAP = 0.5
"""A blob between two sides of one resting foosman closer than this share of the ball's diameter is a
piece of him (:meth:`SegmentBall.on_a_man`): a ball there would show its whole width, less a pixel of
the man's rim on each side (at :data:`WORK_RADIUS_PX`, 3/4 of it)."""

HELD_RING_RADII = (1.3, 3.0)
"""The ring about a ball where a hand holding it shows: from just beyond its rim to a diameter beyond."""

HELD_SHARE = 0.25
"""A ball with this share of its ring (:data:`HELD_RING_RADII`) moving in none of the table's
colours (neither a team's, the field's nor the ball's; not a shadow) is in a hand: out of play."""


@dataclass(frozen=True)
class BallColour:
    """The ball's colour: Lab mean (3,) and inverse covariance (3, 3)."""

    mean_lab: np.ndarray
    inv_cov: np.ndarray

    def holds(self, lab: np.ndarray) -> np.ndarray:
        """(N,) bool: Lab colours (N, 3) within :data:`COLOUR_SIGMAS` of the ball's (Mahalanobis)."""
        d = np.asarray(lab, np.float32) - self.mean_lab
        return np.asarray(np.einsum("ni,ij,nj->n", d, self.inv_cov, d) <= COLOUR_SIGMAS**2)


@dataclass(frozen=True)
class BallCandidate:
    """A ball-like blob: centre (2,) in working px (distorted), its shape scores (0–1) and
    ``lab``: the Lab colour (3,) of its pixels' mean."""

    uv_px: np.ndarray
    score: float
    whole: float = 0.0
    lab: np.ndarray | None = None


@dataclass(frozen=True)
class FieldScale:
    """The ball's expected radius over the field (working px).

    ``centres_px``: (8, 2) the middle of the field along each rod (undistorted);
    ``width_px``: (8,) the field's width along each rod; ``lam``, ``pp``: the lens
    (working px) to undistort a pixel with.
    """

    centres_px: np.ndarray
    width_px: np.ndarray
    lam: float
    pp: np.ndarray

    def radius_px(self, uv_px: np.ndarray) -> np.ndarray:
        """The ball's radius (working px) at distorted pixels (N, 2) → (N,): interpolated between the rods."""
        p = undistort_px(np.asarray(uv_px, float).reshape(-1, 2), self.lam, self.pp)
        c = self.centres_px
        d = np.diff(c, axis=0)  # (7, 2) from each rod's field middle to the next
        rel = p[:, None, :] - c[None, :-1]  # (N, 7, 2)
        t = np.clip(np.einsum("nij,ij->ni", rel, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-9), 0.0, 1.0)
        dist = np.linalg.norm(rel - t[..., None] * d[None], axis=2)
        i = np.argmin(dist, axis=1)
        ti = t[np.arange(len(p)), i]
        w = self.width_px[i] + ti * (self.width_px[i + 1] - self.width_px[i])
        return 0.5 * BALL_OVER_FIELD_WIDTH * w


class SegmentBall:
    """The ball search of one still segment, set up once (the initialisation), then per frame.

    Parameters
    ----------
    frames : BGR working copies of frames spread over the segment (their median is the
        background).
    field_px : (4, 2) the field's corners (working px, distorted).
    scale : where the ball is expected (:class:`FieldScale`).
    rods : the rod lines (working px, undistorted).
    centres : (K, 3) the segment's Lab colour clusters; ``men``: the clusters over the
        foosmen (both teams, in light and shade); ``field``: those of the field;
        ``steel``: those of the rods' steel (the light's own colour).
    """

    def __init__(
        self,
        frames: list[np.ndarray],
        field_px: np.ndarray,
        scale: FieldScale,
        rods: RodLines,
        centres: np.ndarray,
        men: tuple[int, ...],
        field: tuple[int, ...],
        steel: tuple[int, ...] = (),
    ) -> None:
        H, W = frames[0].shape[:2]
        x0, y0 = np.floor(field_px.min(axis=0)).astype(int)
        x1, y1 = np.ceil(field_px.max(axis=0)).astype(int)
        self.box = (max(int(x0), 0), max(int(y0), 0), min(int(x1), W), min(int(y1), H))
        self._origin = np.array(self.box[:2], float)  # the small copy's (0, 0) in working px
        self.scale = scale
        r_med = float(np.median(0.5 * BALL_OVER_FIELD_WIDTH * scale.width_px))
        self.f = min(1.0, WORK_RADIUS_PX / max(r_med, 1e-6))
        bx0, by0, bx1, by1 = self.box
        self._blur_px = max(1, round(1.0 / self.f))
        self.size = (max(1, round((bx1 - bx0) * self.f)), max(1, round((by1 - by0) * self.f)))
        inside = np.zeros(self.size[::-1], np.uint8)
        cv2.fillConvexPoly(inside, self._to_small(field_px).round().astype(np.int32), 1)
        rod_band = np.zeros_like(inside)
        rod_path = []  # (n_rods, 40, 2) each rod's image (curved by the lens) in the small copy
        for i in range(rods.n_rods):
            ends = distort_px(
                np.linspace(rods.extent_px[i][0], rods.extent_px[i][1], 40), scale.lam, scale.pp
            )
            rod_path.append(self._to_small(ends))
            thick = ROD_OVER_BALL * 2.0 * float(scale.radius_px(ends[20])[0]) * self.f
            cv2.polylines(
                rod_band, [self._to_small(ends).round().astype(np.int32)], False, 1, max(1, round(thick))
            )
        self.search = (inside > 0) & (rod_band == 0)
        self._rod_path = np.array(rod_path, float).reshape(-1, 40, 2)
        # the expected radius at every pixel of the small copy (small px)
        ys, xs = np.mgrid[0 : self.size[1], 0 : self.size[0]]
        uv = np.column_stack([xs.ravel(), ys.ravel()]) / self.f + np.array(self.box[:2], float)
        self.radius_small = (scale.radius_px(uv) * self.f).reshape(self.size[1], self.size[0])
        self._radius_max = float(self.radius_small.max())
        self._last_px = np.array([self.size[0] - 1, self.size[1] - 1])
        self.inside = inside > 0
        self._stack = np.stack([self.small(f) for f in frames])
        self.background = np.median(self._stack, axis=0).astype(np.uint8)
        self._background_f = self.background.astype(np.float32) + 1.0
        self._background_norm = np.sqrt((self._background_f**2).sum(axis=2))
        every_other = np.zeros_like(self.inside)
        every_other[::2, ::2] = True
        self._noise_at = np.flatnonzero(self.inside & every_other)  # where image noise is measured
        c = np.asarray(centres, np.float32)
        ref = c[sorted(set(men) | set(field))]
        # before the ball's own colour is known: clearly none of the men's or the field's
        self.distinct_lut = bgr_lut(
            lambda lab: (
                np.sqrt(((lab[:, None, :] - ref[None]) ** 2).sum(axis=2)).min(axis=1) >= DISTINCT_DELTA_E
            )
        )
        self.other_lut = bgr_lut(lambda lab: ~np.isin(nearest_cluster(lab, c), list(men) + list(field)))
        self._centres, self._men, self._field = c, list(men), list(field)
        self.colour: BallColour | None = None
        self._light_ab = None if not steel else np.asarray(centres, np.float32)[list(steel)].mean(axis=0)[1:]
        self._diff_of: np.ndarray | None = None  # the small copy whose difference is kept
        self._others_of: np.ndarray | None = None  # the small copy whose other frames are kept
        self._others = np.zeros(len(frames), bool)
        self._diff = np.zeros(self.size[::-1], np.uint8)
        self._moved_over = 0.0
        self._distinct = np.zeros(self.size[::-1], bool)
        man_lut = bgr_lut(lambda lab: np.isin(nearest_cluster(lab, c), list(men)))
        self._man_lut = man_lut
        self.background_man = lut_lookup(man_lut, self.background)
        self.background_ball = lut_lookup(self.distinct_lut, self.background)
        self._behind = self.background_man | self.background_ball

    def learn_colour(self, frames: list[np.ndarray]) -> bool:
        """Learn the ball's own colour from its most convincing blobs in ``frames`` (working copies).

        The first search knows only what the ball is not (:data:`DISTINCT_DELTA_E` from the
        teams and the field), which keeps only the ball's brightest part. The moved pixels
        in the discs of the best blobs give the ball's colour in light and shade (a Lab mean
        and covariance); from then on a pixel is the ball's when it is within
        :data:`COLOUR_SIGMAS` of it and nearer to it than to every team and field colour.
        """
        blobs: list[np.ndarray] = []  # Lab pixels of each convincing blob's disc
        ys, xs = np.mgrid[0 : self.size[1], 0 : self.size[0]]
        for img in frames:
            small = self.small(img)
            other = lut_lookup(self.other_lut, small) & self._moved(small)
            for cand in self.candidates(small, markings=False):
                if cand.score < ACQUIRE_SCORE:
                    continue
                p = self._to_small(cand.uv_px[None])[0]
                iy, ix = int(np.clip(p[1], 0, self.size[1] - 1)), int(np.clip(p[0], 0, self.size[0] - 1))
                r = float(self.radius_small[iy, ix])
                disc = ((xs - p[0]) ** 2 + (ys - p[1]) ** 2 <= (0.8 * r) ** 2) & other
                if disc.sum() >= 3:
                    blobs.append(bgr_to_lab(small[disc]))
        if len(blobs) < LEARN_MIN_BLOBS:
            return False
        # the ball recurs with one colour; hands, glints and shadows do not: the densest colour
        med = np.array([np.median(b, axis=0) for b in blobs])
        near = np.linalg.norm(med[:, None] - med[None], axis=2) <= MODE_DELTA_E
        mode = near[int(np.argmax(near.sum(axis=1)))]
        if mode.sum() < LEARN_MIN_BLOBS:
            return False
        lab = np.vstack([b for b, m in zip(blobs, mode, strict=True) if m])
        self.use_colour(
            BallColour(lab.mean(axis=0), np.linalg.inv(np.cov(lab.T) + np.eye(3) * COLOUR_FLOOR**2))
        )
        return True

    def use_colour(self, colour: BallColour) -> None:
        """Search by the ball's own colour from now on (learned here or in another segment).

        A cluster that is the ball's colour is not a team's (invariant 8): a white glint or
        steel over the men; it no longer counts as a foosman.
        """
        c = self._centres
        men = [k for k in self._men if not colour.holds(c[k][None])[0]]
        ref = c[sorted(set(men) | set(self._field))]
        mu = colour.mean_lab

        def is_ball(x: np.ndarray) -> np.ndarray:
            to_ref = np.sqrt(((x[:, None, :] - ref[None]) ** 2).sum(axis=2)).min(axis=1)
            return colour.holds(x) & (np.linalg.norm(x - mu, axis=1) < to_ref)

        self.distinct_lut = bgr_lut(is_ball)
        man_lut = bgr_lut(lambda lab: np.isin(nearest_cluster(lab, c), men))
        self._man_lut = man_lut
        self.background_man = lut_lookup(man_lut, self.background)
        self.background_ball = lut_lookup(self.distinct_lut, self.background)
        self._behind = self.background_man | self.background_ball
        self.colour = colour
        self._diff_of = None  # the ball's colour changed: the frame's masks too
        # the ball's mean colour in BGR (the inverse of bgr_to_lab's scaling), for opacity()
        lab8 = np.asarray(colour.mean_lab, float) * [255.0 / 100.0, 1.0, 1.0] + [0.0, 128.0, 128.0]
        bgr = cv2.cvtColor(lab8.clip(0, 255).astype(np.uint8).reshape(1, 1, 3), cv2.COLOR_LAB2BGR)
        self._ball_bgr = bgr[0, 0].astype(float)
        # the bare field's typical brightness (BGR norm), the light the ball's colour was learned in
        bare = self.inside & ~self.background_ball & ~self.background_man
        self._field_norm = float(np.median(self._background_norm[bare])) if bare.any() else 1.0

    def looks_like_ball(self, cand: BallCandidate) -> bool:
        """Whether a blob's mean colour has the ball's hue rather than the light's (only such
        blobs are candidates).

        The rods' steel reflects the light's own colour (the brightest cluster on the rods'
        axis, :attr:`TeamColours.background`), and so do the white markings, glints and a
        glossy foosman's lit head or back. A pixel is the ball's when it is within
        :data:`COLOUR_SIGMAS` of the ball's colour, which is learned over light and shade and
        so reaches out to those greys and whites; seen whole, a ball of a colour (its
        chroma further than :data:`NEUTRAL_DELTA_E` from the light's) shows its own hue, so a
        blob whose chroma (a*, b*) is nearer to the light's than to the ball's is a piece
        of steel, marking or man lit up or uncovered. A white ball (the light's colour)
        leaves this test void; before the ball's colour is known it is void too.
        """
        if self.colour is None or cand.lab is None or self._light_ab is None:
            return True
        ball_ab = self.colour.mean_lab[1:]
        if np.linalg.norm(ball_ab - self._light_ab) <= NEUTRAL_DELTA_E:
            return True
        ab = cand.lab[1:]
        return bool(np.linalg.norm(ab - ball_ab) < np.linalg.norm(ab - self._light_ab))

    def _moved(
        self,
        small: np.ndarray,
        window: tuple[slice, slice] | None = None,
        where: np.ndarray | None = None,
        on_marking: np.ndarray | None = None,
    ) -> np.ndarray:
        """(h, w) bool: differs from the still background, and not as a shadow on it.

        ``window``: (rows, columns) of the small copy to answer for (the noise is the
        whole field's all the same); ``where``: only there (bool, the window's shape).

        The threshold is relative: the median difference over the field (image noise and
        compression) times :data:`MOVED_OVER_NOISE`. A shadow darkens what is behind it and
        keeps its hue: a pixel darker than the background with (nearly) its colour
        direction in BGR is a shadow (of a hand, a foosman or the ball), not a new object.
        ``on_marking`` (bool, the window's shape): set where such a darker pixel lies on a
        marking of the ball's colour (a grey ball over a white line looks as its shadow).
        """
        self._of_frame(small)
        win = window or (slice(None), slice(None))
        moved = (self._diff[win] > self._moved_over) & self.inside[win]
        if where is not None:
            moved &= where
        ys, xs = np.nonzero(moved)
        if len(ys):
            cur = small[win][ys, xs].astype(np.float32)
            bg = self._background_f[win][ys, xs]
            n_cur = np.sqrt(np.einsum("ij,ij->i", cur, cur)) + 1e-3
            n_bg = self._background_norm[win][ys, xs]
            ratio = n_cur / n_bg
            cos = np.einsum("ij,ij->i", cur, bg) / (n_cur * n_bg)
            shadow = (ratio < 1.0) & (ratio > SHADOW_RATIO_MIN) & (cos > np.cos(np.deg2rad(SHADOW_HUE_DEG)))
            moved[ys[shadow], xs[shadow]] = False
            if on_marking is not None:
                on = shadow & self.background_ball[win][ys, xs]
                on_marking[ys[on], xs[on]] = True
        return moved

    def _of_frame(self, small: np.ndarray) -> None:
        """What the searches of one frame share (its gate, field and still searches, and the
        centre), once per frame: the difference to the background, its noise, and the
        pixels of the ball's colour (:attr:`distinct_lut`)."""
        if self._diff_of is small:
            return
        d = cv2.absdiff(small, self.background)
        diff = np.maximum(np.maximum(d[..., 0], d[..., 1]), d[..., 2])
        noise = _median_u8(diff.ravel()[self._noise_at]) + 1.0
        self._diff, self._moved_over = diff, MOVED_OVER_NOISE * noise
        self._distinct = lut_lookup(self.distinct_lut, small)
        self._diff_of = small

    def _uncovered_share(self, small: np.ndarray, blob: np.ndarray, origin: tuple[int, int]) -> float:
        """Share of a moved blob that is what moved away uncovering what another frame shows there.

        ``blob``: (h, w) bool in a window of the small copy starting at ``origin`` (row,
        column). A pixel counts when the still background shows a foosman or the ball's
        colour there *and* this frame's pixel matches one of the background frames (within
        the moved threshold; this frame itself left out): a man or a resting ball gone from
        a place that the other frames show bare (a marking of the ball's colour, the field). A ball passing in
        front of a resting man, or over a marking of its own colour, matches none of them.
        """
        ys, xs = np.nonzero(blob)
        ys, xs = ys + origin[0], xs + origin[1]
        other = self._other_frames(small)
        if not other.any():
            return 0.0
        cur = small[ys, xs].astype(np.int16)
        d = np.abs(self._stack[:, ys, xs][other].astype(np.int16) - cur[None]).max(axis=2).min(axis=0)
        return float(((d <= self._moved_over) & self._behind[ys, xs]).sum()) / max(len(ys), 1)

    def _other_frames(self, small: np.ndarray) -> np.ndarray:
        """(len(frames),) bool: the background frames that are not this small copy itself (a
        frame of the background is no other frame), once per frame."""
        if self._others_of is not small:
            at = self._noise_at[:: max(1, len(self._noise_at) // 256)]
            flat = self._stack.reshape(len(self._stack), -1, 3)
            self._others = ~np.all(flat[:, at] == small.reshape(-1, 3)[at], axis=(1, 2))
            self._others_of = small
        return self._others

    def opacity(self, small: np.ndarray, uv_px: np.ndarray) -> float:
        """How opaque the ball at ``uv_px`` (2,) working px is in a small copy (about 1 for a
        solid ball; 1.0 while the ball's colour is not known).

        A ball hides what lies under it; smeared by its speed, it shows at each pixel of its
        path a mix of itself and the field (the share of the exposure it covered that pixel).
        Per pixel of its expected disc, where the still background is not of the ball's
        colour, the share is the projection of (pixel − background) on (ball − background);
        the ball's opacity is the 90th percentile of that share (its lit cap is at 1 or more
        when it is solid, its shaded side lower). The same light falls on the ball and on the
        field under it: where the bare field is darker than it typically is (a table's corners
        in less light, a wide lens's vignetting), the ball's colour is scaled down by that
        ratio; in more light a solid ball is brighter than its colour and opaque all the same.
        """
        if self.colour is None:
            return 1.0
        p, r, (x0, y0, x1, y1) = self._disc_box(uv_px)
        if x1 <= x0 or y1 <= y0:
            return 1.0
        win = (slice(y0, y1), slice(x0, x1))
        d2 = (np.arange(x0, x1) - p[0])[None, :] ** 2 + (np.arange(y0, y1) - p[1])[:, None] ** 2
        at = (d2 <= r * r) & self.inside[win] & ~self.background_ball[win]
        if at.sum() < 3:
            return 1.0  # over a marking of its own colour: nothing to tell
        bg = self.background[win][at].astype(float)
        bare = self._background_norm[win][at][~self.background_man[win][at]]
        light = min(1.0, float(np.median(bare)) / self._field_norm) if len(bare) else 1.0
        to_ball = light * self._ball_bgr[None] - bg
        share = ((small[win][at] - bg) * to_ball).sum(axis=1) / np.maximum((to_ball**2).sum(axis=1), 1.0)
        return float(np.percentile(share, 90))

    def centre(self, small: np.ndarray, uv_px: np.ndarray) -> np.ndarray:
        """The ball's centre (2,) working px, from a blob of its colour about ``uv_px`` (2,).

        Lit from above, a ball shows its own colour on its lit cap; its shaded side is
        darker and near the field's hue, so the colour test and the shadow test leave it
        out, and the blob's centre lies toward the light (by about half a radius). The
        whole ball differs from the still background, its shaded side too: the centre is
        the middle of what differs from the background within one ball radius of the
        cap's centre. One step, not a mean shift to convergence: a second step would
        follow whatever else moved beside the ball (the man who just hit it).
        """
        p, r, (x0, y0, x1, y1) = self._disc_box(uv_px)
        if x1 <= x0 or y1 <= y0:
            return np.asarray(uv_px, float)
        win = (slice(y0, y1), slice(x0, x1))
        self._of_frame(small)  # the frame's difference to the background, once per frame
        differs = (self._diff[win] > self._moved_over) & self.search[win]
        ys, xs = np.nonzero(differs)
        pts = np.column_stack([xs + x0, ys + y0]).astype(float)
        inside = np.sum((pts - p) ** 2, axis=1) <= r * r
        if not inside.any():
            return np.asarray(uv_px, float)
        return np.asarray(pts[inside].mean(axis=0) / self.f + self._origin)

    def _disc_box(self, uv_px: np.ndarray) -> tuple[np.ndarray, float, tuple[int, int, int, int]]:
        """The ball's expected disc about a pixel (2,) in the small copy: its centre (2,) and
        radius in working px, and the box (x0, y0, x1, y1) that holds it, clipped to the copy."""
        p = self._to_small(np.asarray(uv_px, float)[None])[0]
        r = self.radius_at(uv_px) * self.f
        reach = int(np.ceil(r)) + 1
        x0, y0 = max(0, int(p[0]) - reach), max(0, int(p[1]) - reach)
        x1, y1 = min(self.size[0], int(p[0]) + reach + 1), min(self.size[1], int(p[1]) + reach + 1)
        return p, r, (x0, y0, x1, y1)

    def radius_at(self, uv_px: np.ndarray) -> float:
        """The ball's expected radius (working px) at a pixel (2,): the small copy's table of
        :meth:`FieldScale.radius_px` (a lookup, not a lens inversion per call)."""
        p = self._to_small(np.asarray(uv_px, float)[None])[0].round().astype(int)
        ix, iy = min(max(int(p[0]), 0), self.size[0] - 1), min(max(int(p[1]), 0), self.size[1] - 1)
        return float(self.radius_small[iy, ix]) / self.f

    def _to_small(self, uv_px: np.ndarray) -> np.ndarray:
        return (np.asarray(uv_px, float) - self._origin) * self.f

    def small(self, image: np.ndarray) -> np.ndarray:
        """The small copy of the field the search runs on, of a working copy (H, W, 3)."""
        x0, y0, x1, y1 = self.box
        # a box average about every pixel sampled at the small grid: the area average of
        # INTER_AREA (no aliasing of a ball a few px across) at a fraction of its cost
        k = self._blur_px
        crop = image[y0:y1, x0:x1]
        return cv2.resize(_box_blur(crop, k) if k > 1 else crop, self.size, interpolation=cv2.INTER_LINEAR)

    def candidates(
        self,
        small: np.ndarray,
        moving: bool = True,
        near_uv: tuple[np.ndarray, float] | None = None,
        tracked: bool = False,
        blurred: bool = False,
        markings: bool = True,
        select: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None,
    ) -> list[BallCandidate]:
        """Ball-like blobs in a small copy (:meth:`small`); ``moving=False``: still ones too.

        Two shape scores (fill × size fit): ``score`` takes anything from the ball's lit cap
        to its whole disc for its size (:data:`SEEN_SHARE`), ``whole`` the whole disc only.
        ``near_uv``: (centre (2,) working px, radius px): only there, and two ball
        diameters about it (a blob reaching that far is no ball), at the cost of that window.
        ``tracked``: where the ball was just seen, less of it may show (:data:`TRACKED_AREA_MIN`);
        ``blurred``: within a track's gate, a ball blurred by its speed (:data:`TRACKED_MAX_ASPECT`).
        ``markings``: where the still background shows the ball's colour (a line, a spot), a
        pixel of it now darker with the same hue may be the ball over it (it looks as a
        shadow there) and completes a blob that truly moved (:data:`SEED_SHARE`).
        Only blobs of the ball's hue, not the light's, are candidates (:meth:`looks_like_ball`).
        ``select``: (centres (N, 2) working px, scores (N,), wholes (N,)) → (N,) bool, the blobs
        the caller may use (a superset of those it keeps): the others are left out before the
        costlier tests of a blob (what it uncovers, its colour, a hand, a resting man), which
        change nothing for the blobs they are not run on.
        """
        x0, y0, x1, y1 = 0, 0, self.size[0], self.size[1]
        if near_uv is not None:
            p = self._to_small(np.asarray(near_uv[0], float)[None])[0]
            reach = near_uv[1] * self.f + 4.0 * self._radius_max
            x0, y0 = max(0, int(p[0] - reach)), max(0, int(p[1] - reach))
            x1, y1 = min(self.size[0], int(p[0] + reach) + 2), min(self.size[1], int(p[1] + reach) + 2)
            if x1 <= x0 or y1 <= y0:
                return []
        win = (slice(y0, y1), slice(x0, x1))
        self._of_frame(small)
        ok = self._distinct[win] & self.search[win]
        seed = None
        if moving:
            shade = np.zeros_like(ok)
            seed = self._moved(small, win, where=ok, on_marking=shade if markings else None)
            ok = seed | shade
        else:
            # a still thing of the ball's colour that the still background shows too is a
            # marking (a spot, a line), not a ball that came to rest there
            ok &= ~self.background_ball[win]
        found = _blobs(ok)
        if found is None:
            return []
        box, n, lbl, stats, cents = found
        ok, seed = ok[box], None if seed is None else seed[box]
        bx0, by0 = x0 + box[1].start, y0 + box[0].start
        win = (slice(by0, by0 + ok.shape[0]), slice(bx0, bx0 + ok.shape[1]))
        area = stats[1:, cv2.CC_STAT_AREA].astype(float)
        if seed is not None:  # what truly moved, and what only looks as a shadow on a marking
            moved_n = np.bincount(lbl[seed], minlength=n)[1:].astype(float)
            shade_n = np.bincount(lbl[ok & ~seed], minlength=n)[1:].astype(float)
        w, h = stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT]
        c = cents[1:] + np.array([x0, y0], float)
        ij = np.minimum(np.maximum(c.round().astype(int), 0), self._last_px)
        area0 = np.pi * self.radius_small[ij[:, 1], ij[:, 0]] ** 2
        fill = area / (w * h)
        lo = TRACKED_AREA_MIN if tracked else AREA_RANGE[0]
        aspect = TRACKED_MAX_ASPECT if blurred else MAX_ASPECT
        keep = (area >= lo * area0) & (area <= AREA_RANGE[1] * area0)
        keep &= (fill >= MIN_FILL) & (np.maximum(w, h) <= aspect * np.maximum(1, np.minimum(w, h)))
        if seed is not None and markings:
            # a marking's pixels only complete a ball that moved: without them, it is one still
            keep &= (moved_n >= SEED_SHARE * (moved_n + shade_n)) & (area - shade_n >= lo * area0)
        # anything from the lit cap to the whole disc is the ball's size; beyond, blur or another thing
        over = np.log(np.maximum(area / area0, SEEN_SHARE[1]) / SEEN_SHARE[1])
        under = np.log(SEEN_SHARE[0] / np.minimum(area / area0, SEEN_SHARE[0]))
        size_fit = 1.0 - (over + under) / np.log(AREA_RANGE[1] / AREA_RANGE[0])
        whole_fit = 1.0 - np.abs(np.log(area / area0)) / np.log(AREA_RANGE[1] / AREA_RANGE[0])
        uv = c / self.f + self._origin
        if select is not None and keep.any():
            keep &= select(uv, fill * size_fit, fill * whole_fit)
        if moving and keep.any():
            # what moved away: a foosman, or the ball itself (resting in most background frames)
            behind = np.bincount(lbl[self._behind[win]], minlength=n)[1:]
            for j in np.flatnonzero(keep & (behind / area > GHOST_SHARE)):
                bx, by, bw, bh = stats[j + 1, :4]
                blob = lbl[by : by + bh, bx : bx + bw] == j + 1
                keep[j] = self._uncovered_share(small, blob, (by0 + by, bx0 + bx)) <= GHOST_SHARE
        kept = np.flatnonzero(keep)
        if not len(kept):
            return []
        # each kept blob's mean colour, summed on its own box (sums of integers: exact in any order)
        sub = small[win]
        bgr = np.empty((len(kept), 3))
        for m, blob_label in enumerate((kept + 1).tolist()):
            bx, by, bw, bh = stats[blob_label, :4]
            at = lbl[by : by + bh, bx : bx + bw] == blob_label
            bgr[m] = sub[by : by + bh, bx : bx + bw][at].sum(axis=0, dtype=np.float64)
        lab = bgr_to_lab((bgr / area[kept, None]).round().clip(0, 255).astype(np.uint8))
        out = [
            BallCandidate(uv[j], float(fill[j] * size_fit[j]), float(fill[j] * whole_fit[j]), lab[m])
            for m, j in enumerate(kept)
        ]
        return [
            c
            for c in out
            if self.looks_like_ball(c) and not self.held(small, c.uv_px) and not self.on_a_man(small, c.uv_px)
        ]

    def on_a_man(self, small: np.ndarray, uv_px: np.ndarray) -> bool:
        """Whether the blob of the ball's colour at ``uv_px`` (2,) working px is a piece of a resting
        foosman (his lit back, a printed number or stripe), in a small copy.

        A foosman is about a ball wide (invariant 8) and the men of a rod are several ball
        widths apart: a ball in front of a man covers his width, one behind him shows beside
        him. So where a man who rests (his colour in the still background and in this frame)
        shows on both sides of the blob along the rod, closer together than
        :data:`MAN_PIECE_GAP` of the ball's diameter, what lies between is narrower than the
        ball and inside that man's outline: a piece of him. Measured over the blob's middle
        (within half a radius of the line along the rod through its centre, where a ball is
        widest); the man's rim, a mix with the field in the small copy, counts one pixel wide.
        """
        p, r, (x0, y0, x1, y1) = self._disc_box(uv_px)
        disc = (slice(y0, y1), slice(x0, x1))
        if x1 <= x0 or y1 <= y0 or not len(self._rod_path) or not self.background_man[disc].any():
            return False  # no man rests where the blob is: it is no piece of one
        u = self._rod_direction(p)
        xs, ys = np.arange(x0, x1)[None, :] - p[0], np.arange(y0, y1)[:, None] - p[1]
        along, across = xs * u[0] + ys * u[1], ys * u[0] - xs * u[1]
        middle = (along**2 + across**2 <= r * r) & (np.abs(across) <= 0.5 * r) & self.search[disc]
        self._of_frame(small)
        blob = self._moved(small, disc, where=middle & self._distinct[disc])
        if not blob.any():
            return False
        n = int(np.ceil(2.0 * r))  # looked for within a diameter on each side
        wx0, wy0 = max(0, x0 - n), max(0, y0 - n)
        wx1, wy1 = min(self.size[0], x1 + n), min(self.size[1], y1 + n)
        win = (slice(wy0, wy1), slice(wx0, wx1))
        resting = lut_lookup(self._man_lut, small[win]) & self.background_man[win]
        resting = cv2.dilate(resting.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        by, bx = np.nonzero(blob)
        by, bx = by + (y0 - wy0), bx + (x0 - wx0)
        h, w = resting.shape
        steps = np.arange(1, n + 1, dtype=float)[:, None]
        gap = np.full(len(by), -1.0)
        for sign in (1.0, -1.0):  # the nearest resting man's pixel on each side along the rod
            qx = np.clip(np.rint(bx + sign * steps * u[0]).astype(int), 0, w - 1)
            qy = np.clip(np.rint(by + sign * steps * u[1]).astype(int), 0, h - 1)
            hits = resting[qy, qx]  # (steps, pixels)
            gap += np.where(hits.any(axis=0), hits.argmax(axis=0) + 1.0, np.inf)
        return bool(np.median(gap) < MAN_PIECE_GAP * 2.0 * r)

    def _rod_direction(self, p_small: np.ndarray) -> np.ndarray:
        """The unit direction (2,) of the nearest rod's image where it passes nearest to a point (2,)
        of the small copy (a wide lens bends the rods' images)."""
        d2 = ((self._rod_path - p_small) ** 2).sum(axis=2)  # (n_rods, 40)
        i, j = np.unravel_index(int(np.argmin(d2)), d2.shape)
        path = self._rod_path[i]
        d = path[min(j + 1, len(path) - 1)] - path[max(j - 1, 0)]
        return np.asarray(d / max(float(np.linalg.norm(d)), 1e-9))

    def held(self, small: np.ndarray, uv_px: np.ndarray) -> bool:
        """Whether a ball at ``uv_px`` (2,) working px is in a hand (out of play), in a small copy.

        What moves on a table in play is of the table's colours: the men (the teams'), the
        ball, and the shadows of both on the field; the rods are left out of the search. A
        hand or an arm over the field is of none of them: where a large share
        (:data:`HELD_SHARE`) of the ring about the ball (:data:`HELD_RING_RADII`) moves in
        another colour, a hand holds the ball or reaches for it (placing or retrieving it),
        and the ball is not in play.
        """
        p = self._to_small(np.asarray(uv_px, float)[None])[0]
        r = self.radius_at(uv_px) * self.f
        reach = int(np.ceil(HELD_RING_RADII[1] * r)) + 1
        x0, y0 = max(0, int(p[0]) - reach), max(0, int(p[1]) - reach)
        x1, y1 = min(self.size[0], int(p[0]) + reach + 1), min(self.size[1], int(p[1]) + reach + 1)
        if x1 <= x0 or y1 <= y0:
            return False
        win = (slice(y0, y1), slice(x0, x1))
        d = np.hypot((np.arange(x0, x1) - p[0])[None, :], (np.arange(y0, y1) - p[1])[:, None])
        ring = (d > HELD_RING_RADII[0] * r) & (d <= HELD_RING_RADII[1] * r) & self.search[win]
        if not ring.any():
            return False
        self._of_frame(small)
        other = lut_lookup(self.other_lut, small[win]) & ~self._distinct[win] & ring
        moved = self._moved(small, win, where=other)
        return bool(moved.sum() >= HELD_SHARE * ring.sum())


_QUARTERS = np.full((2, 2), 0.25, np.float32)


def _box_blur(image: np.ndarray, k: int) -> np.ndarray:
    """``cv2.blur(image, (k, k))`` of a uint8 image; for k = 2 the same pixels 2-3 × faster.

    OpenCV's 2 × 2 box average of uint8 is ⌊(s + 3) / 4⌋ of the sum s, which is
    round(s / 4 + 3/8) exactly (no halves to round): a 2 × 2 ``filter2D`` with the same
    anchor and border computes that, where OpenCV's even-sized box filter is slow.
    """
    if k != 2:
        return cv2.blur(image, (k, k))
    return cv2.filter2D(image, -1, _QUARTERS, anchor=(1, 1), delta=0.375, borderType=cv2.BORDER_REFLECT_101)


_CLOSE_2X2 = np.ones((2, 2), np.uint8)


def _blobs(
    mask: np.ndarray,
) -> tuple[tuple[slice, slice], int, np.ndarray, np.ndarray, np.ndarray] | None:
    """The blobs of a (h, w) bool mask closed by 2 × 2, found on the box about its pixels.

    Returns (box (rows, columns), n labels, labels (the box's shape, int32), stats (n, 5) in
    the box, centroids (n, 2) in the mask's px), or None when the mask is empty: the labels,
    sizes and centroids that ``cv2.morphologyEx`` and ``cv2.connectedComponentsWithStats``
    give on the whole mask, at the cost of the box (few pixels on a field are the ball's
    colour). The box has two pixels more on every side (the closing reaches one pixel out,
    and is zero one further) and starts on even rows and columns (OpenCV labels 2 × 2 blocks
    at a time: the blobs keep their numbers); each centroid is the whole mask's pixel sum
    over the area, divided as OpenCV divides it (the same floats).
    """
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    if w == 0 or h == 0:
        return None
    x0, y0 = max(x - 2, 0) & ~1, max(y - 2, 0) & ~1
    box = (slice(y0, min(y + h + 2, mask.shape[0])), slice(x0, min(x + w + 2, mask.shape[1])))
    closed = cv2.morphologyEx(mask[box].astype(np.uint8), cv2.MORPH_CLOSE, _CLOSE_2X2)
    n, lbl, stats, cents = label_components(closed)
    if n <= 1:
        return None
    area = np.maximum(stats[:, cv2.CC_STAT_AREA, None], 1).astype(float)  # (the background may be none)
    sums = np.rint(cents * area) + np.array([x0, y0], float) * area
    return box, n, lbl, stats, sums / area


def _median_u8(x: np.ndarray) -> float:
    """The median of uint8 values (N,) by their histogram (0 when empty): np.median sorts."""
    if len(x) == 0:
        return 0.0
    c = np.cumsum(np.bincount(x, minlength=256))
    n = int(c[-1])
    lo = int(np.searchsorted(c, (n + 1) // 2))  # the lower and upper middle values
    hi = int(np.searchsorted(c, n // 2 + 1))
    return 0.5 * (lo + hi)


# what BallTrack.update keeps of a search (SegmentBall.candidates' ``select``): supersets of
# its own tests, by a hair at the distances (the same test in numpy's vector arithmetic)
_MARGIN = 1.0 + 1e-9


def _within(at: np.ndarray, radius: float) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Blobs within ``radius`` working px of ``at`` (2,)."""
    return lambda uv, score, whole: np.asarray(np.hypot(*(uv - at).T) <= radius * _MARGIN)


def _whole_beyond(at: np.ndarray, reach: float) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Whole balls further than ``reach`` working px from ``at`` (2,)."""
    return lambda uv, score, whole: (whole >= ACQUIRE_SCORE) & (np.hypot(*(uv - at).T) * _MARGIN > reach)


def _acquiring(uv: np.ndarray, score: np.ndarray, whole: np.ndarray) -> np.ndarray:
    """Blobs that may start a track (a lit cap or a whole ball)."""
    return np.asarray((score >= ACQUIRE_SCORE) | (whole >= ACQUIRE_SCORE))


@dataclass
class BallTrack:
    """Temporal consistency: one ball, continued near its last position, started only by a good blob.

    A blob that shows a ball's lit cap but not its whole disc starts a track only on trial:
    it is reported once the next frame continues it (``confirmed``: that earlier centre,
    for the caller to fill in; the video is at hand offline), and dropped otherwise.
    """

    last_uv: np.ndarray | None = None
    age: int = 0
    segment: int = -1
    on_trial: bool = False
    confirmed: np.ndarray | None = None

    def update(self, finder: SegmentBall, image: np.ndarray, segment: int) -> np.ndarray | None:
        """The ball's centre (2,) in this frame (working px, distorted), or None."""
        if segment != self.segment:
            self.segment, self.last_uv, self.age, self.on_trial = segment, None, 0, False
        self.confirmed = None
        was_trial = self.on_trial
        small = finder.small(image)
        uv: np.ndarray | None = None
        best: BallCandidate | None = None
        if self.last_uv is not None and self.age <= KEEP_FRAMES:
            # the gate first (the whole field only when the ball is not there)
            last = self.last_uv
            r = finder.radius_at(last)
            gate = GATE_RADII * r * (1 + self.age)
            near = [
                c
                for c in finder.candidates(
                    small, near_uv=(last, gate), blurred=True, select=_within(last, gate)
                )
                if np.hypot(*(c.uv_px - last)) <= gate
            ]
            if near:
                best = max(near, key=lambda c: c.score)
                uv = best.uv_px
            elif not was_trial:  # a resting ball: of its colour, where it was
                still = [
                    c
                    for c in finder.candidates(
                        small, moving=False, near_uv=(last, r), tracked=True, select=_within(last, r)
                    )
                    if np.hypot(*(c.uv_px - last)) <= r
                ]
                if still:
                    uv = min(still, key=lambda c: float(np.hypot(*(c.uv_px - last)))).uv_px
            if was_trial and uv is not None:
                whole = best is not None and best.whole >= ACQUIRE_SCORE
                if np.hypot(*(uv - last)) < CONFIRM_MOVE_RADII * r and not whole:
                    uv = None  # a lit cap that stays put may be a glint: the ball is confirmed moving
                else:
                    self.confirmed = last
        trial = False
        weak = uv is not None and (best is None or best.whole < ACQUIRE_SCORE)
        if weak:
            # one ball: a whole one elsewhere is it, rather than a cap or a still speck here
            assert uv is not None
            here, reach = uv, GATE_RADII * finder.radius_at(uv)
            far = [
                c
                for c in finder.candidates(small, select=_whole_beyond(here, reach))
                if c.whole >= ACQUIRE_SCORE and np.hypot(*(c.uv_px - here)) > reach
            ]
            if far:
                uv = max(far, key=lambda c: c.whole).uv_px
                self.confirmed = None
        if uv is None:
            cands = finder.candidates(small, select=_acquiring)
            strong = [c for c in cands if c.whole >= ACQUIRE_SCORE]
            if strong:
                uv = max(strong, key=lambda c: c.whole).uv_px
            else:
                capped = [c for c in cands if c.score >= ACQUIRE_SCORE]
                if capped:
                    uv, trial = max(capped, key=lambda c: c.score).uv_px, True
        if uv is None:  # a start on trial that the frame did not continue is forgotten
            self.age += 1
            self.last_uv, self.on_trial = (None, False) if was_trial else (self.last_uv, False)
        else:
            self.last_uv, self.age, self.on_trial = uv, 0, trial
        if trial or uv is None:
            return None
        centre = finder.centre(small, uv)
        if finder.opacity(small, centre) < MIN_OPACITY:
            return None  # a streak: the ball is followed, its position not reported (MIN_OPACITY)
        return centre
