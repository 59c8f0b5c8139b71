"""Lens distortion λ from curved straight edges (METHOD §6, eq. 6).

Under the division model (eq. 4–5) the image of a straight world line is a circle. With
pixel coordinates ``x`` taken relative to the principal point, a line ``n·x_u = d`` becomes
``λd|x|² − n·x + d = 0``: in the generalised circle form ``A|x|² + B·x + C = 0`` that is
simply ``λ = A/C``, which is eq. 6 (``λ⁻¹ = |c − p0|² − c_r² = C/A``) written so it stays
finite for a straight arc (``A → 0`` gives λ → 0: a straight edge off the centre is evidence
*for* a small |λ|) and whose uncertainty blows up, correctly, for an edge through the
principal point (``C → 0``: no information).

Pipeline: Canny edges → remove Harris corners and edge junctions so chains split into
simple curves → connected chains → Taubin + LM circle fit per chain (split further where one
circle does not fit) → λ and its standard error per arc → reject true circles (small
radius) and absurd λ → robust, weighted combination over the arcs of all frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.errors import CalibrationError
from foosworld.geometry import CircleFit, fit_circles, line_coordinates
from foosworld.vision.blobs import label_components


@dataclass(frozen=True)
class ArcLambda:
    """One edge arc's evidence about λ (px⁻²)."""

    lam: float
    lam_std: float  # standard error from the arc's own fit (edge noise only)
    n_points: int
    radius_px: float  # inf for a straight fit
    rms_px: float
    frame_index: int
    centre_dist_px: float = math.nan  # mean distance of the arc's points from the principal point


@dataclass(frozen=True)
class DistortionEstimate:
    """Result of :func:`estimate_distortion`.

    ``lam`` (px⁻², barrel < 0); ``lam_std``: weighted spread of the per-arc λ's (what one
    arc would scatter by); ``lam_sem``: standard error of ``lam``; ``n_arcs``: arcs used
    after rejection; ``arcs``: those arcs. ``misfit_px``: how far the one-parameter division
    model leaves an edge from straight where the arcs are, when the arcs' λ changes
    significantly with their distance from the principal point (a Brown–Conrady lens with
    higher terms, a fisheye); 0 when it does not.
    """

    lam: float
    lam_std: float
    lam_sem: float
    n_arcs: int
    n_rejected: int
    arcs: tuple[ArcLambda, ...]
    misfit_px: float = 0.0


@dataclass(frozen=True)
class ArcSettings:
    """Tuning of the edge → arc stage. Lengths in pixels."""

    canny_low: float = 40.0
    canny_high: float = 120.0
    blur_sigma_px: float = 1.0
    harris_block_px: int = 5
    harris_rel_threshold: float = 0.02
    corner_clearance_px: int = 6
    min_points: int = 60
    max_rms_px: float = 0.8
    max_split_depth: int = 3
    # a frame with fewer arcs than this by the plain chains shows its straight edges
    # diagonally (a camera rolled about its axis): its chains are then built again across
    # Canny's staircases
    min_plain_arcs: int = 10


# --------------------------------------------------------------------------------------
# edges → arcs


