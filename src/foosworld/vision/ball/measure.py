"""The ball in one image by its colour: an ROI or a whole frame (METHOD §5, "Ball, afterwards").

Threshold the image by the ball's :class:`~foosworld.vision.colour.ColourModel` and pick
the ball among the blobs: a whole ball gives the centroid of its blob (sub-pixel, from
image moments); a ball half hidden behind a foosman or a rod, or cut by the ROI's border,
still gives a centre, from a circle of the known radius fitted to its visible outline
(``partial``). A white ball crossing a white line merges with it; an opening with a disc
smaller than the ball but wider than a line splits them, and the centre can still be off
by 1–3 px, rarely more (measured in ``benchmarks/bench_ball.py``).

:func:`measure_ball` is what the tracker (:mod:`foosworld.vision.ball.tracker`) does in
every ROI; :func:`full_frame_search` is the same over a whole frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.geometry import fit_circle_kasa
from foosworld.vision.colour import ColourModel


@dataclass(frozen=True)
class BlobLimits:
    """Which blobs of a colour mask may be the ball, in units of the expected disc area π r²."""

    min_area_ratio: float = 0.15  # smaller blobs are noise
    full_area_ratio: float = 0.8  # below: the ball is partly hidden
    max_area_ratio: float = 2.0
    acquire_area_ratio: tuple[float, float] = (0.6, 1.6)  # a scan accepts only a whole ball


_MERGED_AREA_RATIO = 1.2
"""A whole blob larger than this × π r² may be the ball merged with a line of its colour."""

ON_ROD_OF_RADIUS = 0.5
"""A whole blob whose centre is this many ball radii from a rod's axis in the image is the rod."""

PIECE_ON_ROD_OF_RADIUS = 0.3
"""A partly seen ball fitted this near a rod's axis (in ball radii) is a piece of the rod.

A steel rod's highlight between two foosmen (or a man and a side wall), about a ball
diameter long, fits a circle of the ball's radius centred on the rod's axis: its two ends
lie on the circle and its long edges, well inside it, count as an occluder's. In a match
(seed 1) 110 of the 165 partly-seen estimates more than 0.05 d_w off the true ball were
fitted within 4 px (0.3 r) of a rod's axis, and 9 of the 265 right ones: the real ball
under a rod is mostly hidden whole by it.
"""


@dataclass(frozen=True)
class RodAxes:
    """The rods' axes in the image (polylines, px): no whole ball can be centred on one.

    The rods lie in the topology plane, ``d_h − r_b`` above the ball's centre (METHOD §3),
    so every rod is between the camera and the field: a ball whose image centre lies on a
    rod's image is cut through its middle by the rod and seen in two pieces, or not at all,
    never whole. A whole blob of the ball's colour there is a piece of the rod itself (a
    steel rod's highlight between a side wall and the first foosman, which a white ball's
    achromatic colour model takes in, and which the tracker would otherwise follow for as
    long as the rod stays).
    """

    # per rod: its bounding box (u0, v0, u1, v1) and its segments (u0, v0, u1, v1)
    rods: tuple[tuple[tuple[float, float, float, float], tuple[tuple[float, float, float, float], ...]], ...]

    @classmethod
    def from_polylines(cls, polylines: list[np.ndarray]) -> RodAxes:
        """From each rod's axis as points (n, 2) px along it."""
        rods = []
        for line in polylines:
            pts = np.asarray(line, float).reshape(-1, 2)
            if len(pts) < 2 or not np.all(np.isfinite(pts)):
                continue
            (u0, v0), (u1, v1) = pts.min(axis=0).tolist(), pts.max(axis=0).tolist()
            p = pts.tolist()
            segs = tuple((a[0], a[1], b[0], b[1]) for a, b in zip(p[:-1], p[1:], strict=True))
            rods.append(((u0, v0, u1, v1), segs))
        return cls(tuple(rods))

    def near(self, u: float, v: float, d: float) -> bool:
        """Is the pixel (u, v) within ``d`` px of a rod's axis?"""
        for (bu0, bv0, bu1, bv1), segs in self.rods:
            if u < bu0 - d or u > bu1 + d or v < bv0 - d or v > bv1 + d:
                continue
            for u0, v0, u1, v1 in segs:
                du, dv = u1 - u0, v1 - v0
                ll = du * du + dv * dv
                t = 0.0 if ll <= 0.0 else min(max(((u - u0) * du + (v - v0) * dv) / ll, 0.0), 1.0)
                if math.hypot(u - u0 - t * du, v - v0 - t * dv) <= d:
                    return True
        return False


