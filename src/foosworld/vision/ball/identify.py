"""The ball found the first time, by shape (METHOD §5, "Ball, first time").

The ball's colour is not known yet, but invariant 8 (METHOD §2) says it is a *uniformly
coloured disc*, distinct from field and teams, about as wide as a foosman. So
(:func:`identify_ball`): reduce the palette of (a downscaled copy of) the field with
k-means, find edges between palette colours (Canny), keep closed round contours and
uniform round palette regions, and drop every candidate that is outside the field, too
small or too large for the expected radius, a known circular marking (centre spot, centre
circle), a ring (its inside has the field's colour, or is not uniform) or a team colour.
The survivor is refined at full resolution and its HSV colour is learned
(:meth:`~foosworld.vision.colour.ColourModel.from_ball_pixels`).

Known limitation (measured on synthetic frames and the MuJoCo sim, see
``benchmarks/bench_ball.py``): a *white* ball's shaded side has the palette colour of grey
rods, so when it touches a rod in the image its region is not round and identification
may fail with a clear error. Chromatic balls (orange, yellow) do not have this problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from foosworld.errors import CalibrationError
from foosworld.geometry import fit_circle_kasa
from foosworld.vision.blobs import polygon_mask
from foosworld.vision.colour import ColourModel

if TYPE_CHECKING:
    from foosworld.camera import Camera
    from foosworld.topology import TopologyRatios


class BallIdentificationError(CalibrationError):
    """The ball could not be identified by shape; the message says what was seen.

    ``candidates`` holds every round object considered, with why it was dropped.
    """

    def __init__(self, message: str, candidates: tuple = ()) -> None:
        super().__init__(message)
        self.candidates = tuple(candidates)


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
    camera: Camera,
    ratios: TopologyRatios,
    *,
    spot_radius_dw: float = 0.012,
    circle_radius_dw: float | None = None,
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


def _kmeans_palette(
    lab: np.ndarray, k: int, rng: np.random.Generator, n_samples: int = 6000
) -> tuple[np.ndarray, np.ndarray]:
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

    field_small = polygon_mask((hs, ws), (poly - [x0, y0] + 0.5) * [s_x, s_y] - 0.5)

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
        c, r_fit, rms = fit_circle_kasa(pts)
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
            f"is the ball on the table and in view? Saw {len(cands)} round candidates; rejected: {seen}"
            + "".join(_hints(cands, r_exp)),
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


def _hints(cands: Sequence[BallCandidate], r_exp: float) -> list[str]:
    """What to change, for rejections a user can do something about: candidates of about the
    ball's size (within 30 %) dropped only for lying on a marking, or for their colour."""
    ball_sized = [c for c in cands if abs(math.log(max(c.radius_px, 1e-6) / r_exp)) < math.log(1.3)]
    out = []
    if any(c.rejected.startswith("at the ") for c in ball_sized):
        out.append(
            ". Something of the ball's size lies on a round marking of that size: a ball there "
            "looks like the marking when it has the marking's colour; put it beside the marking"
        )
    n_team = sum("team colour" in c.rejected and c.scores.get("roundness", 0.0) > 0.0 for c in ball_sized)
    if n_team:
        out.append(
            f". {n_team} round object(s) of the ball's size had a team's colour (foosmen's heads, "
            "or the ball if it has a team's colour: then play with a ball of another colour)"
        )
    return out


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
    rows, cols, d2 = _window(hsv.shape, uv, r)
    if d2.size == 0:
        return 0.0
    patch = hsv[rows, cols]
    disc = d2 <= r * r
    any_m = np.zeros(disc.shape, bool)
    for cm in colours:
        any_m |= cm.mask_hsv(patch) > 0
    return float(any_m[disc].mean()) if disc.any() else 0.0


def _window(shape: tuple[int, ...], uv: np.ndarray, r: float) -> tuple[slice, slice, np.ndarray]:
    """The image's square around ``uv`` reaching ``r`` (clipped): its rows, its columns and
    every pixel's squared distance from ``uv`` (empty where the square is off the image)."""
    H, W = shape[:2]
    u0, v0 = int(max(0, np.floor(uv[0] - r))), int(max(0, np.floor(uv[1] - r)))
    u1, v1 = int(min(W, np.ceil(uv[0] + r) + 1)), int(min(H, np.ceil(uv[1] + r) + 1))
    yy, xx = np.mgrid[v0 : max(v0, v1), u0 : max(u0, u1)]
    return slice(v0, v1), slice(u0, u1), (xx - uv[0]) ** 2 + (yy - uv[1]) ** 2


