"""The ball in the image: first identification by shape, then tracking by colour (METHOD §5).

**First time: shape** (:func:`identify_ball`). The ball's colour is not known yet, but
invariant 8 (METHOD §2) says it is a *uniformly coloured disc*, distinct from field and
teams, about as wide as a foosman. So: reduce the palette of (a downscaled copy of) the
field with k-means, find edges between palette colours (Canny), keep closed round
contours and uniform round palette regions, and drop every candidate that is outside the
field, too small or too large for the expected radius, a known circular marking (centre
spot, centre circle), a ring (its inside has the field's colour, or is not uniform) or a
team colour. The survivor is refined at full resolution and its HSV colour is learned.

**Afterwards: colour + position** (:class:`BallTracker`). Each step looks only at a
region of interest (ROI) around the predicted pixel position, thresholds it by the ball's
colour and takes the centroid of the best blob (sub-pixel, from image moments). A ball
half hidden behind a foosman or a rod still gives a centre, from a circle of the known
radius fitted to the visible outline (flagged ``partial``). A ball not seen is held at
its last position for a few frames (``occluded``), then searched for by cycling the ROI
over tiles covering the field (``lost``) until seen again (``found``).

Known limitations (measured on synthetic frames and the MuJoCo sim, see the report in
``benchmarks/bench_ball.py``): a *white* ball is the hard case. Its shaded side has the
palette colour of grey rods, so when it touches a rod in the image its region is not
round (identification may fail with a clear error); when it crosses a white line the
blob merges and the centre can be off by 1–3 px, rarely more; light-grey rods hide it
entirely (occluded) while it passes under them. Chromatic balls (orange, yellow) do not
have these problems.

Pixels: OpenCV's convention, centres of pixels at integer ``(u, v)``, full-frame
coordinates unless a name says otherwise (``_roi``). Colours: OpenCV 8-bit HSV, hue in
[0, 180) (wraps at 180), saturation and value in [0, 255].
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import cv2
import numpy as np

from foosworld.errors import CalibrationError
from foosworld.interfaces import Frame, FrameError, FrameSource
from foosworld.vision.colour import ColourModel

log = logging.getLogger(__name__)


class BallIdentificationError(CalibrationError):
    """The ball could not be identified by shape; the message says what was seen.

    ``candidates`` holds every round object considered, with why it was dropped.
    """

    def __init__(self, message: str, candidates: tuple = ()) -> None:
        super().__init__(message)
        self.candidates = tuple(candidates)


# ---------------------------------------------------------------------------------------
# Small geometry helpers
# ---------------------------------------------------------------------------------------


def _fit_circle_kasa(pts: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Algebraic least-squares circle through points (N, 2) → (centre (2,), radius, rms)."""
    p = np.asarray(pts, dtype=float)
    m = p.mean(axis=0)
    q = p - m
    A = np.column_stack([q, np.ones(len(q))])
    b = np.sum(q * q, axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:2] / 2.0
    r = float(np.sqrt(max(sol[2] + c @ c, 1e-12)))
    rms = float(np.sqrt(np.mean((np.linalg.norm(q - c, axis=1) - r) ** 2)))
    return c + m, r, rms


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


def _polygon_mask(shape_hw: tuple[int, int], polygon_px: np.ndarray, offset_px=(0.0, 0.0), scale=1.0):
    m = np.zeros(shape_hw, np.uint8)
    pts = np.round((np.asarray(polygon_px, float) - offset_px) * scale).astype(np.int32)
    cv2.fillPoly(m, [pts], 255)
    return m


# ---------------------------------------------------------------------------------------
# First identification by shape (METHOD §5, "Ball, first time")
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CircularMarking:
    """A circular field marking seen in the image: centre (u, v) px and radius px."""

    uv_px: tuple[float, float]
    radius_px: float
    name: str = "marking"


@dataclass(frozen=True)
class BallCandidate:
    """One round object considered by :func:`identify_ball`, full-frame px."""

    uv_px: np.ndarray  # (2,)
    radius_px: float
    score: float  # in [0, 1], 0 when rejected
    source: str  # "edge" (closed Canny contour) or "region" (uniform palette region)
    rejected: str = ""  # why it was dropped ("" if kept)
    scores: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class BallIdentification:
    """The ball found by shape: where, how big, what colour (METHOD §5).

    ``uv_px`` (2,) sub-pixel full-frame centre; ``radius_px`` from the blob area;
    ``confidence`` in [0, 1] (the winner's shape/colour score times its margin over the
    runner-up); ``distractors_px`` (M, 3) rows (u, v, radius) of other ball-coloured,
    ball-sized blobs in the field (e.g. a white centre spot for a white ball), which the
    tracker will not acquire when it searches.
    """

    uv_px: np.ndarray
    radius_px: float
    colour: ColourModel
    confidence: float
    candidates: tuple[BallCandidate, ...]
    distractors_px: np.ndarray


def centre_markings_px(
    camera, ratios, *, spot_radius_dw: float = 0.012, circle_radius_dw: float | None = None
) -> list[CircularMarking]:
    """Centre spot (and circle, if its radius is known) projected on the field (METHOD §3).

    The centre spot is always at ``(0.5 d_l, 0.5 d_w)`` on the field plane ``Z = d_h``.
    Radius in px: mean distance of the projected outline from the projected centre.
    """
    c = np.array([0.5 * ratios.d_l, 0.5, ratios.d_h])
    out = []
    for name, r in (("centre spot", spot_radius_dw), ("centre circle", circle_radius_dw)):
        if r is None:
            continue
        a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.column_stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a), np.full(24, c[2])])
        uv_c = camera.project(c[None])[0]
        r_px = float(np.mean(np.linalg.norm(camera.project(ring) - uv_c, axis=1)))
        out.append(CircularMarking((float(uv_c[0]), float(uv_c[1])), r_px, name))
    return out