@dataclass(frozen=True)
class BallMeasurement:
    """The ball seen in one image: full-frame centre (2,) px, area radius px, area / π r²."""

    uv_px: np.ndarray
    radius_px: float
    area_ratio: float
    partial: bool


OFF_FIELD_OF_RADIUS = 3.0
"""A blob centred this many ball radii beyond the field's outline is not the ball in play: it
would lie on a wall's top. Wider than the outline's error from a poor calibration (a table
length 4 % off moves an end wall by about a radius)."""


def measure_ball(
    image_bgr: np.ndarray,
    offset_px: np.ndarray,
    colour: ColourModel,
    radius_px: float,
    limits: BlobLimits,
    *,
    scanning: bool,
    predicted_uv_px: np.ndarray | None = None,
    gate_px: float = math.inf,
    distractors_px: np.ndarray | None = None,
    rods: RodAxes | None = None,
    field_px: np.ndarray | None = None,
    reacquiring: bool = False,
) -> BallMeasurement | None:
    """The ball in an image (h, w, 3) BGR whose pixel (0, 0) is ``offset_px`` in the frame, or None.

    Parameters
    ----------
    radius_px : the ball's expected image radius here.
    scanning : acquisition (the ball is lost): only a whole, thick, ball-sized blob away
        from ``distractors_px`` counts. Otherwise (tracking) the blob nearest
        ``predicted_uv_px`` with a plausible area wins, and pieces of one ball cut apart
        by a rod or a foosman are joined.
    gate_px : distance scale of the prediction (one radius plus one frame's motion at the
        top speed): a blob this far from the prediction costs as much as one of e× the
        expected area.
    distractors_px : (M, 3) rows (u, v, r) of static ball-like blobs (the centre spot): a scan
        never acquires one, nor does a tracker taking the ball up again after it was hidden
        (``reacquiring``); a tracker takes one only within a radius of the prediction (a ball
        rolling over it is followed across it, a ball hidden beside it is not replaced by it).
    rods : the rods' axes in the image: a whole blob centred on one is not the ball (:class:`RodAxes`).
    field_px : (N, 2) the field's outline in the image: a blob centred more than
        :data:`OFF_FIELD_OF_RADIUS` ball radii outside it is not the ball in play (a light floor
        beside the table for a white ball).

    An image much larger than the ball is looked at coarsely first: its colour mask on every
    k-th pixel (:func:`coarse_step`) says where anything of the ball's colour is, and only
    the regions around those places are measured at full resolution. A ball hidden in a
    big ROI (a rod over it) then costs a mask of 1/k² of its pixels, not a full one.
    """
    outline = None if field_px is None else np.asarray(field_px, np.float32).reshape(-1, 1, 2)
    blobs = _BlobPicker(
        radius_px, limits, scanning, predicted_uv_px, gate_px, distractors_px, rods, outline, reacquiring
    )
    k = coarse_step(image_bgr.shape, radius_px)
    if k == 1:
        return _measure_in(image_bgr, offset_px, colour, radius_px, blobs)
    regions = _coloured_regions(image_bgr, colour, radius_px, k)
    if regions is None:  # too much of the ball's colour to gain by regions
        return _measure_in(image_bgr, offset_px, colour, radius_px, blobs)
    best: tuple[float, BallMeasurement] | None = None
    for x0, y0, x1, y1 in regions:
        m = _measure_in(image_bgr[y0:y1, x0:x1], offset_px + (x0, y0), colour, radius_px, blobs)
        if m is None:
            continue
        cost = abs(math.log(max(m.area_ratio, 1e-3)))
        if not scanning and predicted_uv_px is not None:
            cost += math.hypot(*(m.uv_px - predicted_uv_px)) / gate_px
        if best is None or cost < best[0]:
            best = (cost, m)
    return None if best is None else best[1]