def _disc_pixels(img: np.ndarray, uv: np.ndarray, r: float) -> np.ndarray:
    rows, cols, d2 = _window(img.shape, uv, r)
    return img[rows, cols][d2 <= r * r]


MIN_SAMPLE_RADIUS_PX = 2.0
"""The ball's colour is read from a disc at least this wide (a dozen pixels, wherever its centre
falls between them): a ball a few pixels across (a far camera) leaves as few as 4 pixels in
0.7 of its radius."""


def _ball_colour(img: np.ndarray, uv: np.ndarray, r_sample: float, r: float) -> ColourModel:
    """The ball's colour from the disc of radius ``r_sample`` (at least
    :data:`MIN_SAMPLE_RADIUS_PX`) about ``uv``, kept apart from the field's."""
    px = _disc_pixels(img, uv, max(r_sample, MIN_SAMPLE_RADIUS_PX))
    if len(px) < 5:
        raise BallIdentificationError(
            f"the ball at ({uv[0]:.0f}, {uv[1]:.0f}) px is too small or too near the picture's edge to "
            f"learn its colour (radius {r:.1f} px, {len(px)} pixels): bring the camera closer or use a "
            "higher resolution, and keep the whole table in the picture"
        )
    return _apart_from_field(ColourModel.from_ball_pixels(px), img, uv, r)


def _refine(img: np.ndarray, uv0: np.ndarray, r0: float) -> tuple[np.ndarray, float, ColourModel]:
    """Full-resolution centre, radius and colour of the ball near (uv0, r0)."""
    uv, r = np.asarray(uv0, float), float(r0)
    colour = _ball_colour(img, uv, 0.7 * r, r)
    for _ in range(3):
        m = _blob_at(img, colour, uv, r)
        if m is None or not 0.5 * r0 <= m[1] <= 2.0 * r0:
            break  # (a blob far off the candidate's size is not this ball: keep what was)
        uv, r = m
        # The whole disc but its anti-aliased rim: the shaded side belongs to the ball.
        colour = _ball_colour(img, uv, max(0.9 * r - 0.7, 0.6 * r), r)
    return uv, r, colour


FIELD_VALUE_GAP = 30.0
"""Median value difference (of 255) between ball and field below which brightness does not
tell them apart either (about the spread of a lit ball's own values)."""


def _apart_from_field(colour: ColourModel, img: np.ndarray, uv: np.ndarray, r: float) -> ColourModel:
    """``colour`` narrowed in value where it would take in the field around the ball.

    A ball's colour reaches down to its shaded side's value. Under a warm light a white
    ball, a grey field and a beige floor can share one hue and a low saturation, and the
    ball's colour then takes in the field itself: the tracker would see the ball
    everywhere. The field is what most of a ring around the ball (1.6-2.8 r) shows, lines
    and foosmen aside; when the colour takes in most of that ring, what still tells the
    ball from the field is its brightness: the value bound on the field's side moves to
    halfway between the field's median value and the ball's (a floor for a ball brighter
    than the field, a ceiling for a darker one). A colour that leaves the field out is
    returned as it is, and so is one whose ball is about as bright as the field.
    """
    R = 2.8 * r
    rows, cols, d2 = _window(img.shape, uv, R)
    if d2.size == 0:
        return colour
    hsv = cv2.cvtColor(img[rows, cols], cv2.COLOR_BGR2HSV)
    ring = (d2 >= (1.6 * r) ** 2) & (d2 <= R * R)
    disc = d2 <= (0.7 * r) ** 2
    if ring.sum() < 20 or disc.sum() < 5 or np.mean(colour.mask_hsv(hsv)[ring] > 0) <= 0.5:
        return colour
    v_field = float(np.median(hsv[..., 2][ring]))
    v_ball = float(np.median(hsv[..., 2][disc]))
    mid = 0.5 * (v_field + v_ball)
    lo, hi = colour.val_range
    if v_ball - v_field >= FIELD_VALUE_GAP:
        return replace(colour, val_range=(max(lo, mid), hi))
    if v_field - v_ball >= FIELD_VALUE_GAP:
        return replace(colour, val_range=(lo, min(hi, mid)))
    return colour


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
    mask &= polygon_mask((H, W), poly)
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
