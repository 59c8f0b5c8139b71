"""Topology ratios from the L and R images (METHOD §6, eq. 10–14, keeper by PnP).

Inputs are the *undistorted* pixel positions (11, 2) of the controlled foosmen in METHOD §3
order, once with every rod at its left wall (α = 0, the "L" image) and once at the right
(α = 1, "R").

Order of computation (nothing here needs f or d_l until the keeper):

1. multi-man rods: the cross-ratio of two foosmen A, B of one rod in L and R (eq. 10) gives
   ``s_i/d_w`` and ``δ_i/d_w`` (eq. 11–14), free of f, pose and d_l;
2. d_l from eq. 16 (:mod:`foosworld.calibration.focal`) — or not at all, see 3b;
3. keeper: (a) METHOD's way — PnP with the other ten foosmen (needs f and d_l), then
   back-project its L and R pixels onto the rod plane (:func:`keeper_from_pnp`); or (b)
   **Beyond** — the rod-plane homography from (rod index, Y) to pixels, fitted to the same ten
   foosmen, which needs neither f nor d_l (the unknown X scale d_r is absorbed by using rod
   indices) (:func:`keeper_from_homography`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from foosworld.calibration.pose import PoseEstimate, solve_pose
from foosworld.camera import Camera
from foosworld.errors import CalibrationError
from foosworld.geometry import collinearity_rms, line_coordinates, signed_cross_ratio
from foosworld.topology import DEFAULT_LAYOUT, ROLE_KEYS, Layout, TopologyRatios, controlled_slices


def cross_ratio_from_stroke(stroke: float, spacing: float, k: int = 1) -> float:
    """World cross-ratio of foosmen j and j+k in L and R (eq. 11): ``s² / ((s − kδ)(s + kδ))``."""
    return stroke**2 / ((stroke - k * spacing) * (stroke + k * spacing))


def spacing_over_stroke(cr: float, k: int = 1) -> float:
    """``δ/s`` from the cross-ratio of men j, j+k in L and R (eq. 11 solved, as in eq. 13).

    ``kδ/s = sqrt((Cr − 1)/Cr)``; evaluated as ``sqrt(1 − 1/Cr)``, which stays finite when
    ``s = kδ`` (Cr → ∞). ``s`` may be any move of the rod between the two images.
    """
    return math.sqrt(max(1.0 - 1.0 / cr, 0.0)) / k


def stroke_spacing_from_rho(rho: float, n_men: int) -> tuple[float, float]:
    """``(s_i/d_w, δ_i/d_w)`` from ``ρ = δ/s`` by eq. 12: ``s = (1 + (n − 1) ρ)⁻¹``, ``δ = ρ s``."""
    s = 1.0 / (1.0 + (n_men - 1) * rho)
    return s, rho * s


def stroke_spacing_from_cross_ratio(cr: float, n_men: int, k: int = 1) -> tuple[float, float]:
    """``(s_i/d_w, δ_i/d_w)`` from a rod's L/R cross-ratio (eq. 13, 14; generalised to men j, j+k)."""
    return stroke_spacing_from_rho(spacing_over_stroke(cr, k), n_men)