COARSE_MIN_RADIUS_PX = 3.5
"""The ball's radius at the coarse resolution: even a third of a ball is several coarse pixels."""

_MAX_COARSE_REGIONS = 6
_MAX_COARSE_AREA_FRACTION = 0.5


def coarse_step(shape_hw: tuple[int, ...], radius_px: float) -> int:
    """The decimation k of :func:`measure_ball`'s coarse look: 1 (none) for an image under 8 ball
    diameters, else the largest k ≤ 4 leaving the ball :data:`COARSE_MIN_RADIUS_PX` coarse px."""
    if min(shape_hw[0], shape_hw[1]) < 16 * radius_px:
        return 1
    return int(max(1, min(4, radius_px // COARSE_MIN_RADIUS_PX)))


def _coloured_regions(
    image_bgr: np.ndarray, colour: ColourModel, radius_px: float, k: int
) -> list[tuple[int, int, int, int]] | None:
    """Boxes (x0, y0, x1, y1) px around everything of the colour on every k-th pixel, or None.

    Each box is a coarse blob's box grown by a ball's extent (2.6 r, the picker's, plus k),
    so a piece of the ball anywhere in it brings the rest of its ball, and any blob in it is
    clear of the box's inner edges; overlapping boxes are merged. None: more than a few
    boxes, or boxes covering half the image (noise, a line of the ball's colour): the
    whole image is then cheaper or safer at full resolution.
    """
    H, W = image_bgr.shape[:2]
    coarse = colour.mask(image_bgr[::k, ::k])
    n, _, stats, _ = cv2.connectedComponentsWithStats(coarse, connectivity=8, ltype=cv2.CV_16U)
    if n - 1 > 4 * _MAX_COARSE_REGIONS:
        return None
    m = math.ceil(2.6 * radius_px) + 2 + k
    boxes = [
        [max(x * k - m, 0), max(y * k - m, 0), min((x + w) * k + m, W), min((y + h) * k + m, H)]
        for x, y, w, h, _ in stats[1:].tolist()
    ]
    merged: list[list[int]] = []
    while boxes:
        a = boxes.pop()
        grown = True
        while grown:
            grown = False
            for b in boxes:
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    a = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    boxes.remove(b)
                    grown = True
                    break
        merged.append(a)
    area = sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in merged)
    if len(merged) > _MAX_COARSE_REGIONS or area > _MAX_COARSE_AREA_FRACTION * H * W:
        return None
    return [(x0, y0, x1, y1) for x0, y0, x1, y1 in sorted(merged)]


def _measure_in(
    image_bgr: np.ndarray, offset_px: np.ndarray, colour: ColourModel, radius_px: float, blobs: _BlobPicker
) -> BallMeasurement | None:
    """:func:`measure_ball` at full resolution over all of ``image_bgr``."""
    mask = colour.mask(image_bgr)
    m = blobs.best(mask, offset_px)
    lim = blobs.limits
    could_be_whole = blobs.max_area >= max(lim.full_area_ratio, lim.min_area_ratio) * math.pi * radius_px**2
    if (m is None or m.partial or m.area_ratio > _MERGED_AREA_RATIO) and could_be_whole:
        # The ball may have merged with a thin same-coloured line (a white ball on a
        # white marking): an opening with a disc smaller than the ball but wider than a
        # line splits them. Only when needed, so the usual frame stays cheap; and only when
        # some blob is as big as a whole ball: an opening removes pixels and splits blobs,
        # so it cannot make a whole ball of smaller ones.
        k = max(3, int(round(1.1 * radius_px)) | 1)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        sub, sub_off = mask, offset_px
        # Around the prediction while tracking: the ball merged with a line is not a
        # candidate at all, and a fragment elsewhere (of a line, a rod) may be all there is
        tracked = None if blobs.scanning else blobs.predicted_uv_px
        centre = tracked if tracked is not None else (None if m is None else m.uv_px)
        if centre is not None:
            # Only around the candidate: an opening costs ~k² per pixel.
            H, W = mask.shape
            half = int(np.ceil(2.5 * radius_px)) + k
            cu, cv_ = (np.asarray(centre) - offset_px).astype(int)
            x0, y0 = max(cu - half, 0), max(cv_ - half, 0)
            x1, y1 = min(cu + half + 1, W), min(cv_ + half + 1, H)
            if x1 > x0 and y1 > y0:
                sub, sub_off = mask[y0:y1, x0:x1], offset_px + [x0, y0]
        opened = (
            cv2.morphologyEx(sub, cv2.MORPH_OPEN, kernel) if sub is not mask else _open_blobs(mask, kernel)
        )
        m2 = blobs.best(opened, sub_off)
        if m2 is not None and not m2.partial:
            if m is None or m.partial or abs(math.log(m2.area_ratio)) < abs(math.log(m.area_ratio)):
                return m2
    return m


def _open_blobs(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``cv2.morphologyEx(mask, MORPH_OPEN, kernel)``, computed only where it can leave anything.

    An opening keeps the discs (the kernel) that fit inside the mask: it is the union of
    the discs centred on the mask's erosion by the disc. An erosion by the largest square
    inside the disc is a superset of that erosion and costs a few separable passes; it
    drops every line thinner than the square, which is most of what a scan's mask holds
    (field markings, edges). Each of its blobs is then opened exactly in its bounding box
    grown by twice the disc, and the result kept within one disc of the box, where the
    window's opening equals the whole image's. A lost ball's scan over a whole 1080p frame
    then opens a few windows instead of 2 Mpx (51 ms a frame in one random world's
    still-ball alignment, a white ball on a grey field with white lines).
    """
    k = kernel.shape[0]
    c = k // 2
    h = c
    while h > 0 and not kernel[c - h : c + h + 1, c - h : c + h + 1].all():
        h -= 1
    core = cv2.erode(mask, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * h + 1, 2 * h + 1)))
    n, _, stats, _ = cv2.connectedComponentsWithStats(core, connectivity=8, ltype=cv2.CV_32S)
    H, W = mask.shape
    grow, keep = k + c + 2, c + 1
    boxes = [(int(x), int(y), int(x + w), int(y + hh)) for x, y, w, hh, _ in stats[1:].tolist()]
    windows = [
        (max(x0 - grow, 0), max(y0 - grow, 0), min(x1 + grow, W), min(y1 + grow, H))
        for x0, y0, x1, y1 in boxes
    ]
    if sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in windows) > 0.5 * H * W:
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)  # no gain: open it all
    out = np.zeros_like(mask)
    for (bx0, by0, bx1, by1), (x0, y0, x1, y1) in zip(boxes, windows, strict=True):
        part = cv2.morphologyEx(mask[y0:y1, x0:x1], cv2.MORPH_OPEN, kernel)
        u0, v0 = max(bx0 - keep, 0), max(by0 - keep, 0)
        u1, v1 = min(bx1 + keep, W), min(by1 + keep, H)
        np.bitwise_or(out[v0:v1, u0:u1], part[v0 - y0 : v1 - y0, u0 - x0 : u1 - x0], out=out[v0:v1, u0:u1])
    return out


def look_near(
    image_bgr: np.ndarray,
    offset_px: tuple[float, float],
    colour: ColourModel,
    radius_px: float,
    limits: BlobLimits,
    predicted_uv_px: tuple[float, float],
    half_px: float,
    *,
    gate_px: float = math.inf,
    rods: RodAxes | None = None,
    distractors_px: np.ndarray | None = None,
) -> BallMeasurement | None:
    """The tracker's first look: a whole ball within ``half_px`` of the prediction, or None.

    ``image_bgr`` (h, w, 3) is the ROI, whose pixel (0, 0) is ``offset_px`` in the frame;
    ``predicted_uv_px`` is in frame px. Only the window of ``half_px`` around the
    prediction is looked at: a whole ball there, clear of the window's border and not
    merged with a line (:func:`measure_ball`'s answer for it), is the answer, and the
    usual frame then costs a window of a few ball diameters, however far the ball *could*
    have gone (the ROI's size). None (a kick, a rod over the ball, no ball) leaves the
    ball to :func:`measure_ball` over the whole ROI.
    """
    H, W = image_bgr.shape[:2]
    ou, ov = offset_px
    cu, cv_ = predicted_uv_px[0] - ou, predicted_uv_px[1] - ov
    x0, y0 = max(math.floor(cu - half_px), 0), max(math.floor(cv_ - half_px), 0)
    x1, y1 = min(math.ceil(cu + half_px) + 1, W), min(math.ceil(cv_ + half_px) + 1, H)
    if not (x1 > x0 and y1 > y0 and (x1 - x0 < W or y1 - y0 < H)):
        return None  # the window is the whole image: nothing to gain
    window = colour.mask(image_bgr[y0:y1, x0:x1])
    n, _, stats, cents = cv2.connectedComponentsWithStats(window, connectivity=8, ltype=cv2.CV_16U)
    if n == 2:  # the usual frame: one blob, in plain floats
        alone = _whole_ball_alone(
            stats[1].tolist(), cents[1].tolist(), window.shape, (ou + x0, ov + y0), radius_px, limits
        )
        if alone is not None and rods is not None:
            if rods.near(float(alone.uv_px[0]), float(alone.uv_px[1]), ON_ROD_OF_RADIUS * radius_px):
                return None  # a piece of a rod: measure_ball, which skips it, looks at the whole ROI
        if alone is not None and distractors_px is not None and len(distractors_px):
            au, av = float(alone.uv_px[0]), float(alone.uv_px[1])
            if ruled_out_as_distractor(au, av, distractors_px[:, :2].tolist(), radius_px, predicted_uv_px):
                return None  # a static ball-like thing off the prediction: measure_ball decides
        return alone
    if n == 1:
        return None
    picker = _BlobPicker(radius_px, limits, False, np.array(predicted_uv_px), gate_px, distractors_px, rods)
    near = picker.best(window, np.array([ou + x0, ov + y0]), whole_only=True)
    return None if near is None or near.partial or near.area_ratio > _MERGED_AREA_RATIO else near


def _whole_ball_alone(
    stats: list[int],
    centre: list[float],
    shape_hw: tuple[int, ...],
    offset_px: tuple[float, float],
    radius_px: float,
    limits: BlobLimits,
) -> BallMeasurement | None:
    """A window's only blob (its ``stats`` row and centroid, window px) as a whole ball, or None.

    Accepts what :meth:`_BlobPicker.best` with ``whole_only`` accepts from a window holding
    one blob and :func:`measure_ball` then keeps: clear of the window's border, the area of
    a whole ball and at most :data:`_MERGED_AREA_RATIO` times it, compact. This is the usual
    frame, so it is plain floats: on a window of a few ball diameters numpy's per-call
    overhead costs more than the pixels.
    """
    x, y, w, h, area = stats
    H, W = shape_hw[:2]
    ar = area / (math.pi * radius_px * radius_px)
    lo = max(limits.full_area_ratio, limits.min_area_ratio)
    if (
        not lo <= ar <= min(_MERGED_AREA_RATIO, limits.max_area_ratio)
        or area < 3
        or max(w, h) > 2.0 * radius_px * 1.3 + 2  # a (slightly elongated) ball's bounding box
        or area < 0.4 * w * h
        or x == 0
        or y == 0
        or x + w == W
        or y + h == H
    ):
        return None
    uv = np.array([centre[0] + offset_px[0], centre[1] + offset_px[1]])
    return BallMeasurement(uv, math.sqrt(area / math.pi), ar, False)


def full_frame_search(image_bgr: np.ndarray, colour: ColourModel, radius_px: float) -> np.ndarray | None:
    """The ball by colour over a whole frame (no ROI): best whole-ball blob centre (2,) px or None.

    A reference for benchmarks and a fallback when a frame is at hand anyway (offline);
    the tracker's ROI scan does the same one tile at a time.
    """
    m = measure_ball(image_bgr, np.zeros(2), colour, radius_px, BlobLimits(), scanning=True)
    return None if m is None else m.uv_px


@dataclass(slots=True)
class _BlobPicker:
    """The ball among a mask's blobs, for one expected radius and one prediction."""

    radius_px: float
    limits: BlobLimits
    scanning: bool
    predicted_uv_px: np.ndarray | None
    gate_px: float
    distractors_px: np.ndarray | None
    rods: RodAxes | None = None  # a whole blob centred on a rod's axis is the rod (RodAxes)
    field: np.ndarray | None = None  # (N, 1, 2) float32 outline: see OFF_FIELD_OF_RADIUS
    # a blob at a distractor is never the ball found (a scan) or found again (``reacquiring``),
    # and while tracking only where the ball was predicted (a ball rolling over the centre spot)
    reacquiring: bool = False
    max_area: float = 0.0  # the largest blob's area (px) in the last mask looked at

    def best(
        self, mask: np.ndarray, offset_px: np.ndarray, whole_only: bool = False
    ) -> BallMeasurement | None:
        """Pick the ball among the mask's blobs (mask px) → full-frame measurement, or None.

        ``whole_only``: None rather than fit a partly seen ball (a first look, which
        leaves such a ball to the whole ROI).
        """
        # Per blob in plain Python floats: a mask holds a handful of candidates once the
        # area bounds have dropped the noise, and numpy's per-call cost on arrays of a few
        # elements is what an ROI would otherwise spend most of its time on.
        c = self.limits
        r = self.radius_px
        scanning = self.scanning
        a_exp = math.pi * r * r
        H, W = mask.shape
        # 16-bit labels are quicker to write; they suffice while ⌈H/2⌉·⌈W/2⌉ (the most
        # 8-connected blobs an image can hold) fits, as in any ROI.
        ltype = cv2.CV_16U if ((H + 1) // 2) * ((W + 1) // 2) < 2**16 else cv2.CV_32S
        n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8, ltype=ltype)
        self.max_area = float(stats[1:, cv2.CC_STAT_AREA].max()) if n > 1 else 0.0
        if n <= 1:
            return None
        a_lo, a_hi = max(3.0, 0.03 * a_exp), c.max_area_ratio * a_exp  # pieces of a ball split by a rod count
        if scanning:
            lo, hi = c.acquire_area_ratio
            a_lo, a_hi = lo * a_exp, min(hi * a_exp, a_hi)
        if n > 17:  # noise: drop the specks before the loop
            areas = stats[:, cv2.CC_STAT_AREA]
            keep = np.flatnonzero((areas >= a_lo) & (areas <= a_hi))
            keep = keep[keep > 0]
            labs, rows, centres = keep.tolist(), stats[keep].tolist(), cents[keep].tolist()
        else:
            labs, rows, centres = list(range(1, n)), stats[1:].tolist(), cents[1:].tolist()
        extent = 2.0 * r * 1.3 + 2  # a (slightly elongated) ball's bounding box side
        ou, ov = float(offset_px[0]), float(offset_px[1])
        ref = None if scanning or self.predicted_uv_px is None else self.predicted_uv_px
        ru, rv = (0.0, 0.0) if ref is None else (float(ref[0]), float(ref[1]))
        distractors = (
            self.distractors_px[:, :2].tolist()
            if self.distractors_px is not None and len(self.distractors_px)
            else []
        )
        blobs: list[tuple[float, int, int, int, int, int, float, float, float]] = []
        for lab, (x, y, w, h, area), (cu, cv_) in zip(labs, rows, centres, strict=True):
            if not a_lo <= area <= a_hi or max(w, h) > extent or area < 0.4 * w * h:
                continue
            cu, cv_ = cu + ou, cv_ + ov
            if distractors and ruled_out_as_distractor(
                cu, cv_, distractors, r, None if scanning or self.reacquiring else ref
            ):
                continue  # a static ball-like thing, not where the tracked ball was to be
            if (
                self.field is not None
                and cv2.pointPolygonTest(self.field, (cu, cv_), True) < -OFF_FIELD_OF_RADIUS * r
            ):
                continue  # off the field: not the ball in play
            cost = abs(math.log(max(area / a_exp, 1e-3)))
            if ref is not None:
                cost += math.hypot(cu - ru, cv_ - rv) / self.gate_px
            blobs.append((cost, lab, x, y, x + w, y + h, float(area), cu, cv_))
        by_cost = sorted(blobs, key=lambda b: b[0])
        for seed in by_cost[:3]:
            _, lab, gx0, gy0, gx1, gy1, g_area, cu, cv_ = seed
            group = [lab]
            if not scanning:
                # Join the other pieces that fit in one ball's bounding box with the seed.
                for b in blobs:
                    if b is seed:
                        continue
                    bx0, by0, bx1, by1 = min(gx0, b[2]), min(gy0, b[3]), max(gx1, b[4]), max(gy1, b[5])
                    if max(bx1 - bx0, by1 - by0) <= extent:
                        group.append(b[1])
                        gx0, gy0, gx1, gy1, g_area = bx0, by0, bx1, by1, g_area + b[6]
            ar = g_area / a_exp
            if not c.min_area_ratio <= ar <= c.max_area_ratio:
                continue
            touches = gx0 == 0 or gy0 == 0 or gx1 == W or gy1 == H
            partial = ar < c.full_area_ratio or touches or len(group) > 1
            if not partial and self.rods is not None and self.rods.near(cu, cv_, ON_ROD_OF_RADIUS * r):
                continue  # whole, on a rod's axis: a piece of the rod (RodAxes)
            if scanning:
                if partial or not _thick_enough(labels[gy0:gy1, gx0:gx1] == lab, r):
                    continue
                uv = np.array([cu, cv_])
            elif not partial:
                uv = np.array([cu, cv_])
            elif whole_only:
                return None
            else:
                box = (gx0, gy0, gx1 - gx0, gy1 - gy0)
                fit = _partial_centre(labels, group, box, offset_px, (H, W), r)
                if fit is None:
                    continue
                if self.rods is not None and self.rods.near(
                    float(fit[0]), float(fit[1]), PIECE_ON_ROD_OF_RADIUS * r
                ):
                    continue  # a piece of a rod (PIECE_ON_ROD_OF_RADIUS)
                uv = fit
            return BallMeasurement(uv, math.sqrt(g_area / math.pi), ar, partial)
        return None


def ruled_out_as_distractor(
    u: float,
    v: float,
    distractors_uv: list[list[float]],
    radius_px: float,
    predicted_uv_px: np.ndarray | tuple[float, float] | None,
) -> bool:
    """Is a blob centred at ``(u, v)`` one of the static ball-like things (within 0.6 radii of
    one), and not where the tracked ball was predicted (within a radius of
    ``predicted_uv_px``; None: nowhere, as for a scan or a ball taken up again)?"""
    if not any(math.hypot(u - du, v - dv) <= 0.6 * radius_px for du, dv in distractors_uv):
        return False
    if predicted_uv_px is None:
        return True
    return math.hypot(u - float(predicted_uv_px[0]), v - float(predicted_uv_px[1])) > radius_px


def _thick_enough(blob: np.ndarray, radius_px: float) -> bool:
    """A whole ball has an inscribed circle of ~r; a line of its colour does not."""
    dist = cv2.distanceTransform(np.pad(blob.astype(np.uint8), 1), cv2.DIST_L2, 3)
    return float(dist.max()) >= 0.65 * radius_px


def _partial_centre(
    labels: np.ndarray,
    labs: list[int],
    box: tuple[int, int, int, int],
    offset_px: np.ndarray,
    shape_hw: tuple[int, int],
    radius_px: float,
) -> np.ndarray | None:
    """Centre of a partly hidden (or ROI-clipped) ball from its visible outline.

    The outline's pixels on the ROI border are not the ball's edge and are dropped;
    the others are fitted by a circle of the known radius, ignoring points well inside
    it (the edge of the occluder). Contour pixels lie half a pixel inside the true
    edge, hence ``r − 0.5``.
    """
    x, y, w, h = box
    box_labels = labels[y : y + h, x : x + w]
    sub = (box_labels == labs[0] if len(labs) == 1 else np.isin(box_labels, labs)).astype(np.uint8)
    cs, _ = cv2.findContours(np.pad(sub, 1), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    pts = np.vstack([cn.reshape(-1, 2) for cn in cs]).astype(float) + [x - 1, y - 1]
    H, W = shape_hw
    on_border = (pts[:, 0] <= 0) | (pts[:, 1] <= 0) | (pts[:, 0] >= W - 1) | (pts[:, 1] >= H - 1)
    pts = pts[~on_border]
    if len(pts) < 6:
        return None
    r_eff = max(radius_px - 0.5, 1.0)
    c0, _, _ = fit_circle_kasa(pts)
    mom = cv2.moments(sub, binaryImage=True)
    cm = np.array([mom["m10"] / mom["m00"] + x, mom["m01"] / mom["m00"] + y])
    if not np.all(np.isfinite(c0)) or np.hypot(*(c0 - cm)) > 1.5 * radius_px:
        c0 = cm
    best = None
    for start in (c0, cm):
        c, inl = _fit_circle_known_radius(pts, r_eff, start)
        n_in = int(inl.sum())
        if best is None or n_in > best[1]:
            best = (c, n_in, inl)
    if best is None:
        return None
    c, n_in, inl = best
    if n_in < 5 or _angular_span_deg(pts[inl], c) < 90.0:
        return None
    return c + offset_px


def _fit_circle_known_radius(
    pts: np.ndarray, radius: float, c0: np.ndarray, iters: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """Centre (2,) of a circle of known radius through the *outer* points of (N, 2).

    Points well inside the circle are the edge of whatever hides part of the ball (a
    foosman, a rod), not the ball's outline: they get zero weight, re-decided on every
    Gauss–Newton iteration. Returns (centre, inlier mask (N,)).
    """
    px, py = pts[:, 0], pts[:, 1]
    cx, cy = (float(v) for v in c0)
    lo, hi = -max(0.15 * radius, 0.75), max(0.5 * radius, 1.5)
    inl = np.ones(len(pts), bool)
    for _ in range(iters):
        dx, dy = px - cx, py - cy
        dist = np.maximum(np.sqrt(dx * dx + dy * dy), 1e-9)
        res = dist - radius
        inl = (res > lo) & (res < hi)
        if np.count_nonzero(inl) < 5:
            break
        # Gauss-Newton step: the 2x2 normal equations of J = -(unit vectors to the points),
        # solved in closed form (what lstsq returns for this full-rank J, at a tenth of its cost)
        d_in = dist[inl]
        ux, uy, r_in = dx[inl] / d_in, dy[inl] / d_in, res[inl]
        a, b, d = float(ux @ ux), float(ux @ uy), float(uy @ uy)
        gx, gy = float(ux @ r_in), float(uy @ r_in)
        det = a * d - b * b
        if not det > 1e-12 * max(a * d, 1e-300):  # the points on one line through c: no 2-D step
            break
        sx, sy = (d * gx - b * gy) / det, (a * gy - b * gx) / det
        cx, cy = cx + sx, cy + sy
        if math.hypot(sx, sy) < 1e-3:
            break
    return np.array([cx, cy]), inl


def _angular_span_deg(pts: np.ndarray, c: np.ndarray) -> float:
    """Largest angle (degrees) covered by points around c: 360 minus the biggest gap."""
    if len(pts) < 2:
        return 0.0
    a = np.sort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))
    gaps = np.diff(np.concatenate([a, a[:1] + 2 * np.pi]))
    return float(np.degrees(2 * np.pi - gaps.max()))
