"""Topology from many rod positions, robust to partly hidden foosmen (METHOD §6, Beyond).

The closed forms of METHOD §6 use the L (α = 0) and R (α = 1) images only. In an oblique
view exactly those are the worst: a foosman pressed against the near side wall is half
hidden behind it, and its blob centroid moves off the foosman. Here every position of
the rods is used, and a sighting whose blob has shrunk is left out:

1. Per multi-man rod, cross-ratios (eq. 10) between any two positions α_a < α_b, over
   every pair of its men seen whole at both. The rod moved by ``Δ = (α_b − α_a) s`` in
   between, so eq. 11 holds with ``s`` replaced by ``Δ``: ``δ/Δ`` follows as in
   eq. 13–14, and ``δ/s = (α_b − α_a) δ/Δ``; eq. 12 then gives ``s`` and ``δ``.
2. Every visible multi-man sighting now has known rod-plane coordinates (rod index, Y);
   one homography maps them to (undistorted) pixels, fitted robustly.
3. The keeper's sightings, mapped back through it, give ``Y = α s_k + δ_k`` at each
   position: ``s_k`` and ``δ_k`` by least squares.
4. The homography predicts where every foosman would be at α = 0 and α = 1, hidden or
   not: these *virtual* L and R images feed the focal-length and aspect estimates
   (eq. 7–9, 16) unchanged.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.calibration.ratios import spacing_over_stroke, stroke_spacing_from_rho
from foosworld.errors import CalibrationError
from foosworld.geometry import line_fit, signed_cross_ratio
from foosworld.topology import DEFAULT_LAYOUT, ROLE_KEYS, Layout, TopologyRatios, controlled_slices, men_y

MIN_ALPHA_SPAN = 0.5  # cross-ratios over a shorter move are noisier: used only when no longer one is seen
SHORT_ALPHA_SPAN = 0.25  # the shortest move a rod's cross-ratios are taken over at all


@dataclass(frozen=True)
class SightingsFit:
    """Result of :func:`fit_sightings`.

    ``strokes``/``spacings``: role → value in d_w (keeper: stopper distance).
    ``homography``: (3, 3) rod plane (rod index, Y in d_w) → undistorted pixels.
    ``uv_L_px``/``uv_R_px``: (11, 2) virtual undistorted L and R images.
    ``spans``: role → the largest α span its cross-ratios used.
    ``rms_px``: homography residual over the visible sightings used.
    """

    strokes: dict[str, float]
    spacings: dict[str, float]
    homography: np.ndarray
    uv_L_px: np.ndarray
    uv_R_px: np.ndarray
    spans: dict[str, float]
    rms_px: float
    n_used: int

    def ratios(self, d_l: float, layout: Layout = DEFAULT_LAYOUT) -> TopologyRatios:
        """The fitted strokes and spacings, with the table length, as :class:`TopologyRatios`."""
        values = {"d_l": float(d_l)}
        for rod in layout.controlled:
            key = ROLE_KEYS[rod.role]
            values[f"s_{key}"], values[f"delta_{key}"] = self.strokes[rod.role], self.spacings[rod.role]
        return TopologyRatios(**values)


def fit_sightings(
    alphas: np.ndarray,
    uv_px: np.ndarray,
    hidden: np.ndarray,
    layout: Layout = DEFAULT_LAYOUT,
    ransac_px: float = 3.0,
) -> SightingsFit:
    """Strokes, spacings and the rod-plane homography from M rod positions.

    Parameters
    ----------
    alphas : (M,) α of every controlled rod at each position (all rods move together).
    uv_px : (M, 11, 2) undistorted pixels of the controlled foosmen, METHOD §3 order.
    hidden : (M, 11) bool, sightings to leave out (partly hidden blobs).
    """
    alphas = np.asarray(alphas, float)
    uv = np.asarray(uv_px, float)
    hidden = np.asarray(hidden, bool) | ~np.all(np.isfinite(uv), axis=-1)
    sl = controlled_slices(layout)
    strokes: dict[str, float] = {}
    spacings: dict[str, float] = {}
    spans: dict[str, float] = {}
    order = np.argsort(alphas)

    # 1. cross-ratios between any two positions, over the men seen at both ----------
    for rod in layout.controlled:
        if rod.n_men < 2:
            continue
        seen = ~hidden[:, sl[rod.role]]  # (M, n)
        usable = [m for m in order if seen[m].sum() >= 2]
        if (~seen).any():
            # Something hid part of this rod somewhere (a wall, in an oblique view): the
            # sightings against the walls may be partly hidden too, just less than the
            # tests catch. Keep to the positions away from the walls.
            inner = [m for m in usable if 0.0 < alphas[m] < 1.0]
            if len(inner) >= 2 and alphas[inner[-1]] - alphas[inner[0]] >= MIN_ALPHA_SPAN:
                usable = inner
        rhos, weights, span = _cross_ratio_rhos(alphas, uv[:, sl[rod.role]], seen, usable)
        if not rhos:  # a hand or the walls hid the rod's men at the far positions: nearer ones
            rhos, weights, span = _cross_ratio_rhos(
                alphas, uv[:, sl[rod.role]], seen, usable, SHORT_ALPHA_SPAN
            )
        if not rhos:
            where = ", ".join(f"{alphas[m]:g}" for m in sorted(usable, key=lambda m: alphas[m])) or "none"
            raise CalibrationError(
                f"the {rod.role} rod was never seen with two of its foosmen at two positions at least "
                f"{SHORT_ALPHA_SPAN:g} apart in α (seen so at α = {where} of {len(alphas)} positions; "
                f"{int(seen.sum())} of its {seen.size} sightings whole): something hides its foosmen "
                "(a hand, the walls in a very low view), or they are hard to tell from what is around "
                "them (a team colour close to the walls' or the field's, dim light); clear the table, "
                "raise the camera or light the table"
            )
        rho = float(np.average(rhos, weights=weights))
        strokes[rod.role], spacings[rod.role] = stroke_spacing_from_rho(rho, rod.n_men)
        spans[rod.role] = span

    # 2. the rod-plane homography from every visible multi-man sighting --------------
    src, dst = [], []
    for rod in layout.controlled:
        if rod.n_men < 2:
            continue
        for m in range(len(alphas)):
            y = men_y(alphas[m], strokes[rod.role], spacings[rod.role], rod.n_men)
            for j in range(rod.n_men):
                if not hidden[m, sl[rod.role].start + j]:
                    src.append((rod.index, y[j]))
                    dst.append(uv[m, sl[rod.role].start + j])
    src_a, dst_a = np.asarray(src, float), np.asarray(dst, float)
    if len(src_a) < 8:
        raise CalibrationError(f"only {len(src_a)} foosman sightings fit the rods; need at least 8")
    H, inl = cv2.findHomography(src_a, dst_a, cv2.RANSAC, ransac_px)
    if H is None:
        raise CalibrationError("no rod-plane homography fits the foosmen; check their identification")
    inl = inl.ravel().astype(bool)
    H, _ = cv2.findHomography(src_a[inl], dst_a[inl], 0)
    proj = cv2.perspectiveTransform(src_a[inl][None], H)[0]
    rms = float(np.sqrt(np.mean(np.sum((proj - dst_a[inl]) ** 2, axis=1))))

    # 3. single-man rods (the keeper): Y = α s + δ by least squares ---------------------
    Hinv = np.linalg.inv(H)
    for rod in layout.controlled:
        if rod.n_men != 1:
            continue
        k = sl[rod.role].start
        seen = ~hidden[:, k]
        if len(np.unique(alphas[seen])) < 2:
            found = int(np.isfinite(uv[:, k]).all(axis=1).sum())
            raise CalibrationError(
                f"the {rod.role} was seen whole at fewer than two positions (found at {found} of "
                f"{len(alphas)}, but at the others partly hidden or touching scenery of the team's "
                "colour): something hides it (a hand, a wall in a low view), or it lies against a "
                "wall, bumper or handle of its own colour; clear the table, raise the camera or light "
                "the table"
            )
        y = cv2.perspectiveTransform(uv[seen, k][None], Hinv)[0][:, 1]
        A = np.column_stack([alphas[seen], np.ones(int(seen.sum()))])
        (s_k, d_k), *_ = np.linalg.lstsq(A, y, rcond=None)
        strokes[rod.role], spacings[rod.role] = float(s_k), float(d_k)
        spans[rod.role] = float(np.ptp(alphas[seen]))

    # 4. virtual L and R images -------------------------------------------------------
    virt = []
    for a in (0.0, 1.0):
        pts = []
        for rod in layout.controlled:
            y = men_y(a, strokes[rod.role], spacings[rod.role], rod.n_men)
            pts += [(rod.index, yj) for yj in y]
        virt.append(cv2.perspectiveTransform(np.asarray(pts, float)[None], H)[0])
    return SightingsFit(strokes, spacings, H, virt[0], virt[1], spans, rms, int(inl.sum()))


def off_track(
    alphas: np.ndarray,
    uv_px: np.ndarray,
    skip: np.ndarray,
    layout: Layout = DEFAULT_LAYOUT,
    tol_of_spacing: float = 0.2,
    min_tol_px: float = 4.0,
) -> np.ndarray:
    """Sightings off their foosman's track: (M, 11) bool, True where a sighting is not where
    the same foosman's other sightings put it.

    A rod is rigid and slides along its axis, and α is linear in the slide (METHOD §3, eq. 2),
    so each foosman's undistorted image moves along one line as a 1-D projective function of
    α: ``(u, v) = (a α + b) / (c α + 1)`` (5 parameters). A sighting far from the function
    that the foosman's other sightings agree on is a misidentification (another blob of the
    team colour taken for it at that position: a bumper, a handle, a hand), which would bias
    the cross-ratios, the keeper's stroke, f and the pose. Tested per foosman seen at four
    positions at least (``skip`` False), by the most agreeing triple of positions; the
    tolerance is ``tol_of_spacing`` of the median image spacing of neighbouring men (at
    least ``min_tol_px``): a wrong blob is usually a spacing or more away, the track's own
    error (residual distortion, blob noise) far less.
    """
    alphas = np.asarray(alphas, float)
    uv = np.asarray(uv_px, float)
    skip = np.asarray(skip, bool) | ~np.all(np.isfinite(uv), axis=-1)
    out = np.zeros(skip.shape, bool)
    gaps = []
    sl = controlled_slices(layout)
    for rod in layout.controlled:
        if rod.n_men < 2:
            continue
        pts = uv[:, sl[rod.role]]
        ok = ~skip[:, sl[rod.role]]
        d = np.linalg.norm(np.diff(pts, axis=1), axis=-1)[ok[:, 1:] & ok[:, :-1]]
        gaps.extend(d.tolist())
    if not gaps:
        return out
    tol = max(min_tol_px, tol_of_spacing * float(np.median(gaps)))
    for k in range(uv.shape[1]):
        rows = np.flatnonzero(~skip[:, k])
        if len(rows) < 4 or len(np.unique(alphas[rows])) < 4:
            continue
        a, p = alphas[rows], uv[rows, k]
        best, best_err = None, np.inf
        for tri in itertools.combinations(range(len(rows)), 3):
            if len(np.unique(a[list(tri)])) < 3:
                continue
            res = _track_residuals(a, p, list(tri))
            inl = res <= tol
            err = float(np.sum(np.minimum(res, tol)))
            if best is None or inl.sum() > best.sum() or (inl.sum() == best.sum() and err < best_err):
                best, best_err = inl, err
        if best is None or best.sum() < max(3, (len(rows) + 1) // 2):
            continue  # no majority agrees on a track: leave the sightings to the later tests
        res = _track_residuals(a, p, list(np.flatnonzero(best)))
        out[rows[res > tol], k] = True
    return out


def _track_residuals(alphas: np.ndarray, uv: np.ndarray, fit_rows: list[int]) -> np.ndarray:
    """Pixel distances of every sighting from the 1-D projective track α ↦ (u, v) fitted to
    ``fit_rows`` by linear least squares (``a α + b − c α u = u`` and the same in v)."""
    res = np.linalg.norm(track_at(alphas[fit_rows], uv[fit_rows], alphas) - uv, axis=1)
    return np.where(np.isfinite(res), res, np.inf)


def track_at(alphas: np.ndarray, uv: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Where one foosman is at the rod positions ``at`` (K,), from its pixels ``uv`` (M, 2)
    at ``alphas`` (M,): the 1-D projective track α ↦ (u, v) of :func:`off_track` fitted by
    linear least squares (``a α + b − c α u = u``, the same in v); M ≥ 3 distinct α. NaN
    where the track is undefined."""
    alphas, uv, at = np.asarray(alphas, float), np.asarray(uv, float), np.asarray(at, float)
    c0 = uv.mean(axis=0)
    sc = float(np.max(np.ptp(uv, axis=0))) or 1.0
    qa = (uv - c0) / sc
    a = alphas
    z = np.zeros_like(a)
    o = np.ones_like(a)
    A = np.vstack(
        [np.column_stack([a, o, z, z, -a * qa[:, 0]]), np.column_stack([z, z, a, o, -a * qa[:, 1]])]
    )
    b = np.concatenate([qa[:, 0], qa[:, 1]])
    (a1, b1, a2, b2, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    den = c * at + 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        pred = np.column_stack([(a1 * at + b1) / den, (a2 * at + b2) / den]) * sc + c0
    return np.where(np.isfinite(pred), pred, np.nan)


def _cross_ratio_rhos(
    alphas: np.ndarray,
    uv_px: np.ndarray,
    seen: np.ndarray,
    usable: list[int],
    min_span: float = MIN_ALPHA_SPAN,
) -> tuple[list[float], list[float], float]:
    """``δ/s`` of one rod from every pair of positions and pair of men seen at both.

    Men j and j + k at positions α_a < α_b (the rod moved by ``Δ = (α_b − α_a) s``) have
    the cross-ratio ``Δ² / ((Δ − kδ)(Δ + kδ))`` (eq. 10–11 with ``s`` → ``Δ``, men j, j + k):
    ``δ/Δ = sqrt(1 − 1/Cr) / k`` and ``δ/s = (α_b − α_a) δ/Δ``. The coordinates are taken
    along one line fitted to every sighting of the rod (all lie on one line in 3-D, so on
    one line in the undistorted image). Weights ``(k (α_b − α_a))²``: the error of ``δ/s``
    from one quadruple shrinks roughly like ``1/(k Δα)``.
    """
    pts = uv_px[seen]
    if len(pts) < 2:  # never seen (a team colour the blobs missed): no line, no ratio
        return [], [], 0.0
    centroid, direction = line_fit(pts)
    t = (uv_px - centroid) @ direction  # (M, n), NaN where unseen
    rhos, weights, widest = [], [], 0.0
    for ia, a in enumerate(usable):
        for b in usable[ia + 1 :]:
            span = abs(alphas[b] - alphas[a])
            if span < min_span:
                continue
            lo, hi = (a, b) if alphas[a] < alphas[b] else (b, a)
            both = np.nonzero(seen[lo] & seen[hi])[0]
            for i, j in ((i, j) for i in both for j in both if j > i):
                cr = signed_cross_ratio(t[lo, i], t[lo, j], t[hi, i], t[hi, j])
                if not np.isfinite(cr) or cr == 0.0:
                    continue
                k = int(j - i)
                rhos.append(span * spacing_over_stroke(cr, k))
                weights.append((k * span) ** 2)
                widest = max(widest, span)
    return rhos, weights, widest


def centred_keeper(
    camera_K: np.ndarray,
    rvec: np.ndarray,
    tvec: np.ndarray,
    alphas: np.ndarray,
    uv_px: np.ndarray,
    z0_dw: float,
    span_dw: float,
    tol_dw: float = 0.002,
) -> tuple[float, float, float] | None:
    """Keeper stroke from its sightings, at the blob depth that centres it (invariant 6).

    A foosman's blob centroid is not on the rod axis, and how far below it sits depends
    on how much of the body the rod hides from this camera: the keeper's may differ from
    the other rods'. Back-projected onto the wrong plane, its stroke scales by the depth
    error. Invariant 6 says the stroke is centred between the stoppers (``δ_k = (1 − s_k)/2``),
    so the right depth is the one where the fitted ``Y = α s_k + δ_k`` is centred.

    ``uv_px`` (M, 2) undistorted keeper pixels at ``alphas`` (M,); the pose maps table
    (d_w) to camera. Searches depths within ``z0_dw ± span_dw``. Returns
    ``(s_k, δ_k, z_dw)``, or None when no depth centres the stroke. A stroke already
    centred within ``tol_dw`` at ``z0_dw`` is kept: seen from straight above (camera over
    the middle of the table), centring hardly depends on depth and would only add noise.
    """
    from scipy.optimize import brentq

    from foosworld.camera import Camera

    cam = Camera(float(camera_K[0, 0]), (float(camera_K[0, 2]), float(camera_K[1, 2])), 0.0, rvec, tvec)
    A = np.column_stack([alphas, np.ones(len(alphas))])

    def fit(z: float) -> tuple[float, float]:
        y = cam.backproject_to_plane(uv_px, z)[:, 1]
        (s, d), *_ = np.linalg.lstsq(A, y, rcond=None)
        return float(s), float(d)

    def off_centre(z: float) -> float:
        s, d = fit(z)
        return d + 0.5 * s - 0.5

    if abs(off_centre(z0_dw)) <= tol_dw:
        s0, d0 = fit(z0_dw)
        return s0, d0, z0_dw
    lo, hi = z0_dw - span_dw, z0_dw + span_dw
    if off_centre(lo) * off_centre(hi) > 0:
        return None
    z = brentq(off_centre, lo, hi, xtol=1e-6)
    s, d = fit(z)
    return s, d, float(z)
