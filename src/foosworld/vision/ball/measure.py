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


@dataclass(frozen=True)
class BallMeasurement:
    """The ball seen in one image: full-frame centre (2,) px, area radius px, area / π r²."""

    uv_px: np.ndarray
    radius_px: float
    area_ratio: float
    partial: bool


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
    first_look_px: float | None = None,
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
    distractors_px : (M, 3) rows (u, v, r) of static ball-like blobs a scan must not acquire.
    first_look_px : when tracking, first look only within this half-size (px) of
        ``predicted_uv_px``: a whole ball there, clear of that window's border, is the
        answer, and the rest of the image is not looked at. The usual frame then costs a
        window of a few ball diameters, however far the ball *could* have gone (the
        image's size); a ball not found whole there (a kick, a rod over it) is looked
        for in the whole image.
    """
    blobs = _BlobPicker(radius_px, limits, scanning, predicted_uv_px, gate_px, distractors_px)
    if first_look_px is not None and predicted_uv_px is not None and not scanning:
        H, W = image_bgr.shape[:2]
        cu, cv_ = float(predicted_uv_px[0] - offset_px[0]), float(predicted_uv_px[1] - offset_px[1])
        x0, y0 = max(math.floor(cu - first_look_px), 0), max(math.floor(cv_ - first_look_px), 0)
        x1, y1 = min(math.ceil(cu + first_look_px) + 1, W), min(math.ceil(cv_ + first_look_px) + 1, H)
        if x1 > x0 and y1 > y0 and (x1 - x0 < W or y1 - y0 < H):
            near = blobs.best(colour.mask(image_bgr[y0:y1, x0:x1]), offset_px + (x0, y0), whole_only=True)
            if near is not None and not near.partial and near.area_ratio <= _MERGED_AREA_RATIO:
                return near
    mask = colour.mask(image_bgr)
    m = blobs.best(mask, offset_px)
    if m is None or m.partial or m.area_ratio > _MERGED_AREA_RATIO:
        # The ball may have merged with a thin same-coloured line (a white ball on a
        # white marking): an opening with a disc smaller than the ball but wider than a
        # line splits them. Only when needed, so the usual frame stays cheap.
        k = max(3, int(round(1.1 * radius_px)) | 1)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        sub, sub_off = mask, offset_px
        centre = m.uv_px if m is not None else (None if scanning else predicted_uv_px)
        if centre is not None:
            # Only around the candidate: an opening costs ~k² per pixel.
            H, W = mask.shape
            half = int(np.ceil(2.5 * radius_px)) + k
            cu, cv_ = (np.asarray(centre) - offset_px).astype(int)
            x0, y0 = max(cu - half, 0), max(cv_ - half, 0)
            x1, y1 = min(cu + half + 1, W), min(cv_ + half + 1, H)
            if x1 > x0 and y1 > y0:
                sub, sub_off = mask[y0:y1, x0:x1], offset_px + [x0, y0]
        opened = cv2.morphologyEx(sub, cv2.MORPH_OPEN, kernel)
        m2 = blobs.best(opened, sub_off)
        if m2 is not None and not m2.partial:
            if m is None or m.partial or abs(math.log(m2.area_ratio)) < abs(math.log(m.area_ratio)):
                return m2
    return m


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
            if scanning and self.distractors_px is not None and len(self.distractors_px)
            else []
        )
        blobs: list[tuple[float, int, int, int, int, int, float, float, float]] = []
        for lab, (x, y, w, h, area), (cu, cv_) in zip(labs, rows, centres, strict=True):
            if not a_lo <= area <= a_hi or max(w, h) > extent or area < 0.4 * w * h:
                continue
            cu, cv_ = cu + ou, cv_ + ov
            if any(math.hypot(cu - du, cv_ - dv) <= 0.6 * r for du, dv in distractors):
                continue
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
                uv = fit
            return BallMeasurement(uv, math.sqrt(g_area / math.pi), ar, partial)
        return None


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
    sub = np.isin(labels[y : y + h, x : x + w], labs).astype(np.uint8)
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
    c = np.asarray(c0, dtype=float).copy()
    inl = np.ones(len(pts), bool)
    for _ in range(iters):
        d = pts - c
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        res = dist - radius
        inl = (res > -max(0.15 * radius, 0.75)) & (res < max(0.5 * radius, 1.5))
        if inl.sum() < 5:
            break
        J = -d[inl] / dist[inl, None]
        step, *_ = np.linalg.lstsq(J, -res[inl], rcond=None)
        c += step
        if float(np.hypot(*step)) < 1e-3:
            break
    return c, inl


def _angular_span_deg(pts: np.ndarray, c: np.ndarray) -> float:
    """Largest angle (degrees) covered by points around c: 360 minus the biggest gap."""
    if len(pts) < 2:
        return 0.0
    a = np.sort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))
    gaps = np.diff(np.concatenate([a, a[:1] + 2 * np.pi]))
    return float(np.degrees(2 * np.pi - gaps.max()))