def _gray(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return img


def edge_chains(
    image: np.ndarray, settings: ArcSettings = ArcSettings(), staircases: bool = False
) -> list[np.ndarray]:
    """Simple edge curves of a BGR or gray image → list of (N, 2) float pixel arrays (u, v).

    Canny edges, minus a clearance disc around each Harris corner and every edge pixel with
    more than two edge neighbours (junctions), split into 8-connected chains of at least
    ``min_points`` pixels.

    ``staircases``: first thin the staircases Canny draws diagonal edges with
    (:func:`_thin_staircases`), and measure a chain by its extent rather than its pixel
    count (√2 times fewer pixels on a diagonal than along an axis for the same length).
    """
    return chains_of_edges(edge_map(image, settings), settings, staircases)


def edge_map(image: np.ndarray, settings: ArcSettings = ArcSettings()) -> np.ndarray:
    """Canny's edges (H, W) uint8 {0, 1} of an image, cleared around its Harris corners."""
    gray = _gray(image)
    if settings.blur_sigma_px > 0:
        gray = cv2.GaussianBlur(gray, (0, 0), settings.blur_sigma_px)
    edges = cv2.Canny(gray, settings.canny_low, settings.canny_high, L2gradient=True)

    harris = cv2.cornerHarris(gray.astype(np.float32), settings.harris_block_px, 3, 0.04)
    hmax = float(harris.max())
    if hmax > 0:
        strong = (harris > settings.harris_rel_threshold * hmax).astype(np.uint8)
        k = 2 * settings.corner_clearance_px + 1
        near_corner = cv2.dilate(strong, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
        edges[near_corner > 0] = 0
    return (edges > 0).astype(np.uint8)


def chains_of_edges(edges: np.ndarray, settings: ArcSettings, staircases: bool) -> list[np.ndarray]:
    """The chains of :func:`edge_chains` from an :func:`edge_map` (left unchanged)."""
    on = edges.copy()
    if staircases:
        on = _thin_staircases(on)
    # a junction: an edge pixel with more than two edge neighbours (the 3×3 sums fit uint8)
    count = cv2.boxFilter(on, cv2.CV_8U, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
    more = cv2.threshold(count, 3, 255, cv2.THRESH_BINARY)[1]  # 255 where > 3 (itself and 3 others)
    junction = cv2.bitwise_and(more, cv2.threshold(on, 0, 255, cv2.THRESH_BINARY)[1])
    on[cv2.dilate(junction, np.ones((3, 3), np.uint8)) > 0] = 0

    n, labels, stats, _ = label_components(on)
    if staircases:
        size = np.hypot(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT])
    else:
        size = stats[:, cv2.CC_STAT_AREA].astype(float)
    big = np.flatnonzero(size >= settings.min_points)
    big = big[big != 0]
    if len(big) == 0:
        return []
    uv = cv2.findNonZero(on).reshape(-1, 2)  # the chains' pixels (u, v) in raster order
    lab = labels[uv[:, 1], uv[:, 0]]
    is_big = np.zeros(n, bool)
    is_big[big] = True
    keep = is_big[lab]
    uv, lab = uv[keep], lab[keep]
    order = np.argsort(lab, kind="stable")
    uv, lab = uv[order], lab[order]
    return [chain.astype(float) for chain in np.split(uv, np.flatnonzero(np.diff(lab)) + 1)]


def _redundant_codes() -> np.ndarray:
    """(256,) bool: which 8-neighbour patterns make an edge pixel redundant (see below).

    Bit i of a pattern is ring neighbour i, N, NE, E, SE, S, SW, W, NW in turn. Redundant:
    at least two neighbours, and they stay one 8-connected group without the pixel (two
    side neighbours such as N and E touch each other across the corner between them).
    """
    out = np.zeros(256, bool)
    for code in range(256):
        ring = [bool(code >> i & 1) for i in range(8)]
        filled = list(ring)
        for d in (1, 3, 5, 7):
            filled[d] = ring[d] or (ring[d - 1] and ring[(d + 1) % 8])
        groups = sum(not filled[i] and filled[(i + 1) % 8] for i in range(8))
        out[code] = sum(ring) >= 2 and groups == 1
    return out


_REDUNDANT = _redundant_codes()
# weights of the 3×3 neighbourhood that give each pixel its ring pattern (cv2.filter2D correlates)
_RING_WEIGHTS = np.array([[128, 1, 2], [64, 0, 4], [32, 16, 8]], np.float32)


def _thin_staircases(on: np.ndarray) -> np.ndarray:
    """The edge map (H, W) uint8 {0, 1} with the redundant pixels of staircases removed.

    Canny draws an edge at most angles as 8-connected single pixels, but near some angles as
    a 4-connected staircase whose step pixels have three edge neighbours: taken for
    junctions, they would cut a diagonal edge into pieces (a table seen rolled in the
    image would show no usable edge at all). A pixel is redundant when its edge neighbours
    stay one 8-connected group without it and it is not an end; such pixels are removed in
    two checkerboard passes, so that no two neighbours go at once.
    """
    out = on.copy()
    H, W = on.shape
    parity = (np.add.outer(np.arange(H), np.arange(W)) % 2).astype(bool)
    for field in (~parity, parity):
        code = cv2.filter2D(out.astype(np.float32), -1, _RING_WEIGHTS, borderType=cv2.BORDER_CONSTANT)
        out[field & (out > 0) & _REDUNDANT[code.astype(np.uint8)]] = 0
    return out


def _fit_arcs(
    chains: Sequence[np.ndarray], settings: ArcSettings, staircases: bool = False
) -> list[tuple[CircleFit, np.ndarray]]:
    """Circle fits of chains, each cut in two where one circle does not fit it.

    Plain chains are halved along their length; chains that may run round a corner
    (``staircases``: they were not cut at staircase steps) are cut at the corner
    (:func:`_split_at_corner`), up to ``max_split_depth`` times. The pieces of one level are
    fitted together (:func:`fit_circles`); the arcs come out chain by chain, each chain's
    pieces in their order along it.
    """

    def big_enough(pts: np.ndarray) -> bool:
        size = float(np.hypot(*np.ptp(pts, axis=0))) if staircases and len(pts) else float(len(pts))
        return len(pts) >= 3 and size >= settings.min_points

    found: list[tuple[tuple[int, ...], CircleFit, np.ndarray]] = []
    level: list[tuple[tuple[int, ...], np.ndarray]] = [
        ((k,), c) for k, c in enumerate(chains) if big_enough(c)
    ]
    depth = 0
    while level:
        fits = fit_circles([pts for _, pts in level])
        split: list[tuple[tuple[int, ...], np.ndarray]] = []
        for (key, pts), fit in zip(level, fits, strict=True):
            if fit is None:
                continue
            if fit.rms_px <= settings.max_rms_px:
                found.append((key, fit, pts))
            elif depth < settings.max_split_depth:
                first, second = _split_at_corner(pts) if staircases else _halves(pts)
                split += [((*key, i), half) for i, half in enumerate((first, second)) if big_enough(half)]
        level, depth = split, depth + 1
    found.sort(key=lambda f: f[0])
    return [(fit, pts) for _, fit, pts in found]


def _halves(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A chain (N, 2) cut in halves along its length."""
    t = line_coordinates(pts)
    order = np.argsort(t)
    half = len(pts) // 2
    return pts[order[:half]], pts[order[half:]]


def _split_at_corner(pts: np.ndarray, min_bend_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A chain (N, 2) that one circle does not fit, cut in two where it bends most.

    The chain's ends are its two points furthest apart; its corner is the point furthest
    from the chord between them (a table corner the Harris test let through, an edge
    running into a foosman). Each point goes with the nearer of the two legs end–corner.
    Nothing here depends on the image axes. A chain without a corner (bent less than
    ``min_bend_px`` off its chord) is cut in halves along its length.
    """
    c = pts.mean(axis=0)
    a = pts[np.argmax(np.sum((pts - c) ** 2, axis=1))]
    b = pts[np.argmax(np.sum((pts - a) ** 2, axis=1))]
    ab = b - a
    L = float(np.hypot(*ab))
    if L > 0:
        off = np.abs((pts - a) @ np.array([-ab[1], ab[0]]) / L)
        k = int(np.argmax(off))
        if off[k] >= min_bend_px:
            corner = pts[k]
            first = _segment_distance(pts, a, corner) <= _segment_distance(pts, corner, b)
            return pts[first], pts[~first]
    return _halves(pts)


def _segment_distance(pts: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance (N,) of points (N, 2) from the segment p–q."""
    d = q - p
    den = float(d @ d)
    t = np.clip((pts - p) @ d / den, 0.0, 1.0) if den > 0 else np.zeros(len(pts))
    return np.hypot(*(pts - p - t[:, None] * d).T)


def arc_lambda(
    fit: CircleFit, principal_point_px: np.ndarray, min_sigma_px: float = 0.3
) -> tuple[float, float]:
    """λ and its standard error from one fitted arc (eq. 6, as ``λ = A/C`` about p0).

    The point noise is taken as at least ``min_sigma_px`` (≈ the 1/√12 px of integer edge
    pixels): a perfectly quantised horizontal edge fits with zero residual but is no
    better than that.
    """
    o = np.asarray(principal_point_px, dtype=float)
    A, bu, bv, C = fit.coeffs_about(o)
    S = np.array(
        [[1, 0, 0, 0], [2 * o[0], 1, 0, 0], [2 * o[1], 0, 1, 0], [o @ o, o[0], o[1], 1]], dtype=float
    )
    cov = S @ fit.cov_unit @ S.T * max(fit.sigma_px, min_sigma_px) ** 2
    if C == 0:
        return math.nan, math.inf
    g = np.array([1 / C, 0, 0, -A / C**2])
    var = float(g @ cov @ g)
    return float(A / C), math.sqrt(max(var, 0.0))


# --------------------------------------------------------------------------------------
# combination


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    order = np.argsort(x)
    cw = np.cumsum(w[order])
    return float(x[order][np.searchsorted(cw, 0.5 * cw[-1])])


def combine_arcs(arcs: Sequence[ArcLambda], *, n_sigma: float = 3.0, min_arcs: int = 3) -> DistortionEstimate:
    """Robust weighted mean of per-arc λ's (METHOD §6: weight, drop far-from-median, average).

    Each arc is weighted by ``1/(σ_i² + τ²)``: ``σ_i`` its own fit error (which grows for short
    arcs and for arcs near the principal point), ``τ`` the robust between-arc scatter (model
    and edge-localisation errors the per-arc fit cannot see). Arcs further than ``n_sigma``
    combined deviations from the weighted median are dropped, then the mean is recomputed.
    """
    arcs = [a for a in arcs if np.isfinite(a.lam) and np.isfinite(a.lam_std) and a.lam_std > 0]
    if len(arcs) < min_arcs:
        raise CalibrationError(
            f"only {len(arcs)} usable edge arcs for the distortion estimate (need {min_arcs}); "
            "show the camera more straight edges (table border, rods) or fix λ"
        )
    lam = np.array([a.lam for a in arcs])
    sig = np.array([a.lam_std for a in arcs])
    keep = np.ones(len(arcs), bool)
    tau = 0.0
    for _ in range(3):
        w = 1.0 / (sig[keep] ** 2 + tau**2)
        med = _weighted_median(lam[keep], w)
        mad = _weighted_median(np.abs(lam[keep] - med), w)
        tau = 1.4826 * mad
        keep = np.abs(lam - med) <= n_sigma * np.sqrt(sig**2 + tau**2)
        if keep.sum() < min_arcs:
            keep = np.argsort(np.abs(lam - med))[:min_arcs]
            keep = np.isin(np.arange(len(arcs)), keep)
    w = 1.0 / (sig[keep] ** 2 + tau**2)
    mean = float(np.sum(w * lam[keep]) / np.sum(w))
    spread = float(np.sqrt(np.sum(w * (lam[keep] - mean) ** 2) / np.sum(w)))
    sem = float(1.0 / math.sqrt(np.sum(w)))
    used = tuple(a for a, k in zip(arcs, keep, strict=True) if k)
    return DistortionEstimate(
        lam=mean,
        lam_std=spread,
        lam_sem=sem,
        n_arcs=len(used),
        n_rejected=len(arcs) - len(used),
        arcs=used,
        misfit_px=_division_misfit_px(used, w, mean),
    )


def _division_misfit_px(arcs: Sequence[ArcLambda], w: np.ndarray, lam: float, n_sigma: float = 3.0) -> float:
    """Pixels by which one λ mis-maps the arcs' radii, if their λ's trend with the radius.

    The one-parameter division model (eq. 4–5) gives every straight edge the same λ wherever
    it lies. A lens with higher terms does not: an arc's λ then changes with its distance r
    from the principal point. The weighted slope of λ against r² (weights ``w``, the
    combination's) is taken as a model error when it is more than ``n_sigma`` standard errors
    from 0; the undistorted radius is then off by ``|Δλ(r)| r³ / (1 + λ r²)²`` (the derivative
    of eq. 5), the largest at the nearest and the farthest arc.
    """
    r = np.array([a.centre_dist_px for a in arcs])
    lam_i = np.array([a.lam for a in arcs])
    ok = np.isfinite(r)
    if ok.sum() < 6:
        return 0.0
    r, lam_i, w = r[ok], lam_i[ok], w[ok]
    mean_r2 = float(np.sum(w * r**2) / np.sum(w))
    x = r**2 - mean_r2
    sxx = float(np.sum(w * x * x))
    if sxx <= 0:
        return 0.0
    slope = float(np.sum(w * x * (lam_i - np.sum(w * lam_i) / np.sum(w))) / sxx)
    if abs(slope) <= n_sigma / math.sqrt(sxx):
        return 0.0
    ends = np.array([r.min(), r.max()])
    d_lam = slope * (ends**2 - mean_r2)
    return float(np.max(np.abs(d_lam) * ends**3 / (1 + lam * ends**2) ** 2))


def frame_arcs(
    image: np.ndarray,
    principal_point_px: tuple[float, float] | np.ndarray | None = None,
    *,
    settings: ArcSettings = ArcSettings(),
    min_radius_frac: float = 0.5,
    max_abs_lam_r2: float = 0.6,
    frame_index: int = 0,
) -> list[ArcLambda]:
    """Per-arc λ evidence of one frame (BGR or gray, (H, W[, 3]) uint8).

    Rejected before combination: arcs whose circle radius is below ``min_radius_frac`` of the
    larger image side (field markings such as the centre circle, the ball, heads — straight
    lines under any plausible division lens curve much less), and arcs implying an absurd λ
    (``|λ| r_max² > max_abs_lam_r2``, ``r_max`` the half-diagonal; the model then folds the
    image corners). Where the plain chains give fewer than ``settings.min_plain_arcs`` arcs
    (the edges lie diagonally), the chains are built across Canny's staircases instead
    (:func:`edge_chains` with ``staircases``).
    """
    h, w = np.asarray(image).shape[:2]
    p0 = np.array([w / 2.0, h / 2.0]) if principal_point_px is None else np.asarray(principal_point_px)
    r_max2 = (w / 2.0) ** 2 + (h / 2.0) ** 2

    edges = edge_map(image, settings)

    def arcs(staircases: bool) -> list[ArcLambda]:
        out = []
        for fit, pts in _fit_arcs(chains_of_edges(edges, settings, staircases), settings, staircases):
            if fit.radius_px < min_radius_frac * max(w, h):
                continue
            lam, lam_std = arc_lambda(fit, p0)
            if not np.isfinite(lam) or abs(lam) * r_max2 > max_abs_lam_r2:
                continue
            dist = float(np.mean(np.linalg.norm(pts - p0, axis=1)))
            out.append(ArcLambda(lam, lam_std, fit.n_points, fit.radius_px, fit.rms_px, frame_index, dist))
        return out

    plain = arcs(False)
    if len(plain) >= settings.min_plain_arcs:
        return plain
    across = arcs(True)
    return across if len(across) > len(plain) else plain


def estimate_distortion(
    frames: np.ndarray | Sequence[np.ndarray],
    principal_point_px: tuple[float, float] | None = None,
    *,
    settings: ArcSettings = ArcSettings(),
    min_radius_frac: float = 0.5,
    n_sigma: float = 3.0,
) -> DistortionEstimate:
    """λ of the division model from one frame (H, W[, 3]) or a sequence of frames (eq. 6).

    The principal point defaults to the image centre ``(W/2, H/2)`` (METHOD §4). Raises
    :class:`CalibrationError` when fewer than three usable arcs are found.
    """
    if (
        isinstance(frames, np.ndarray)
        and frames.ndim in (2, 3)
        and frames.dtype == np.uint8
        and (frames.ndim == 2 or frames.shape[-1] in (1, 3))
    ):
        frames = [frames]
    arcs: list[ArcLambda] = []
    for i, img in enumerate(frames):
        arcs += frame_arcs(
            img, principal_point_px, settings=settings, min_radius_frac=min_radius_frac, frame_index=i
        )
    return combine_arcs(arcs, n_sigma=n_sigma)