def _kmeans_palette(lab: np.ndarray, k: int, rng: np.random.Generator, n_samples: int = 6000):
    """Palette (k, 3) float32 and labels (h, w) int32 of a Lab image (h, w, 3) uint8.

    k-means++ seeding with the injected ``rng`` on a pixel sample, then OpenCV's Lloyd
    iterations from those labels (``KMEANS_USE_INITIAL_LABELS``), so it is deterministic.
    """
    flat = lab.reshape(-1, 3).astype(np.float32)
    n = len(flat)
    sample = flat[rng.choice(n, size=min(n_samples, n), replace=False)]
    centres = [sample[rng.integers(len(sample))]]
    d2 = np.sum((sample - centres[0]) ** 2, axis=1)
    for _ in range(1, k):
        if d2.sum() <= 0:
            centres.append(sample[rng.integers(len(sample))])
        else:
            centres.append(sample[rng.choice(len(sample), p=d2 / d2.sum())])
        d2 = np.minimum(d2, np.sum((sample - centres[-1]) ** 2, axis=1))
    C = np.asarray(centres, np.float32)
    init = np.argmin(((sample[:, None, :] - C[None]) ** 2).sum(-1), axis=1).astype(np.int32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    _, _, C_fit = cv2.kmeans(sample, k, init.reshape(-1, 1), crit, 1, cv2.KMEANS_USE_INITIAL_LABELS)
    C = np.asarray(C_fit, np.float32)
    # Assign every pixel to its nearest palette colour.
    d = (flat @ (-2.0 * C.T)) + np.sum(C * C, axis=1)[None]
    labels = np.argmin(d, axis=1).astype(np.int32).reshape(lab.shape[:2])
    return C, labels


def identify_ball(
    image_bgr: np.ndarray,
    field_polygon_px: np.ndarray,
    expected_radius_px: float | Callable[[np.ndarray], float],
    *,
    markings: Sequence[CircularMarking] = (),
    exclude_colours: Sequence[ColourModel] = (),
    radius_range: tuple[float, float] = (0.6, 1.6),
    n_colours: int = 8,
    work_radius_px: float = 7.0,
    ambiguity_ratio: float = 0.85,
    rng: np.random.Generator | int = 0,
) -> BallIdentification:
    """Find the ball by shape and learn its colour (METHOD §5, "Ball, first time").

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8, a full frame with the ball visible on the field.
    field_polygon_px : (N, 2) px, the field's outline (e.g. ``world.field_corners_px()``
        or the hull of the foosmen); candidates whose centre lies outside are dropped.
    expected_radius_px : the ball's expected image radius (invariant 8: ball diameter
        ≈ a foosman's width, so e.g. half the foosmen's mean blob width); or a function
        of the pixel (2,) giving it there: in an oblique view the ball near the camera
        images much bigger than at the far end, and a marking of the ball's size at
        the centre is smaller than the ball would be at the near end.
    markings : known circular markings (:func:`centre_markings_px`); a candidate at a
        marking's centre with the marking's radius is dropped.
    exclude_colours : colour masks (team colours) the ball cannot have (invariant 8).
    radius_range : accepted radius / expected radius.
    n_colours : k-means palette size.
    work_radius_px : the frame is downscaled so the ball is about this big for the shape
        search (never upscaled); the result is refined at full resolution.
    ambiguity_ratio : a second, distinct candidate scoring at least this fraction of the
        best one makes the result ambiguous (error, not a guess).
    rng : seed or generator for the k-means sample.

    Returns
    -------
    BallIdentification

    Raises
    ------
    BallIdentificationError
        When no candidate survives, or several equally good ones do; the message lists
        what was seen and why candidates were dropped.
    """
    rng = np.random.default_rng(rng)
    img = np.asarray(image_bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.size == 0:
        raise ValueError(f"expected a BGR image (h, w, 3), got shape {img.shape}")
    H, W = img.shape[:2]
    poly = np.asarray(field_polygon_px, dtype=float).reshape(-1, 2)
    q_range = radius_range  # accepted radius / the expected radius where the candidate is
    if callable(expected_radius_px):
        radius_at = expected_radius_px
        at_corners = [r for r in (float(radius_at(c)) for c in poly) if r > 0] or [float("nan")]
        # the search covers the field's whole range of sizes; the verification is local
        r_exp = float(np.sqrt(min(at_corners) * max(at_corners)))
        radius_range = (radius_range[0] * min(at_corners) / r_exp, radius_range[1] * max(at_corners) / r_exp)
    else:
        r_exp = float(expected_radius_px)

        def radius_at(_uv: np.ndarray) -> float:
            return r_exp

    if not r_exp > 0:
        raise ValueError(f"expected_radius_px must be positive, got {r_exp}")
    pad = int(np.ceil(2 * r_exp)) + 2
    x0 = int(max(0, np.floor(poly[:, 0].min()) - pad))
    y0 = int(max(0, np.floor(poly[:, 1].min()) - pad))
    x1 = int(min(W, np.ceil(poly[:, 0].max()) + pad + 1))
    y1 = int(min(H, np.ceil(poly[:, 1].max()) + pad + 1))
    if x1 - x0 < 8 or y1 - y0 < 8:
        raise BallIdentificationError(
            f"the field polygon {poly.min(0).round(1)}..{poly.max(0).round(1)} px lies outside "
            f"the {W}×{H} image: is the camera looking at the table?"
        )
    crop = img[y0:y1, x0:x1]
    s = min(1.0, work_radius_px / r_exp)
    small = crop if s == 1.0 else cv2.resize(crop, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    hs, ws = small.shape[:2]
    s_x, s_y = ws / crop.shape[1], hs / crop.shape[0]  # exact per-axis scale after rounding

    def to_full(uv_small: np.ndarray) -> np.ndarray:
        # Pixel centres: small pixel i covers full-res [i/s − 0.5 …]; centre at (i + 0.5)/s − 0.5.
        return (np.asarray(uv_small, float) + 0.5) / np.array([s_x, s_y]) - 0.5 + [x0, y0]

    field_small = _polygon_mask((hs, ws), (poly - [x0, y0] + 0.5) * [s_x, s_y] - 0.5, scale=1.0)

    # -- palette reduction and edges -------------------------------------------------
    lab = cv2.cvtColor(small, cv2.COLOR_BGR2Lab)
    in_field = field_small > 0
    palette, labels = _kmeans_palette(lab[in_field].reshape(-1, 1, 3), n_colours, rng)
    d_all = (lab.reshape(-1, 3).astype(np.float32) @ (-2.0 * palette.T)) + np.sum(palette**2, 1)[None]
    labels = np.argmin(d_all, axis=1).astype(np.int32).reshape(hs, ws)
    counts = np.bincount(labels[in_field], minlength=n_colours)
    field_label = int(np.argmax(counts))
    quant = palette[labels].clip(0, 255).astype(np.uint8)
    edges = cv2.Canny(quant, 20, 40, L2gradient=True)
    edges[cv2.dilate(field_small, np.ones((3, 3), np.uint8)) == 0] = 0

    r_work = r_exp * s
    lo_r, hi_r = radius_range[0] * r_work, radius_range[1] * r_work
    raw: list[tuple[np.ndarray, float, str, float, float, float]] = []  # uv, r, src, fill, rms/r, aspect

    def consider(contour: np.ndarray, source: str) -> None:
        pts = contour.reshape(-1, 2).astype(float)
        if len(pts) < 8:
            return
        (cu, cv_), r_enc = cv2.minEnclosingCircle(contour)
        if not (0.7 * lo_r <= r_enc <= 1.3 * hi_r + 1.0):
            return
        area = cv2.contourArea(contour)
        fill = area / (np.pi * r_enc**2 + 1e-9)
        c, r_fit, rms = _fit_circle_kasa(pts)
        (_, _), (ea, eb), _ = cv2.fitEllipse(contour)
        aspect = max(ea, eb) / max(min(ea, eb), 1e-6)
        raw.append((c, r_fit + 0.5, source, fill, rms / max(r_fit, 1e-6), aspect))

    contours, hier = cv2.findContours(edges, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hier is not None:
        for cnt, hrow in zip(contours, hier[0], strict=True):
            if hrow[3] == -1:  # outer boundary of an edge blob
                consider(cnt, "edge")
    # Uniform palette regions: a ball split from its surroundings by colour, even if its
    # outline touches something else and the edge contour merges with it.
    # Each palette colour's mask is opened with a disc smaller than the ball and wider
    # than a line, so a ball touching a line of its own colour (white on white) stays round.
    min_area = 0.3 * np.pi * lo_r**2
    # (A bigger disc would also cut a ball free from a touching rod, but opening rounds
    # off everything it keeps: rod pieces between foosmen start to look like balls.)
    k_open = max(3, int(round(1.6 * lo_r)) | 1)
    discs = [cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k_open, k_open))]
    # Shading splits one ball colour over neighbouring palette colours: also try the
    # union of each pair of palette colours with the same chromaticity.
    groups = [[k] for k in range(n_colours) if k != field_label]
    ab = palette[:, 1:] - 128.0
    chroma = np.hypot(ab[:, 0], ab[:, 1])
    ang = np.arctan2(ab[:, 1], ab[:, 0])
    for i in range(n_colours):
        for j in range(i + 1, n_colours):
            if field_label in (i, j):
                continue
            both_grey = chroma[i] < 12.0 and chroma[j] < 12.0
            d_ang = abs((ang[i] - ang[j] + np.pi) % (2 * np.pi) - np.pi)
            if both_grey or (min(chroma[i], chroma[j]) >= 12.0 and d_ang < np.radians(25.0)):
                groups.append([i, j])
    for grp in groups:
        sel = (np.isin(labels, grp) & in_field).astype(np.uint8)
        # Fill holes first (a specular highlight is another palette colour inside the ball).
        outer, _ = cv2.findContours(sel, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(sel, outer, -1, 1, -1)
        for disc in discs:
            mk = cv2.morphologyEx(sel, cv2.MORPH_OPEN, disc)
            n, lab_k, stats, _ = cv2.connectedComponentsWithStats(mk, connectivity=8)
            for i in range(1, n):
                x, y, w, h, a = stats[i]
                if a < min_area or max(w, h) > 2.6 * hi_r + 2:
                    continue
                sub = (lab_k[y : y + h, x : x + w] == i).astype(np.uint8)
                cs, _ = cv2.findContours(np.pad(sub, 1), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
                if cs:
                    consider(max(cs, key=cv2.contourArea) + np.array([x - 1, y - 1]), "region")

    # -- verification ---------------------------------------------------------------
    edge_near = cv2.dilate(edges, np.ones((3, 3), np.uint8)) > 0
    hsv_full = None
    lab_f = lab.astype(np.float32)
    field_lab = palette[field_label]
    cands: list[BallCandidate] = []
    yy, xx = np.mgrid[0:hs, 0:ws]
    marks = list(markings)
    for c_s, r_s, src, fill, rel_rms, aspect in raw:
        uv = to_full(c_s)
        r_full = r_s / s
        sc: dict[str, float] = {}
        reason = ""
        r_here = float(radius_at(uv))
        r_here = r_here if r_here > 0 else r_exp  # (NaN off the table: the field test drops it)
        q = r_full / r_here
        if not q_range[0] <= q <= q_range[1]:
            reason = f"radius {r_full:.1f} px is {q:.2f}× the expected {r_here:.1f} px"
        elif (
            cv2.pointPolygonTest(poly.astype(np.float32), (float(uv[0]), float(uv[1])), True) < -0.25 * r_full
        ):
            reason = "outside the field"
        else:
            for marking in marks:
                dist = float(np.hypot(uv[0] - marking.uv_px[0], uv[1] - marking.uv_px[1]))
                if (
                    dist < max(0.5 * r_full, 0.35 * marking.radius_px)
                    and abs(r_full - marking.radius_px) < 0.3 * marking.radius_px
                ):
                    reason = f"at the {marking.name}"
                    break
        if not reason:
            a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
            su = np.clip(np.round(c_s[0] + r_s * np.cos(a) - 0.5), 0, ws - 1).astype(int)
            sv = np.clip(np.round(c_s[1] + r_s * np.sin(a) - 0.5), 0, hs - 1).astype(int)
            sc["edge_support"] = float(edge_near[sv, su].mean())
            rr2 = (xx - c_s[0]) ** 2 + (yy - c_s[1]) ** 2
            inner = rr2 <= (0.7 * r_s) ** 2
            outer = (rr2 >= (1.3 * r_s + 0.7) ** 2) & (rr2 <= (1.8 * r_s + 1.5) ** 2)
            if inner.sum() < 3 or outer.sum() < 3:
                reason = "too small to judge"
            else:
                li = lab_f[inner]
                med = np.median(li, axis=0)
                sc["uniformity"] = _uniformity_lab(li, med)
                med_out = np.median(lab_f[outer], axis=0)
                contrast = float(np.linalg.norm(med - med_out))
                sc["contrast"] = float(np.clip((contrast - 10.0) / 30.0, 0.0, 1.0))
                sc["not_field"] = float(np.clip((np.linalg.norm(med - field_lab) - 8.0) / 20.0, 0.0, 1.0))
                # A disc fills its enclosing circle (a square 64 %) and fits a circle closely.
                sc["shape"] = float(
                    np.clip(1.0 - rel_rms / 0.15, 0.0, 1.0) * np.clip((fill - 0.6) / 0.25, 0.0, 1.0)
                )
                sc["size"] = float(np.exp(-0.5 * (math.log(q) / 0.3) ** 2))
                # A sphere images as a near-circle (elongated by at most ~1/cos of the view
                # angle off the optical axis); a foosman from above is clearly elongated.
                sc["roundness"] = float(np.clip((1.4 - aspect) / 0.25, 0.0, 1.0))
                if sc["not_field"] <= 0.0:
                    reason = "its inside has the field's colour (a ring marking)"
                elif sc["uniformity"] < 0.6:
                    reason = f"not uniform inside ({sc['uniformity']:.0%} of one colour: a ring?)"
                elif sc["roundness"] <= 0.0:
                    reason = f"elongated (aspect {aspect:.2f}): not a ball"
                elif sc["edge_support"] < 0.5:
                    reason = f"outline not closed ({sc['edge_support']:.0%} edge support)"
                elif exclude_colours:
                    if hsv_full is None:
                        hsv_full = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
                    frac = _colour_fraction(hsv_full, uv, 0.7 * r_full, exclude_colours)
                    if frac > 0.3:
                        reason = f"{frac:.0%} team colour"
        # Shape is what METHOD §5 identifies the ball by: it multiplies, the rest averages.
        others = [v for k, v in sc.items() if k != "shape"]
        score = 0.0 if reason else float(sc["shape"] * np.prod(others) ** (1.0 / max(len(others), 1)))
        if not reason and score < 0.1:
            reason = f"poor round-object score {score:.2f}"
            score = 0.0
        cands.append(BallCandidate(uv, r_full, score, src, reason, sc))

    kept = sorted((c for c in cands if not c.rejected), key=lambda c: -c.score)
    # Non-maximum suppression: edge and region candidates of one object coincide.
    distinct: list[BallCandidate] = []
    for c in kept:
        if all(np.hypot(*(c.uv_px - d.uv_px)) > 0.7 * max(c.radius_px, d.radius_px) for d in distinct):
            distinct.append(c)
    if not distinct:
        why: dict[str, int] = {}
        for c in cands:
            key = c.rejected.split(" (")[0]
            key = "wrong size" if key.startswith("radius") else key
            why[key] = why.get(key, 0) + 1
        seen = ", ".join(f"{n} {k}" for k, n in sorted(why.items(), key=lambda kv: -kv[1])) or "none"
        raise BallIdentificationError(
            f"no round object of the expected size (radius ≈ {r_exp:.1f} px) found inside the field: "
            f"is the ball on the table and in view? Saw {len(cands)} round candidates; rejected: {seen}",
            tuple(cands),
        )
    best = distinct[0]
    if len(distinct) > 1 and distinct[1].score >= ambiguity_ratio * best.score:
        listing = "; ".join(
            f"({c.uv_px[0]:.0f}, {c.uv_px[1]:.0f}) r={c.radius_px:.1f} score {c.score:.2f}"
            for c in distinct[:4]
        )
        raise BallIdentificationError(
            f"{len(distinct)} equally good round objects of the ball's size inside the field: {listing}. "
            "Remove stray objects from the field, or give the team colours / markings to exclude",
            tuple(cands),
        )
    margin = 1.0 if len(distinct) == 1 else 1.0 - distinct[1].score / best.score
    uv, r_px, colour = _refine(img, best.uv_px, best.radius_px)
    distractors = _distractors(img, poly, colour, uv, r_px)
    conf = float(best.score * (0.5 + 0.5 * margin))
    return BallIdentification(uv, r_px, colour, conf, tuple(cands), distractors)


def _uniformity_lab(lab_px: np.ndarray, med: np.ndarray) -> float:
    """Fraction of Lab pixels (N, 3) float (OpenCV 8-bit Lab) of the same colour as ``med``.

    "Same colour" allows shading: lightness may vary widely and, for a chromatic colour,
    chroma scales with it while the hue angle in the (a, b) plane stays put. A near-grey
    median accepts only near-grey pixels.
    """
    ab = lab_px[:, 1:] - 128.0
    ab0 = med[1:] - 128.0
    chroma = np.hypot(ab[:, 0], ab[:, 1])
    c0 = float(np.hypot(*ab0))
    dl = np.abs(lab_px[:, 0] - med[0])
    if c0 < 12.0:
        ok = (chroma < 18.0) & (dl < 80.0)
    else:
        ang = np.abs(
            (np.arctan2(ab[:, 1], ab[:, 0]) - np.arctan2(ab0[1], ab0[0]) + np.pi) % (2 * np.pi) - np.pi
        )
        ok = (ang < np.radians(20.0)) & (chroma > 0.4 * c0) & (chroma < 2.5 * c0) & (dl < 100.0)
    return float(np.mean(ok))


def _colour_fraction(hsv: np.ndarray, uv: np.ndarray, r: float, colours: Sequence[ColourModel]) -> float:
    """Fraction of the disc (uv, r) covered by any of ``colours``."""
    H, W = hsv.shape[:2]
    u0, v0 = int(max(0, np.floor(uv[0] - r))), int(max(0, np.floor(uv[1] - r)))
    u1, v1 = int(min(W, np.ceil(uv[0] + r) + 1)), int(min(H, np.ceil(uv[1] + r) + 1))
    if u1 <= u0 or v1 <= v0:
        return 0.0
    patch = hsv[v0:v1, u0:u1]
    yy, xx = np.mgrid[v0:v1, u0:u1]
    disc = (xx - uv[0]) ** 2 + (yy - uv[1]) ** 2 <= r * r
    any_m = np.zeros(disc.shape, bool)
    for cm in colours:
        any_m |= cm.mask_hsv(patch) > 0
    return float(any_m[disc].mean()) if disc.any() else 0.0


def _disc_pixels(img: np.ndarray, uv: np.ndarray, r: float) -> np.ndarray:
    H, W = img.shape[:2]
    u0, v0 = int(max(0, np.floor(uv[0] - r))), int(max(0, np.floor(uv[1] - r)))
    u1, v1 = int(min(W, np.ceil(uv[0] + r) + 1)), int(min(H, np.ceil(uv[1] + r) + 1))
    yy, xx = np.mgrid[v0:v1, u0:u1]
    disc = (xx - uv[0]) ** 2 + (yy - uv[1]) ** 2 <= r * r
    return img[v0:v1, u0:u1][disc]


def _refine(img: np.ndarray, uv0: np.ndarray, r0: float) -> tuple[np.ndarray, float, ColourModel]:
    """Full-resolution centre, radius and colour of the ball near (uv0, r0)."""
    uv, r = np.asarray(uv0, float), float(r0)
    colour = ColourModel.from_ball_pixels(_disc_pixels(img, uv, 0.7 * r))
    for _ in range(3):
        m = _blob_at(img, colour, uv, r)
        if m is None:
            break
        uv, r = m
        # The whole disc but its anti-aliased rim: the shaded side belongs to the ball.
        colour = ColourModel.from_ball_pixels(_disc_pixels(img, uv, max(0.9 * r - 0.7, 0.6 * r)))
    return uv, r, colour


def _blob_at(
    img: np.ndarray, colour: ColourModel, uv: np.ndarray, r: float
) -> tuple[np.ndarray, float] | None:
    """Centroid and area radius of the ball-coloured blob nearest ``uv`` (holes filled)."""
    H, W = img.shape[:2]
    m = int(np.ceil(2.0 * r)) + 2
    u0, v0 = int(max(0, np.floor(uv[0]) - m)), int(max(0, np.floor(uv[1]) - m))
    u1, v1 = int(min(W, np.floor(uv[0]) + m + 1)), int(min(H, np.floor(uv[1]) + m + 1))
    mask = colour.mask(img[v0:v1, u0:u1])
    # An opening with a disc a bit over the radius keeps the ball (a disc) and removes
    # thinner things of its colour touching it: a white ball on a white line.
    k = max(3, int(round(1.1 * r)) | 1)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    cs, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    p = (float(uv[0] - u0), float(uv[1] - v0))
    best = min(cs, key=lambda c: -cv2.pointPolygonTest(c, p, True))
    if cv2.contourArea(best) < 0.2 * np.pi * r * r:
        return None
    filled = np.zeros_like(mask)
    cv2.drawContours(filled, [best], -1, 255, -1)
    mo = cv2.moments(filled, binaryImage=True)
    if mo["m00"] <= 0:
        return None
    return np.array([mo["m10"] / mo["m00"] + u0, mo["m01"] / mo["m00"] + v0]), math.sqrt(mo["m00"] / np.pi)


def _distractors(
    img: np.ndarray, poly: np.ndarray, colour: ColourModel, uv: np.ndarray, r: float
) -> np.ndarray:
    """Ball-coloured, ball-sized, roundish blobs in the field other than the ball, (M, 3)."""
    H, W = img.shape[:2]
    mask = colour.mask(img)
    mask &= _polygon_mask((H, W), poly)
    n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    out = []
    a_exp = np.pi * r * r
    for i in range(1, n):
        x, y, w, h, a = stats[i]
        if np.hypot(*(cents[i] - uv)) < 1.5 * r:
            continue
        if 0.25 * a_exp <= a <= 2.5 * a_exp and max(w, h) <= 3.0 * r and a >= 0.45 * w * h:
            out.append((cents[i][0], cents[i][1], math.sqrt(a / np.pi)))
    return np.asarray(out, float).reshape(-1, 3)


# ---------------------------------------------------------------------------------------
# Tracking (METHOD §5, "Ball, afterwards")
# ---------------------------------------------------------------------------------------


class BallState(StrEnum):
    """Where the tracker stands (METHOD §5, §7 step 2)."""

    TRACKING = "tracking"  # seen in the ROI around the prediction
    FOUND = "found"  # seen again after being lost (by the ROI scan)
    OCCLUDED = "occluded"  # not seen for a few frames; last position held
    LOST = "lost"  # not seen for longer; the ROI cycles over the field


@dataclass(frozen=True)
class BallTrackerConfig:
    """Tuning of :class:`BallTracker`; defaults hold for 100–500 Hz and any table.

    ``max_speed_px_s``: fastest image speed the ROI must allow; ``None`` derives it from
    the ball's size: a ~34 mm ball at up to ~6 m/s moves ``max_speed_diameters_s``
    (180) diameters per second, whatever the camera's scale.
    """

    max_speed_px_s: float | None = None
    max_speed_diameters_s: float = 180.0
    roi_radius_factor: float = 1.6  # ROI half-size = this × r + possible motion
    max_roi_side_px: int = 400
    occluded_frames: int = 8  # misses before "lost"
    min_area_ratio: float = 0.15  # of π r²: smaller blobs are noise
    full_area_ratio: float = 0.8  # below: the ball is partly hidden
    max_area_ratio: float = 2.0
    acquire_area_ratio: tuple[float, float] = (0.6, 1.6)  # a scan accepts only a whole ball
    alpha: float = 0.85  # alpha–beta filter gains
    beta: float = 0.5
    nominal_period_s: float = 0.01
    scan_tile_px: int | None = None  # default: 12 r, at least 96 and at most 320 px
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


@dataclass(frozen=True)
class _Measurement:
    uv_px: np.ndarray
    radius_px: float
    area_ratio: float
    partial: bool


class BallTracker:
    """Colour + position tracking of the ball in ROIs (METHOD §5, "Ball, afterwards").

    Parameters
    ----------
    colour : the ball's colour model (``BallIdentification.colour`` or any object with
        ``mask_hsv``).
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
    ) -> None:
        if not radius_px > 0:
            raise ValueError(f"radius_px must be positive, got {radius_px}")
        self.colour = colour
        self.config = config or BallTrackerConfig()
        self.radius_px = float(radius_px)
        self.radius_at = radius_at
        self._radius_k = 1.0
        if radius_at is not None and uv_px is not None:
            self._radius_k = float(radius_px) / max(float(radius_at(np.asarray(uv_px, float))), 1e-6)
        self.field_polygon_px = np.asarray(field_polygon_px, float).reshape(-1, 2)
        self.image_size_px = (int(image_size_px[0]), int(image_size_px[1]))
        self.distractors_px = (
            np.zeros((0, 3)) if distractors_px is None else np.asarray(distractors_px, float).reshape(-1, 3)
        )
        self._x = None if uv_px is None else np.asarray(uv_px, float).copy()  # filtered position
        self._v = np.zeros(2)
        self._v_seen = np.zeros(2)
        self._t = timestamp_s
        self._t_seen = timestamp_s
        self._last_uv = None if uv_px is None else np.asarray(uv_px, float).copy()
        self._period = self.config.nominal_period_s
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
        return None if self._last_uv is None else self._last_uv.copy()

    @property
    def velocity_px_s(self) -> np.ndarray:
        return self._v.copy()

    @property
    def period_s(self) -> float:
        """Estimated frame period (s), from timestamps."""
        return self._period

    def predicted_uv_px(self, dt_s: float | None = None) -> np.ndarray | None:
        """Where the ball should be ``dt_s`` (default: one frame period) after the last update."""
        if self._x is None:
            return None
        dt = self._period if dt_s is None else dt_s
        if self.state in (BallState.OCCLUDED, BallState.LOST):
            return self._x.copy()  # hidden: hold, don't extrapolate into the unknown
        return self._x + self._v * dt

    # -- ROI choice ------------------------------------------------------------------
    def _clip_roi(self, cu: float, cv: float, half: float) -> tuple[int, int, int, int]:
        W, H = self.image_size_px
        half = min(half, self.config.max_roi_side_px / 2)
        x0 = int(np.floor(cu - half))
        y0 = int(np.floor(cv - half))
        side = int(np.ceil(2 * half)) + 1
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
            centre = self._x if predicted_uv_px is None else np.asarray(predicted_uv_px, float)
            roi = self._clip_roi(centre[0], centre[1], c.roi_radius_factor * r + vmax * dt)
        else:
            p = self.predicted_uv_px() if predicted_uv_px is None else np.asarray(predicted_uv_px, float)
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
        side = c.scan_tile_px or int(np.clip(12 * r, 96, 320))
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
        fmask = _polygon_mask((H, W), poly)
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
        if frame is None or frame.image is None or np.asarray(frame.image).size == 0:
            return self._skip("no image")
        img = np.asarray(frame.image)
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
        meas = self._measure(sub, np.array([ax0, ay0], float), scanning)
        if (
            meas is not None
            and meas.partial
            and self.state == BallState.OCCLUDED
            and self._x is not None
            and float(np.hypot(*(meas.uv_px - self._x)))
            > 2.0 * self.radius_px + 1.2 * float(np.hypot(*self._v_seen)) * max(t - (self._t_seen or t), 0.0)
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
        return BallObservation(
            self.state,
            self.uv_px,
            False,
            False,
            self.radius_px,
            self.velocity_px_s,
            self.predicted_uv_px(),
            float("nan") if self._t is None else self._t,
            (0, 0, 0, 0),
            skipped=True,
        )

    def _advance(
        self, meas: _Measurement | None, t: float, roi: tuple[int, int, int, int]
    ) -> BallObservation:
        c = self.config
        if self._t is not None and t > self._t:
            self._period += 0.2 * (min(t - self._t, 0.1) - self._period)
        if meas is not None:
            was_lost = self.state == BallState.LOST or self._x is None
            if was_lost or self._t is None or not t > self._t:
                self._x, self._v = meas.uv_px.copy(), np.zeros(2)
            else:
                assert self._x is not None  # tracking implies a position
                dt = t - self._t
                xp = self._x + self._v * dt
                res = meas.uv_px - xp
                a, b = (c.alpha, c.beta) if not meas.partial else (0.6, 0.2)
                self._x = xp + a * res
                self._v = self._v + (b / dt) * res
                vmax = self.max_speed_px_s
                sp = float(np.hypot(*self._v))
                if sp > vmax:
                    self._v *= vmax / sp
            self._t = t
            self._t_seen = t
            self._v_seen = self._v.copy()
            self._last_uv = meas.uv_px.copy()
            self._misses = 0
            if not meas.partial and 0.85 < meas.area_ratio < 1.2:
                gain = 0.1 * (meas.radius_px - self.radius_px)
                self._radius_k *= 1.0 + gain / self.radius_px
                self.radius_px += gain
            self.state = BallState.FOUND if was_lost else BallState.TRACKING
            return BallObservation(
                self.state,
                meas.uv_px.copy(),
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
            self._v = np.zeros(2) if self.state == BallState.LOST else self._v * 0.5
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
        )

    def set_field(self, field_polygon_px: np.ndarray) -> None:
        """The field moved in the image (the camera was bumped): new outline, new scan tiles.

        Distractors were found in the old view; they are dropped rather than trusted.
        """
        self.field_polygon_px = np.asarray(field_polygon_px, float).reshape(-1, 2)
        self.scan_tiles_px = self._make_tiles()
        self._scan_i = 0
        self.distractors_px = np.zeros((0, 3))

    def lose(self) -> None:
        """Forget where the ball is (it was picked up and put down elsewhere): scan again.

        The scan accepts only a whole ball, never a fragment near the old position.
        """
        self.state = BallState.LOST
        self._scan_i = self._nearest_tile()
        self._scan_calls = 0
        self._misses = self.config.occluded_frames + 1
        self._v = np.zeros(2)

    def _nearest_tile(self) -> int:
        """Start the scan at the tile holding the last position (the ball is most likely near)."""
        if self._x is None:
            return 0
        centres = np.array([[x + w / 2, y + h / 2] for x, y, w, h in self.scan_tiles_px])
        return int(np.argmin(np.linalg.norm(centres - self._x, axis=1)))

    # -- measurement -----------------------------------------------------------------
    def _measure(self, roi_bgr: np.ndarray, offset_px: np.ndarray, scanning: bool) -> _Measurement | None:
        """The ball in an ROI image (h, w, 3) → full-frame measurement, or None."""
        hsv = cv2.cvtColor(roi_bgr, cv2.COLOR_BGR2HSV)
        mask = self.colour.mask_hsv(hsv)
        m = self._best_blob(mask, offset_px, scanning)
        if m is None or m.partial or m.area_ratio > 1.2:
            # The ball may have merged with a thin same-coloured line (a white ball on a
            # white marking): an opening with a disc smaller than the ball but wider than a
            # line splits them. Only when needed, so the usual frame stays cheap.
            k = max(3, int(round(1.1 * self.radius_px)) | 1)
            kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
            sub, sub_off = mask, offset_px
            centre = m.uv_px if m is not None else (None if scanning else self.predicted_uv_px())
            if centre is not None:
                # Only around the candidate: an opening costs ~k² per pixel.
                H, W = mask.shape
                half = int(np.ceil(2.5 * self.radius_px)) + k
                cu, cv_ = (np.asarray(centre) - offset_px).astype(int)
                x0, y0 = max(cu - half, 0), max(cv_ - half, 0)
                x1, y1 = min(cu + half + 1, W), min(cv_ + half + 1, H)
                if x1 > x0 and y1 > y0:
                    sub, sub_off = mask[y0:y1, x0:x1], offset_px + [x0, y0]
            opened = cv2.morphologyEx(sub, cv2.MORPH_OPEN, kernel)
            m2 = self._best_blob(opened, sub_off, scanning, opened=True)
            if m2 is not None and not m2.partial:
                if m is None or m.partial or abs(math.log(m2.area_ratio)) < abs(math.log(m.area_ratio)):
                    return m2
        return m

    def _best_blob(
        self, mask: np.ndarray, offset_px: np.ndarray, scanning: bool, opened: bool = False
    ) -> _Measurement | None:
        """Pick the ball among the mask's blobs (ROI px) → full-frame measurement, or None.

        Tracking: the blob nearest the prediction with a plausible area; pieces of one ball
        cut apart by a rod or a foosman are joined (they lie within one ball's extent).
        Scanning (acquisition): only a whole, thick, ball-sized blob away from known
        distractors counts.
        """
        c = self.config
        r = self.radius_px
        a_exp = np.pi * r * r
        n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            return None
        areas = stats[1:, cv2.CC_STAT_AREA].astype(float)
        x0s, y0s = stats[1:, cv2.CC_STAT_LEFT], stats[1:, cv2.CC_STAT_TOP]
        x1s, y1s = x0s + stats[1:, cv2.CC_STAT_WIDTH], y0s + stats[1:, cv2.CC_STAT_HEIGHT]
        wh = np.column_stack([x1s - x0s, y1s - y0s]).astype(float)
        extent = 2.0 * r * 1.3 + 2  # a (slightly elongated) ball's bounding box side
        ok = (
            (wh.max(axis=1) <= extent)
            & (areas >= 0.4 * wh[:, 0] * wh[:, 1])
            & (areas <= c.max_area_ratio * a_exp)
        )
        if scanning:
            lo, hi = c.acquire_area_ratio
            ok &= (areas >= lo * a_exp) & (areas <= hi * a_exp)
        else:
            ok &= areas >= max(3.0, 0.03 * a_exp)  # pieces of a ball split by a rod count
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            return None
        cents_full = cents[1:][idx] + offset_px
        if scanning and len(self.distractors_px):
            d = np.linalg.norm(cents_full[:, None, :] - self.distractors_px[None, :, :2], axis=2)
            keep = d.min(axis=1) > 0.6 * r
            idx, cents_full = idx[keep], cents_full[keep]
            if len(idx) == 0:
                return None
        ref = self.predicted_uv_px() if self._x is not None else None
        cost = np.abs(np.log(np.maximum(areas[idx] / a_exp, 1e-3)))
        if ref is not None and not scanning:
            cost = cost + np.linalg.norm(cents_full - ref, axis=1) / (r + self.max_speed_px_s * self._period)
        order = np.argsort(cost)
        H, W = mask.shape
        for j in order[:3]:
            seed = idx[j]
            group = [seed]
            if not scanning:
                # Join the other pieces that fit in one ball's bounding box with the seed.
                for k in idx:
                    if k == seed:
                        continue
                    gx0 = min(x0s[group].min(), x0s[k])
                    gy0 = min(y0s[group].min(), y0s[k])
                    gx1 = max(x1s[group].max(), x1s[k])
                    gy1 = max(y1s[group].max(), y1s[k])
                    if max(gx1 - gx0, gy1 - gy0) <= extent:
                        group.append(k)
            g_area = float(areas[group].sum())
            ar = g_area / a_exp
            if not c.min_area_ratio <= ar <= c.max_area_ratio:
                continue
            gx0, gy0 = int(x0s[group].min()), int(y0s[group].min())
            gx1, gy1 = int(x1s[group].max()), int(y1s[group].max())
            touches = gx0 == 0 or gy0 == 0 or gx1 == W or gy1 == H
            partial = ar < c.full_area_ratio or touches or len(group) > 1
            box = (gx0, gy0, gx1 - gx0, gy1 - gy0)
            if scanning:
                if partial or not self._thick_enough(labels[gy0:gy1, gx0:gx1] == seed + 1):
                    continue
                uv = cents_full[j]
            elif not partial:
                uv = cents_full[j]
            else:
                fit = self._partial_centre(labels, [k + 1 for k in group], box, offset_px, mask.shape)
                if fit is None:
                    continue
                uv = fit
            return _Measurement(np.asarray(uv, float), math.sqrt(g_area / np.pi), ar, bool(partial))
        return None

    def _thick_enough(self, blob: np.ndarray) -> bool:
        """A whole ball has an inscribed circle of ~r; a line of its colour does not."""
        dist = cv2.distanceTransform(np.pad(blob.astype(np.uint8), 1), cv2.DIST_L2, 3)
        return float(dist.max()) >= 0.65 * self.radius_px

    def _partial_centre(
        self,
        labels: np.ndarray,
        labs: list[int],
        box: tuple[int, int, int, int],
        offset_px: np.ndarray,
        shape_hw,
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
        r_eff = max(self.radius_px - 0.5, 1.0)
        c0, _, _ = _fit_circle_kasa(pts)
        mom = cv2.moments(sub, binaryImage=True)
        cm = np.array([mom["m10"] / mom["m00"] + x, mom["m01"] / mom["m00"] + y])
        if not np.all(np.isfinite(c0)) or np.hypot(*(c0 - cm)) > 1.5 * self.radius_px:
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


def full_frame_search(
    image_bgr: np.ndarray, colour: ColourModel, radius_px: float, field_polygon_px: np.ndarray | None = None
) -> np.ndarray | None:
    """The ball by colour over a whole frame (no ROI): best whole-ball blob centre (2,) or None.

    A reference for benchmarks and a fallback when a frame is available anyway; the
    tracker's ROI scan does the same one tile at a time.
    """
    H, W = image_bgr.shape[:2]
    tracker = BallTracker(
        colour,
        radius_px,
        field_polygon_px
        if field_polygon_px is not None
        else np.array([[0, 0], [W, 0], [W, H], [0, H]], float),
        (W, H),
    )
    m = tracker._measure(image_bgr, np.zeros(2), scanning=True)
    return None if m is None else m.uv_px