def _check_shapes(uv_L_px: np.ndarray, uv_R_px: np.ndarray, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    n = layout.n_controlled_men
    uv_L = np.asarray(uv_L_px, dtype=float)
    uv_R = np.asarray(uv_R_px, dtype=float)
    for name, a in (("L", uv_L), ("R", uv_R)):
        if a.shape != (n, 2):
            raise ValueError(f"{name} foosmen pixels must have shape ({n}, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise CalibrationError(f"{name} image: some controlled foosmen were not detected (NaN pixels)")
    return uv_L, uv_R


@dataclass(frozen=True)
class RodRatioEstimate:
    """Stroke and spacing of one multi-man rod from cross-ratios (eq. 10–14), in d_w.

    ``rho_pairs`` (P,): ``δ/s`` from each foosman pair (j, j + k); ``pair_k`` (P,) their k;
    ``cross_ratios`` (n − 1,): eq. 10 for each neighbour pair; ``collinearity_rms_px``: how far
    the rod's 2n image points are from one line (a check on detection and undistortion).
    """

    role: str
    n_men: int
    stroke: float
    spacing: float
    rho_pairs: np.ndarray
    pair_k: np.ndarray
    cross_ratios: np.ndarray
    collinearity_rms_px: float


def rod_ratios_from_cross_ratios(
    uv_L_px: np.ndarray, uv_R_px: np.ndarray, layout: Layout = DEFAULT_LAYOUT
) -> dict[str, RodRatioEstimate]:
    """Stroke/spacing of every controlled multi-man rod (eq. 10–14) → role → estimate.

    For men A = j, B = j + k of one rod, ``Cr(a_L, b_L, a_R, b_R)`` (signed eq. 1, i.e. eq. 10)
    gives ``kδ/s``; all pairs are combined by a mean of ``δ/s`` weighted by ``k²`` (the error
    of ``δ/s`` from a pair shrinks roughly like 1/k).
    """
    uv_L, uv_R = _check_shapes(uv_L_px, uv_R_px, layout)
    out = {}
    for rod in layout.controlled:
        if rod.n_men < 2:
            continue
        sl = controlled_slices(layout)[rod.role]
        pts = np.vstack([uv_L[sl], uv_R[sl]])
        t = line_coordinates(pts)
        tL, tR = t[: rod.n_men], t[rod.n_men :]
        rhos, ks, crs = [], [], []
        for a in range(rod.n_men):
            for b in range(a + 1, rod.n_men):
                cr = signed_cross_ratio(tL[a], tL[b], tR[a], tR[b])
                k = b - a
                rhos.append(spacing_over_stroke(cr, k))
                ks.append(k)
                if k == 1:
                    crs.append(cr)
        rho_arr, k_arr = np.array(rhos), np.array(ks)
        rho = float(np.sum(k_arr**2 * rho_arr) / np.sum(k_arr**2))
        s, spacing = stroke_spacing_from_rho(rho, rod.n_men)
        out[rod.role] = RodRatioEstimate(
            rod.role, rod.n_men, s, spacing, rho_arr, k_arr, np.array(crs), collinearity_rms(pts)
        )
    return out


def rod_plane_points(
    rods: dict[str, RodRatioEstimate], layout: Layout = DEFAULT_LAYOUT, d_r: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rod-plane coordinates of the multi-man rods' foosmen at α = 0 and α = 1.

    Returns ``(xy_L, xy_R, index)``: (M, 2) each and the (M,) indices of those foosmen in the
    (11,) controlled order. X is ``rod_index · d_r`` (``d_r=None``: in units of d_r, i.e.
    the rod index), Y in d_w (METHOD §3).
    """
    sl = controlled_slices(layout)
    xy_L, xy_R, idx = [], [], []
    for rod in layout.controlled:
        if rod.role not in rods:
            continue
        est = rods[rod.role]
        x = rod.index * (1.0 if d_r is None else d_r)
        j = np.arange(rod.n_men)
        y0 = j * est.spacing
        xy_L.append(np.column_stack([np.full(rod.n_men, x), y0]))
        xy_R.append(np.column_stack([np.full(rod.n_men, x), y0 + est.stroke]))
        idx.append(np.arange(sl[rod.role].start, sl[rod.role].stop))
    return np.vstack(xy_L), np.vstack(xy_R), np.concatenate(idx)


@dataclass(frozen=True)
class KeeperEstimate:
    """Keeper stroke ``s_k`` and stopper distance ``δ_k`` (d_w), back-projected.

    ``y_L``, ``y_R``: the keeper's Y at α = 0 and 1; ``s_k = |y_R − y_L|``, ``δ_k = y_L``
    (METHOD §6). ``centring_error`` = ``y_L + y_R − 1``, zero if the stroke is centred
    (``d_w = s_k + 2 δ_k``) as the invariant says. ``pose`` is set by the PnP method.
    """

    s_k: float
    delta_k: float
    y_L: float
    y_R: float
    method: str
    pose: PoseEstimate | None = None

    @property
    def centring_error(self) -> float:
        return self.y_L + self.y_R - 1.0


def _keeper_index(layout: Layout) -> int:
    sl = controlled_slices(layout)
    if "keeper" not in sl or sl["keeper"].stop - sl["keeper"].start != 1:
        raise CalibrationError("keeper back-projection needs a one-man controlled keeper rod")
    return sl["keeper"].start


def keeper_from_homography(
    uv_L_px: np.ndarray,
    uv_R_px: np.ndarray,
    rods: dict[str, RodRatioEstimate],
    layout: Layout = DEFAULT_LAYOUT,
) -> KeeperEstimate:
    """Keeper ratios via the rod-plane homography (rod index, Y) → pixel (**Beyond**).

    Fitted (least squares) to the L and R positions of the multi-man rods' foosmen; needs
    neither f nor d_l. Then the keeper's pixels are mapped back to the plane.
    """
    uv_L, uv_R = _check_shapes(uv_L_px, uv_R_px, layout)
    xy_L, xy_R, idx = rod_plane_points(rods, layout)
    src = np.vstack([xy_L, xy_R])
    dst = np.vstack([uv_L[idx], uv_R[idx]])
    H, _ = cv2.findHomography(src, dst, 0)
    if H is None:
        raise CalibrationError("rod-plane homography failed; are the foosmen on two rods collinear?")
    k = _keeper_index(layout)
    back = cv2.perspectiveTransform(np.array([[uv_L[k], uv_R[k]]]), np.linalg.inv(H))[0]
    y_L, y_R = float(back[0, 1]), float(back[1, 1])
    return KeeperEstimate(abs(y_R - y_L), y_L, y_L, y_R, "homography")


def keeper_from_pnp(
    uv_L_px: np.ndarray,
    uv_R_px: np.ndarray,
    rods: dict[str, RodRatioEstimate],
    d_l: float,
    K: np.ndarray,
    layout: Layout = DEFAULT_LAYOUT,
) -> KeeperEstimate:
    """Keeper ratios by PnP with the other ten foosmen, then back-projection (METHOD §6).

    ``K`` (3, 3) intrinsics; ``d_l`` in d_w (eq. 15: ``d_r = d_l / 7``, for the default
    eight-rod layout ``d_r = d_l / (n_rods − 1)``).
    """
    uv_L, uv_R = _check_shapes(uv_L_px, uv_R_px, layout)
    d_r = d_l / (layout.n_rods - 1)
    xy_L, xy_R, idx = rod_plane_points(rods, layout, d_r=d_r)
    xyz = np.column_stack([np.vstack([xy_L, xy_R]), np.zeros(2 * len(idx))])
    pose = solve_pose(xyz, np.vstack([uv_L[idx], uv_R[idx]]), K)
    cam = Camera(float(K[0, 0]), (float(K[0, 2]), float(K[1, 2])), 0.0, pose.rvec, pose.tvec)
    k = _keeper_index(layout)
    back = cam.backproject_to_plane(np.vstack([uv_L[k], uv_R[k]]), 0.0)
    y_L, y_R = float(back[0, 1]), float(back[1, 1])
    return KeeperEstimate(abs(y_R - y_L), y_L, y_L, y_R, "pnp", pose)


@dataclass(frozen=True)
class RatiosEstimate:
    """All topology ratios: ``ratios`` (:class:`TopologyRatios`, d_w), plus how they were got."""

    ratios: TopologyRatios
    rods: dict[str, RodRatioEstimate]
    keeper: KeeperEstimate
    notes: tuple[str, ...] = field(default_factory=tuple)


def estimate_ratios(
    uv_L_px: np.ndarray,
    uv_R_px: np.ndarray,
    *,
    d_l: float,
    K: np.ndarray | None = None,
    layout: Layout = DEFAULT_LAYOUT,
    keeper_method: str | None = None,
) -> RatiosEstimate:
    """Every ratio from L/R undistorted pixels (11, 2) each (METHOD §6, eq. 10–14).

    ``keeper_method``: ``"pnp"`` (METHOD; needs ``K``), ``"homography"`` (f-free), or
    ``None``: PnP when ``K`` is given, else the homography.
    """
    rods = rod_ratios_from_cross_ratios(uv_L_px, uv_R_px, layout)
    method = keeper_method or ("pnp" if K is not None else "homography")
    if method == "pnp":
        if K is None:
            raise ValueError("keeper_method='pnp' needs the intrinsics K")
        keeper = keeper_from_pnp(uv_L_px, uv_R_px, rods, d_l, K, layout)
    elif method == "homography":
        keeper = keeper_from_homography(uv_L_px, uv_R_px, rods, layout)
    else:
        raise ValueError(f"unknown keeper_method {keeper_method!r}; use 'pnp' or 'homography'")
    values = {"d_l": float(d_l), "s_k": keeper.s_k, "delta_k": keeper.delta_k}
    for role, est in rods.items():
        key = ROLE_KEYS[role]
        values[f"s_{key}"] = est.stroke
        values[f"delta_{key}"] = est.spacing
    missing = [k for k in TopologyRatios.KEYS if k not in values]
    if missing:
        raise CalibrationError(f"layout gives no estimate for {missing}")
    notes = []
    if abs(keeper.centring_error) > 0.01:
        notes.append(
            f"keeper stroke not centred: y_L + y_R − 1 = {keeper.centring_error:+.4f} d_w "
            "(invariant 6 expects 0; check the keeper detection or d_l)"
        )
    return RatiosEstimate(TopologyRatios(**values), rods, keeper, tuple(notes))
