"""Focal length and table length from world rectangles (METHOD §6, eq. 7–9, 15–16).

For two non-keeper rods i < j, the first foosman of each at α = 0 lies at Y = 0 and the last
at α = 1 at Y = d_w (eq. 12), so the four form a world rectangle of width ``(j − i) d_r`` and
height ``d_w``. Eq. 7–9 give f² per rectangle; eq. 16, generalised to that width, gives
``((j − i) d_r / d_w)² = (n_wᵀωn_w)/(n_hᵀωn_h)`` and eq. 15 ``d_l = 7 d_r``.

f is the weak link (METHOD §8): one plane with unknown aspect gives one constraint on f, and
it degenerates for a perpendicular camera and for a tilt about an axis parallel to a table
edge. So every estimate carries a Monte-Carlo standard deviation for the stated pixel noise
and ``focal_observable`` is False, with a ``reason``, whenever it cannot be trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from foosworld.geometry import rectangle_aspect_sq, rectangle_focal, rectangle_vectors
from foosworld.topology import DEFAULT_LAYOUT, Layout


@dataclass(frozen=True)
class RectangleEstimate:
    """One world rectangle between rods ``rods = (i, j)`` (rod indices along X)."""

    rods: tuple[int, int]
    f_px: float  # NaN when eq. 9 has no positive solution for the observed corners
    f_std_px: float  # Monte-Carlo, over the samples where f² > 0
    valid_fraction: float  # share of noisy samples with f² > 0
    conditioning: float  # |r1z r2z| (see geometry.RectangleFocal)
    perspective: tuple[float, float]  # (|n_w3|, |n_h3|): 0 = that edge direction shows none
    perspective_std: tuple[float, float]
    d_l: float  # eq. 15–16 with the focal length used for d_l


@dataclass(frozen=True)
class FocalEstimate:
    """Result of :func:`estimate_focal`.

    ``f_px``/``f_std_px``: combined estimate and its Monte-Carlo std (NaN when there is no
    estimate). ``focal_observable``: f is trustworthy (relative std ≤ the threshold);
    ``reason`` says why not otherwise. ``d_l``/``d_l_std`` in d_w, computed with
    ``d_l_focal`` ∈ {"estimated", "known", "none"} ("none": image aspect ratio, valid only
    without perspective); ``d_l_observable`` says whether that was legitimate.
    """

    f_px: float
    f_std_px: float
    focal_observable: bool
    reason: str
    d_l: float
    d_l_std: float
    d_l_observable: bool
    d_l_focal: str
    rectangles: tuple[RectangleEstimate, ...]

    @property
    def f_rel_std(self) -> float:
        return self.f_std_px / self.f_px if self.f_px > 0 else math.inf


def _robust_std(x: np.ndarray) -> float:
    if len(x) < 3:
        return math.inf
    q16, q84 = np.percentile(x, [15.87, 84.13])
    return float((q84 - q16) / 2.0)


def rectangle_corners(
    uv_L_px: np.ndarray, uv_R_px: np.ndarray, layout: Layout = DEFAULT_LAYOUT
) -> list[tuple[tuple[int, int], np.ndarray]]:
    """Image quadrilaterals of all rod-pair rectangles → list of ((i, j), corners (4, 2)).

    Corner order as :func:`foosworld.geometry.rectangle_vectors`: m1 = rod i at Y = 0 (first
    man, L), m2 = rod j at Y = 0, m3 = rod i at Y = d_w (last man, R), m4 = rod j at Y = d_w.
    Works on (..., 11, 2) stacks too (corners then (..., 4, 2)).
    """
    first, last, start = {}, {}, 0
    for rod in layout.controlled:
        if rod.role != "keeper":
            first[rod.index] = start
            last[rod.index] = start + rod.n_men - 1
        start += rod.n_men
    idx = sorted(first)
    out = []
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            i, j = idx[a], idx[b]
            m = np.stack(
                [
                    uv_L_px[..., first[i], :],
                    uv_L_px[..., first[j], :],
                    uv_R_px[..., last[i], :],
                    uv_R_px[..., last[j], :],
                ],
                axis=-2,
            )
            out.append(((i, j), m))
    return out


def _f2_and_vectors(m: np.ndarray, pp: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, float]:
    r = rectangle_focal(m, pp)
    return r.f2_px2, r.n_w, r.n_h, r.conditioning


def _d_l(n_w: np.ndarray, n_h: np.ndarray, f_px: float | None, width_rods: int, n_rods: int) -> float:
    # eq. 16 generalised: ((j − i) d_r)² = aspect², eq. 15: d_l = (n_rods − 1) d_r.
    return (n_rods - 1) * math.sqrt(rectangle_aspect_sq(n_w, n_h, f_px)) / width_rods


def estimate_focal(
    uv_L_px: np.ndarray,
    uv_R_px: np.ndarray,
    principal_point_px: tuple[float, float] | np.ndarray,
    *,
    layout: Layout = DEFAULT_LAYOUT,
    noise_px: float = 0.3,
    n_samples: int = 400,
    rel_std_max: float = 0.03,
    known_focal_px: float | None = None,
    rng: np.random.Generator | None = None,
) -> FocalEstimate:
    """f (eq. 7–9) and d_l (eq. 15–16) from undistorted L and R foosmen pixels, (11, 2) each.

    Rectangles from every pair of non-keeper rods are combined by an inverse-variance
    weighted mean of their f's; the variances, the combined std and d_l's std come from
    ``n_samples`` Monte-Carlo perturbations of all pixels by ``noise_px`` (isotropic Gaussian).
    ``known_focal_px`` skips nothing but is used for d_l (and reported next to the estimate).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    pp = np.asarray(principal_point_px, dtype=float)
    uv_L = np.asarray(uv_L_px, dtype=float)
    uv_R = np.asarray(uv_R_px, dtype=float)
    n_rods = layout.n_rods
    rects = rectangle_corners(uv_L, uv_R, layout)
    if not rects:
        raise ValueError("the layout has fewer than two non-keeper controlled rods; no rectangle")

    noisy_L = uv_L + rng.normal(0.0, noise_px, (n_samples, *uv_L.shape))
    noisy_R = uv_R + rng.normal(0.0, noise_px, (n_samples, *uv_R.shape))
    noisy_rects = rectangle_corners(noisy_L, noisy_R, layout)

    nominal = []
    samples_f2 = np.empty((n_samples, len(rects)))
    samples_n = np.empty((n_samples, len(rects), 2, 3))
    for r, ((_rods, m), (_, mn)) in enumerate(zip(rects, noisy_rects, strict=True)):
        nominal.append(_f2_and_vectors(m, pp))
        for s in range(n_samples):
            n_w, n_h = rectangle_vectors(mn[s], pp)
            den = n_w[2] * n_h[2]
            samples_f2[s, r] = -(n_w[:2] @ n_h[:2]) / den if den != 0 else np.nan
            samples_n[s, r, 0], samples_n[s, r, 1] = n_w, n_h

    with np.errstate(invalid="ignore"):
        samples_f = np.sqrt(np.where(samples_f2 > 0, samples_f2, np.nan))
    valid = np.isfinite(samples_f)
    f_r = np.array([math.sqrt(f2) if np.isfinite(f2) and f2 > 0 else math.nan for f2, *_ in nominal])
    f_std_r = np.array([_robust_std(samples_f[valid[:, r], r]) for r in range(len(rects))])
    valid_frac = valid.mean(axis=0)

    usable = np.isfinite(f_r) & (valid_frac >= 0.97) & np.isfinite(f_std_r) & (f_std_r > 0)
    f_px, f_std, disagreement = math.nan, math.inf, 1.0
    if np.any(usable):
        w = np.where(usable, 1.0 / np.where(usable, f_std_r, 1.0) ** 2, 0.0)
        w /= w.sum()
        f_px = float(np.nansum(w * f_r))
        ok = np.all(valid[:, usable], axis=1)
        comb = np.nansum(np.where(usable, samples_f, 0.0) * w, axis=1)[ok]
        f_std = _robust_std(comb) if ok.mean() >= 0.97 else math.inf
        # The rectangles must agree within their noise: where they do not (eq. 12 off on this
        # table, blobs off their rods), the pixel noise does not describe the error. Scale
        # the std by the Birge ratio sqrt(χ² / dof) (the PDG's scale factor) when it is > 1.
        dof = int(usable.sum()) - 1
        if dof >= 1:
            chi2 = float(np.sum(((f_r[usable] - f_px) / f_std_r[usable]) ** 2))
            disagreement = math.sqrt(chi2 / dof)
            f_std *= max(1.0, disagreement)

    # Perspective per edge direction: |n3| and its noise.
    persp = np.abs(np.array([[n[0][2], n[1][2]] for _, n_w, n_h, _ in nominal for n in [(n_w, n_h)]]))
    persp_std = np.array(
        [[_robust_std(samples_n[:, r, 0, 2]), _robust_std(samples_n[:, r, 1, 2])] for r in range(len(rects))]
    )
    flat = persp < 3.0 * persp_std  # (R, 2): that edge direction shows no perspective
    no_perspective = bool(np.all(flat))
    one_edge = bool(np.all(flat[:, 0]) or np.all(flat[:, 1]))
    cond = np.array([c for *_, c in nominal])

    if no_perspective:
        reason = (
            "no perspective (camera perpendicular to the table): eq. 9 is undefined; "
            "give a known focal length if the ball height matters"
        )
    elif one_edge and not (np.any(usable) and f_std / f_px <= rel_std_max):
        axis = "X (across the rods)" if np.all(flat[:, 0]) else "Y (along the rods)"
        reason = (
            f"camera perpendicular, or tilted only about an axis parallel to the table's {axis} edge: that "
            "vanishing point is at infinity, so eq. 7 no longer depends on f; give a known "
            "focal length, or add off-plane features (calibration.refine)"
        )
    elif not np.any(usable):
        reason = (
            "eq. 9 has no stable positive solution for any rod rectangle: too little perspective "
            "(camera perpendicular, or tilted only about an axis parallel to a table edge)"
        )
    elif not f_std / f_px <= rel_std_max and disagreement > 1.0:
        reason = (
            f"the rod rectangles disagree: f = {f_px:.0f} ± {f_std:.0f} px ({100 * f_std / f_px:.1f} % > "
            f"{100 * rel_std_max:.0f} %), their spread {disagreement:.1f}× what {noise_px} px of pixel noise "
            "explains (the table's rods reach unequally far, eq. 12, or foosmen were taken off their rods)"
        )
    elif not f_std / f_px <= rel_std_max:
        reason = (
            f"ill-conditioned: f = {f_px:.0f} ± {f_std:.0f} px ({100 * f_std / f_px:.1f} % > "
            f"{100 * rel_std_max:.0f} %) for {noise_px} px pixel noise; conditioning "
            f"|r1z r2z| = {np.max(cond):.3g} (tilt about an axis near a table edge, or near-perpendicular)"
        )
    else:
        reason = ""
    observable = reason == ""

    if known_focal_px is not None:
        f_dl, d_l_focal, dl_ok = float(known_focal_px), "known", True
    elif observable:
        f_dl, d_l_focal, dl_ok = f_px, "estimated", True
    else:
        f_dl, d_l_focal, dl_ok = None, "none", no_perspective

    rect_out = []
    d_l_r = np.empty(len(rects))
    d_l_samples = np.empty((n_samples, len(rects)))
    for r, ((rods, _), (_f2, n_w, n_h, c)) in enumerate(zip(rects, nominal, strict=True)):
        width = rods[1] - rods[0]
        d_l_r[r] = _d_l(n_w, n_h, f_dl, width, n_rods)
        for s in range(n_samples):
            d_l_samples[s, r] = _d_l(samples_n[s, r, 0], samples_n[s, r, 1], f_dl, width, n_rods)
        rect_out.append(
            RectangleEstimate(
                rods=rods,
                f_px=float(f_r[r]),
                f_std_px=float(f_std_r[r]),
                valid_fraction=float(valid_frac[r]),
                conditioning=float(c),
                perspective=(float(persp[r, 0]), float(persp[r, 1])),
                perspective_std=(float(persp_std[r, 0]), float(persp_std[r, 1])),
                d_l=float(d_l_r[r]),
            )
        )
    # d_l: weight each rectangle by its own Monte-Carlo variance.
    dl_std_r = np.array([max(_robust_std(d_l_samples[:, r]), 1e-12) for r in range(len(rects))])
    wd = 1.0 / dl_std_r**2
    wd /= wd.sum()
    d_l = float(np.sum(wd * d_l_r))
    d_l_std = _robust_std(d_l_samples @ wd)
    return FocalEstimate(
        f_px=f_px,
        f_std_px=f_std,
        focal_observable=observable,
        reason=reason,
        d_l=d_l,
        d_l_std=d_l_std,
        d_l_observable=dl_ok,
        d_l_focal=d_l_focal,
        rectangles=tuple(rect_out),
    )
