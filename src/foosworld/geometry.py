"""Projective and metric geometry used by calibration (METHOD §5–6).

Pure functions of arrays. Pixels are OpenCV pixels (``u`` right, ``v`` down).

Contents
--------
* :func:`cross_ratio`, :func:`signed_cross_ratio`, :func:`homogeneous_cross_ratio` — eq. 1
  of 2-D points, of 1-D positions (and eq. 10 with the L/R order), of 1-D homogeneous points.
* :func:`line_fit`, :func:`collinearity_rms` — total-least-squares line through points.
* :func:`fit_circle_taubin`, :func:`fit_circle` — Taubin algebraic fit, refined by a
  Levenberg–Marquardt geometric fit (METHOD §6, distortion); :func:`fit_circle_kasa`, the
  cheap algebraic fit for closed outlines (the ball's contour, METHOD §5). Circles are carried in the
  *generalised* algebraic form ``A |x|² + B·x + C = 0``, which stays well conditioned as an arc
  straightens into a line (``A → 0``); :class:`CircleFit` also gives centre and radius.
* :func:`rectangle_focal` — eq. 7–9: f² from the image of a world rectangle, with a
  conditioning measure; :func:`rectangle_aspect_sq` — eq. 16.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import leastsq

# --------------------------------------------------------------------------------------
# Cross-ratio and collinearity


def line_fit(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line through points (N, 2), N ≥ 2 → (centroid (2,), unit direction (2,)).

    The direction is the first right singular vector of the centred points.
    """
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    centroid = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centroid, full_matrices=False)
    return centroid, vt[0]


def collinearity_rms(pts: np.ndarray) -> float:
    """RMS perpendicular distance of points (N, 2) from their best-fit line (same unit as pts)."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        return 0.0
    centroid, direction = line_fit(pts)
    normal = np.array([-direction[1], direction[0]])
    return float(np.sqrt(np.mean(((pts - centroid) @ normal) ** 2)))


def line_coordinates(pts: np.ndarray) -> np.ndarray:
    """Signed 1-D coordinates (N,) of points (N, 2) along their best-fit line.

    The sign convention makes the first point's coordinate not larger than the last's.
    """
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    centroid, direction = line_fit(pts)
    t = (pts - centroid) @ direction
    return t if t[0] <= t[-1] else -t


def signed_cross_ratio(a: float, b: float, c: float, d: float) -> float:
    """Eq. 1 with *signed* 1-D coordinates: ``(c − a)(d − b) / ((c − b)(d − a))``.

    Signed distances keep the cross-ratio a projective invariant also when points are not
    in the order A < B < C < D (e.g. a stroke shorter than the spacing, eq. 11 with
    ``s < δ``), where eq. 1's absolute values would fold two configurations together.
    """
    return float((c - a) * (d - b) / ((c - b) * (d - a)))


def cross_ratio(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
    """``Cr = (AC·BD)/(BC·AD)`` of four collinear 2-D points (2,) each (METHOD §5, eq. 1).

    Distances are signed along the line from A to D (:func:`signed_cross_ratio`), so the
    points may come in any order; for A < B < C < D this is eq. 1 exactly. Four equally
    spaced points give 4/3 under any homography.
    """
    a, b, c, d = (np.asarray(p, dtype=float) for p in (a, b, c, d))
    u = (d - a) / np.linalg.norm(d - a)
    ta, tb, tc, td = (float((p - a) @ u) for p in (a, b, c, d))
    return signed_cross_ratio(ta, tb, tc, td)


def homogeneous_cross_ratio(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
    """Eq. 1 of four 1-D homogeneous points ``(t, w)`` (2,) each; ``inf`` when BC or AD vanishes.

    With ``w = 1`` this is :func:`signed_cross_ratio` of the positions ``t``; ``w = 0`` is
    the point at infinity (e.g. a vanishing point seen along its line).
    """
    den = _det2(b, c) * _det2(a, d)
    if den == 0:
        return np.inf
    return _det2(a, c) * _det2(b, d) / den


def _det2(x: np.ndarray, y: np.ndarray) -> float:
    return float(x[0] * y[1] - x[1] * y[0])


# --------------------------------------------------------------------------------------
# Circles


@dataclass(frozen=True)
class CircleFit:
    """A circle (or, in the limit, a line) fitted to pixel points.

    ``coeffs`` = (A, B_u, B_v, C) of ``A(u² + v²) + B_u u + B_v v + C = 0`` in pixel
    coordinates, normalised so that ``|B|² − 4AC = 1``; a straight line has ``A = 0``.
    ``rms_px`` is the RMS geometric distance of the points from the curve, ``sigma_px`` the
    same with the degrees of freedom taken off. ``cov_unit`` is the (4, 4) Gauss–Newton
    covariance of ``coeffs`` for a point noise of 1 px; :attr:`cov` scales it by ``sigma_px²``.
    """

    coeffs: np.ndarray
    rms_px: float
    n_points: int
    cov_unit: np.ndarray
    sigma_px: float

    @property
    def cov(self) -> np.ndarray:
        return self.cov_unit * self.sigma_px**2

    @property
    def center_px(self) -> np.ndarray:
        A, bu, bv, _ = self.coeffs
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.array([-bu / (2 * A), -bv / (2 * A)])

    @property
    def radius_px(self) -> float:
        # With |B|² − 4AC = 1, r = 1 / (2|A|).
        A = self.coeffs[0]
        return math.inf if A == 0 else float(1.0 / (2.0 * abs(A)))

    @property
    def cu_cv_cr(self) -> tuple[float, float, float]:
        c = self.center_px
        return float(c[0]), float(c[1]), self.radius_px

    def coeffs_about(self, origin_px: np.ndarray) -> np.ndarray:
        """Coefficients (A, B_u, B_v, C) (4,) of the same curve in coordinates ``x − origin``."""
        return shift_coeffs(self.coeffs, origin_px)


def shift_coeffs(coeffs: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Re-express ``A|x|² + B·x + C = 0`` in coordinates ``y = x − origin`` → (4,)."""
    A, bu, bv, C = np.asarray(coeffs, dtype=float)
    o = np.asarray(origin, dtype=float)
    B = np.array([bu, bv])
    B2 = B + 2.0 * A * o
    C2 = A * (o @ o) + B @ o + C
    return np.array([A, B2[0], B2[1], C2])


def _normalise(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    mean = pts.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1))))
    if scale == 0:
        raise ValueError("all points coincide; cannot fit a circle")
    return (pts - mean) / scale, mean, scale


def _denormalise(coeffs: np.ndarray, mean: np.ndarray, scale: float) -> np.ndarray:
    """Coefficients in ``y = (x − mean)/scale`` → coefficients in x (unnormalised)."""
    a, bu, bv, c = coeffs
    # a|y|² + b·y + c with y = (x − m)/s  ⇒  (a/s²)|x − m|² + (b/s)·(x − m) + c
    return shift_coeffs(np.array([a / scale**2, bu / scale, bv / scale, c]), -mean)


def _unit_discriminant(coeffs: np.ndarray) -> np.ndarray:
    A, bu, bv, C = coeffs
    disc = bu * bu + bv * bv - 4 * A * C
    if disc <= 0:
        raise ValueError("degenerate conic: |B|² − 4AC ≤ 0 (not a real circle)")
    out = coeffs / math.sqrt(disc)
    # Fix the overall sign so that B points consistently (C ≥ 0 unless C ≈ 0).
    return -out if out[3] < 0 else out


def _taubin_normalised(y: np.ndarray) -> np.ndarray:
    """Taubin's fit of centred points ``y`` (N, 2) scaled to unit mean ``|y|²`` → (4,).

    On such points the Taubin normalisation (the mean squared gradient of the algebraic
    distance is one) reads ``4A² + |B|² = 1`` and the best ``C`` is ``−A``; what is left is the
    smallest eigenvector of a symmetric 3×3 matrix. The result has ``|B|² − 4AC = 1``.
    """
    z = np.sum(y * y, axis=1)
    Z = np.column_stack([z - z.mean(), y])
    M = Z.T @ Z / len(y)
    D = np.array([2.0 * math.sqrt(z.mean()), 1.0, 1.0])  # N' = D², D = diag(2 sqrt(z̄), 1, 1)
    w, u = np.linalg.eigh(M / np.outer(D, D))
    if not np.all(np.isfinite(w)):
        raise ValueError("Taubin fit found no admissible circle")
    A, bu, bv = u[:, 0] / D
    return _unit_discriminant(np.array([A, bu, bv, -A * z.mean()]))


def fit_circle_taubin(pts_px: np.ndarray) -> np.ndarray:
    """Taubin's algebraic circle fit of points (N, 2), N ≥ 3 → coeffs (A, B_u, B_v, C) (4,).

    Minimises ``Σ (A z + B·x + C)²`` subject to the Taubin normalisation (the mean squared
    gradient of the algebraic distance equals one), on centred, scaled data
    (:func:`_taubin_normalised`). Normalised to ``|B|² − 4AC = 1``.
    """
    pts = np.asarray(pts_px, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        raise ValueError(f"a circle fit needs ≥ 3 points, got {len(pts)}")
    y, mean, scale = _normalise(pts)
    return _unit_discriminant(_denormalise(_taubin_normalised(y), mean, scale))


def fit_circle_kasa(pts_px: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Kåsa's algebraic circle fit of points (N, 2) → (centre (2,), radius, rms distance).

    Linear least squares on ``|x|² = 2 c·x + (r² − |c|²)`` (centred points): one small
    solve, no iteration, meant for closed outlines such as a ball's contour (METHOD §5).
    On a short arc it is biased towards smaller circles: :func:`fit_circle` is the fit for
    arcs (METHOD §6).
    """
    p = np.asarray(pts_px, dtype=float)
    m = p.mean(axis=0)
    q = p - m
    A = np.column_stack([q, np.ones(len(q))])
    b = np.sum(q * q, axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:2] / 2.0
    r = float(np.sqrt(max(sol[2] + c @ c, 1e-12)))
    rms = float(np.sqrt(np.mean((np.linalg.norm(q - c, axis=1) - r) ** 2)))
    return c + m, r, rms


def _coeffs_from_params(p: np.ndarray) -> np.ndarray:
    # p = (A, θ, C): B = sqrt(1 + 4AC)·(cos θ, sin θ) satisfies |B|² − 4AC = 1.
    A, theta, C = p
    b = math.sqrt(max(1 + 4 * A * C, 1e-300))
    return np.array([A, b * math.cos(theta), b * math.sin(theta), C])


class _CircleResidual:
    """Signed distances of points (N, 2) from the circle of ``p = (A, θ, C)``, and their
    Jacobian (N, 3), for :func:`fit_circle`'s LM.

    The curve is ``A|x|² + B·x + C = 0`` with ``B = b (cos θ, sin θ)``, ``b = sqrt(1 + 4AC)``
    (so ``|B|² − 4AC = 1``); the distance ``d = 2P / (1 + Q)``, ``P = A|x|² + B·x + C``,
    ``Q = sqrt(1 + 4AP)``, is exact for a circle and continuous through the line limit
    ``A → 0`` (then ``d = P``). Its derivative: ``∂d = g ∂P + h ∂A`` with
    ``g = 2/(1 + Q) − 4AP/((1 + Q)² Q)`` (through P) and ``h = −4P²/((1 + Q)² Q)`` (A's own
    place in Q). MINPACK asks for both at each point: P and Q are kept for the second call.
    """

    def __init__(self, pts: np.ndarray) -> None:
        self.u = np.ascontiguousarray(pts[:, 0])
        self.v = np.ascontiguousarray(pts[:, 1])
        self.r2 = self.u * self.u + self.v * self.v
        self._key: tuple[float, float, float] | None = None
        self._parts: tuple[float, float, float, np.ndarray, np.ndarray, np.ndarray] | None = None

    def _at(self, p: np.ndarray) -> tuple[float, float, float, np.ndarray, np.ndarray, np.ndarray]:
        key = (float(p[0]), float(p[1]), float(p[2]))
        if key != self._key or self._parts is None:
            A, theta, C = key
            b = math.sqrt(max(1 + 4 * A * C, 1e-300))
            ct, st = math.cos(theta), math.sin(theta)
            along = ct * self.u + st * self.v
            P = A * self.r2 + b * along + C
            Q = np.sqrt(np.maximum(1 + 4 * A * P, 1e-12))
            self._key, self._parts = key, (b, ct, st, along, P, Q)
        return self._parts

    def resid(self, p: np.ndarray) -> np.ndarray:
        _, _, _, _, P, Q = self._at(p)
        return 2 * P / (1 + Q)

    def jac(self, p: np.ndarray) -> np.ndarray:
        A, _, C = p
        b, ct, st, along, P, Q = self._at(p)
        q1 = 1 + Q
        g = 2 / q1 - 4 * A * P / (q1 * q1 * Q)
        h = -4 * P * P / (q1 * q1 * Q)
        J = np.empty((len(P), 3))
        J[:, 0] = g * (self.r2 + (2 * C / b) * along) + h
        J[:, 1] = g * b * (ct * self.v - st * self.u)
        J[:, 2] = g * ((2 * A / b) * along + 1)
        return J


def _to_px_with_jacobian(p: np.ndarray, mean: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coefficients (4,) of the normalised-frame parameters ``p = (A, θ, C)``, with
    their Jacobian (4, 3).

    ``c(p) = (A, b cos θ, b sin θ, C)``, ``b = sqrt(1 + 4AC)``, is mapped linearly to pixels
    (:func:`_denormalise`: a matrix L) and scaled to unit discriminant ``D = |B|² − 4AC``:
    ``u = ±Lc / sqrt(D(Lc))``.
    """
    A, theta, C = p
    b = math.sqrt(max(1 + 4 * A * C, 1e-300))
    ct, st = math.cos(theta), math.sin(theta)
    dc = np.array(
        [
            [1.0, 0.0, 0.0],
            [2 * C / b * ct, -b * st, 2 * A / b * ct],
            [2 * C / b * st, b * ct, 2 * A / b * st],
            [0.0, 0.0, 1.0],
        ]
    )
    m0, m1 = mean
    s2 = scale * scale
    L = np.array(
        [
            [1 / s2, 0.0, 0.0, 0.0],
            [-2 * m0 / s2, 1 / scale, 0.0, 0.0],
            [-2 * m1 / s2, 0.0, 1 / scale, 0.0],
            [(m0 * m0 + m1 * m1) / s2, -m0 / scale, -m1 / scale, 1.0],
        ]
    )  # _denormalise as a matrix
    c = L @ _coeffs_from_params(p)
    a_, bu, bv, c_ = c
    disc = bu * bu + bv * bv - 4 * a_ * c_
    if disc <= 0:
        raise ValueError("degenerate conic: |B|² − 4AC ≤ 0 (not a real circle)")
    grad = np.array([-4 * c_, 2 * bu, 2 * bv, -4 * a_])
    du = (np.eye(4) - np.outer(c, grad) / (2 * disc)) / math.sqrt(disc)
    sign = -1.0 if c_ < 0 else 1.0
    return sign * c / math.sqrt(disc), sign * du @ L @ dc


def fit_circle(pts_px: np.ndarray, init: np.ndarray | None = None) -> CircleFit:
    """Geometric (LM) circle fit of points (N, 2) px, started from Taubin's fit (METHOD §6).

    Works in the arc's own centred and scaled frame, so nearly straight arcs (radius ≫ arc)
    stay well conditioned. Returns a :class:`CircleFit` in pixel coordinates.
    """
    pts = np.asarray(pts_px, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        raise ValueError(f"a circle fit needs ≥ 3 points, got {len(pts)}")
    y, mean, scale = _normalise(pts)
    if init is None:
        cn = _taubin_normalised(y)
    else:
        # The same curve in the normalised frame: x = mean + scale·y.
        cn = shift_coeffs(_unit_discriminant(np.asarray(init, float)), mean)
        cn = _unit_discriminant(np.array([cn[0] * scale**2, cn[1] * scale, cn[2] * scale, cn[3]]))
    p0 = np.array([cn[0], math.atan2(cn[2], cn[1]), cn[3]])

    r = _CircleResidual(y)
    # MINPACK's LM with the analytic Jacobian, scaled by its columns (least_squares' 'lm')
    x = leastsq(r.resid, p0, Dfun=r.jac, xtol=1e-12, ftol=1e-12, gtol=1e-12, maxfev=300)[0]
    # Covariance of the normalised-frame parameters → of pixel coefficients.
    return _circle_fit_in_px(x, r.resid(x), r.jac(x), mean, scale)


def _circle_fit_in_px(
    x: np.ndarray, fun: np.ndarray, J: np.ndarray, mean: np.ndarray, scale: float
) -> CircleFit:
    """The :class:`CircleFit` of an arc solved in its normalised frame: parameters x (3,),
    residuals (N,) and Jacobian (N, 3) there."""
    dof = max(len(fun) - 3, 1)
    sigma2 = float(np.sum(fun**2) / dof)
    try:
        # Per unit residual variance in *pixels*: residuals live in the scaled frame.
        cov_p = np.linalg.inv(J.T @ J) / scale**2
    except np.linalg.LinAlgError:
        cov_p = np.full((3, 3), np.inf)
    coeffs, G = _to_px_with_jacobian(x, mean, scale)
    with np.errstate(invalid="ignore", over="ignore"):
        cov_unit = G @ cov_p @ G.T
    rms_px = float(np.sqrt(np.mean(fun**2)) * scale)
    return CircleFit(
        coeffs=coeffs, rms_px=rms_px, n_points=len(fun), cov_unit=cov_unit, sigma_px=math.sqrt(sigma2) * scale
    )


def fit_circles(chains: Sequence[np.ndarray], max_iter: int = 100) -> list[CircleFit | None]:
    """:func:`fit_circle` of many point sets (each (N_i, 2) px) at once; None where one fails.

    The same geometric fit — each arc in its own centred and scaled frame, Taubin's start,
    Levenberg–Marquardt on the distances of :class:`_CircleResidual`, the covariance carried
    to pixel coefficients — with every step done for all arcs together in array operations
    over their points: an arc costs what its points cost, not a Python call's overhead. An
    arc stops when a step no longer lowers its cost by more than 1e-15 of it (where
    MINPACK's ftol of 1e-12 stops too); one still moving after ``max_iter`` iterations is
    fitted by :func:`fit_circle`.
    """
    out: list[CircleFit | None] = [None] * len(chains)
    pts_of = [np.asarray(c, dtype=float).reshape(-1, 2) for c in chains]
    which = np.array([k for k, q in enumerate(pts_of) if len(q) >= 3], int)
    if len(which) == 0:
        return out
    n = np.array([len(pts_of[k]) for k in which])
    K = len(which)
    idx = np.repeat(np.arange(K), n)
    X = np.concatenate([pts_of[k] for k in which])

    def per_arc(values: np.ndarray, sel: np.ndarray = idx, size: int = K) -> np.ndarray:
        return np.bincount(sel, values, size)

    # the normalised frames (_normalise) and Taubin's start (_taubin_normalised), all arcs at once
    mean = np.stack([per_arc(X[:, 0]), per_arc(X[:, 1])], axis=1) / n[:, None]
    Xc = X - mean[idx]
    scale = np.sqrt(per_arc(np.sum(Xc * Xc, axis=1)) / n)
    ok = scale > 0
    Y = Xc / np.where(ok, scale, 1.0)[idx, None]
    u, v = Y[:, 0], Y[:, 1]
    r2 = u * u + v * v
    zbar = per_arc(r2) / n
    Z = np.stack([r2 - zbar[idx], u, v], axis=1)
    M = np.empty((K, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            M[:, i, j] = M[:, j, i] = per_arc(Z[:, i] * Z[:, j]) / n
    ok &= np.all(np.isfinite(M), axis=(1, 2)) & (zbar > 0)
    D = np.stack([2 * np.sqrt(np.where(ok, zbar, 0.25)), np.ones(K), np.ones(K)], axis=1)
    M[~ok] = np.eye(3)  # all points in one place: no circle (skipped below)
    w, vec = np.linalg.eigh(M / (D[:, :, None] * D[:, None, :]))
    A, bu, bv = (vec[:, :, 0] / D).T
    C = -A * zbar
    disc = bu * bu + bv * bv - 4 * A * C
    ok &= np.isfinite(w).all(axis=1) & (disc > 0)
    root = np.sqrt(np.where(ok, disc, 1.0)) * np.where(C < 0, -1.0, 1.0)
    A, bu, bv, C = A / root, bu / root, bv / root, C / root
    p = np.stack([A, np.arctan2(bv, bu), C], axis=1)

    def parts(p: np.ndarray, sel: np.ndarray, pick: np.ndarray) -> tuple[np.ndarray, ...]:
        # arc parameters p (K, 3); the points pick (M,), which belong to arcs sel (M,)
        A, theta, C = p[:, 0], p[:, 1], p[:, 2]
        b = np.sqrt(np.maximum(1 + 4 * A * C, 1e-300))
        ct, st = np.cos(theta), np.sin(theta)
        along = ct[sel] * u[pick] + st[sel] * v[pick]
        P = A[sel] * r2[pick] + b[sel] * along + C[sel]
        Q = np.sqrt(np.maximum(1 + 4 * A[sel] * P, 1e-12))
        return b, ct, st, along, P, Q

    def jacobian(p: np.ndarray, sel: np.ndarray, pick: np.ndarray) -> np.ndarray:
        b, ct, st, along, P, Q = parts(p, sel, pick)
        As, Cs, bs = p[sel, 0], p[sel, 2], b[sel]
        q1 = 1 + Q
        g = 2 / q1 - 4 * As * P / (q1 * q1 * Q)
        J = np.empty((len(P), 3))
        J[:, 0] = g * (r2[pick] + (2 * Cs / bs) * along) - 4 * P * P / (q1 * q1 * Q)
        J[:, 1] = g * bs * (ct[sel] * v[pick] - st[sel] * u[pick])
        J[:, 2] = g * ((2 * As / bs) * along + 1)
        return J

    def dist(p: np.ndarray, sel: np.ndarray, pick: np.ndarray) -> np.ndarray:
        *_, P, Q = parts(p, sel, pick)
        return 2 * P / (1 + Q)

    # LM over the arcs still moving; the points of the others drop out of the arrays
    active = ok.copy()
    mu = np.full(K, 1e-3)
    pick = np.flatnonzero(active[idx])
    d = np.zeros(len(idx))
    d[pick] = dist(p, idx[pick], pick)
    cost = per_arc(d * d)
    for _ in range(max_iter):
        if not active.any():
            break
        pick = np.flatnonzero(active[idx])
        sel = idx[pick]
        J = jacobian(p, sel, pick)
        JtJ = np.zeros((K, 3, 3))
        for i in range(3):
            for j in range(i, 3):
                JtJ[:, i, j] = JtJ[:, j, i] = per_arc(J[:, i] * J[:, j], sel)
        grad = np.stack([per_arc(J[:, i] * d[pick], sel) for i in range(3)], axis=1)
        diag = np.einsum("kii->ki", JtJ)
        lhs = JtJ + mu[:, None, None] * (diag[:, :, None] * np.eye(3))
        lhs[~active] = np.eye(3)
        step = np.zeros((K, 3))
        solvable = active & (np.abs(np.linalg.det(lhs)) > 1e-300)
        step[solvable] = -np.linalg.solve(lhs[solvable], grad[solvable][:, :, None])[:, :, 0]
        trial = p + step
        d_trial = dist(trial, sel, pick)
        new_cost = per_arc(d_trial * d_trial, sel)
        better = solvable & np.isfinite(new_cost) & (new_cost < cost)
        settled = active & ~(cost - np.where(better, new_cost, cost) > 1e-15 * cost)
        p[better] = trial[better]
        keep = better[sel]
        d[pick[keep]] = d_trial[keep]
        cost = np.where(better, new_cost, cost)
        mu = np.where(better, np.maximum(mu * 0.1, 1e-12), np.where(active, mu * 10.0, mu))
        active &= ~(settled | (mu > 1e12) | ~solvable)

    # covariances and pixel coefficients (_circle_fit_in_px), all arcs at once
    J = jacobian(p, idx, np.arange(len(idx)))
    JtJ = np.empty((K, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            JtJ[:, i, j] = JtJ[:, j, i] = per_arc(J[:, i] * J[:, j])
    invertible = np.abs(np.linalg.det(JtJ)) > 0
    cov_p = np.full((K, 3, 3), np.inf)
    cov_p[invertible] = np.linalg.inv(JtJ[invertible]) / scale[invertible, None, None] ** 2
    sse = per_arc(d * d)
    sigma = np.sqrt(sse / np.maximum(n - 3, 1)) * scale
    rms = np.sqrt(sse / n) * scale
    for a, k in enumerate(which):
        if not ok[a]:
            continue
        if active[a]:  # still moving: MINPACK's own iteration
            try:
                out[k] = fit_circle(pts_of[k])
            except (ValueError, np.linalg.LinAlgError):
                pass
            continue
        try:
            coeffs, G = _to_px_with_jacobian(p[a], mean[a], float(scale[a]))
        except ValueError:
            continue
        with np.errstate(invalid="ignore", over="ignore"):
            cov_unit = G @ cov_p[a] @ G.T
        out[k] = CircleFit(coeffs, float(rms[a]), int(n[a]), cov_unit, float(sigma[a]))
    return out


# --------------------------------------------------------------------------------------
# Rectangle: focal length (eq. 7–9) and aspect (eq. 16)


@dataclass(frozen=True)
class RectangleFocal:
    """Eq. 7–9 on one imaged rectangle.

    ``n_w``, ``n_h`` (3,): eq. 8 vectors (``∝ K r1`` and ``∝ K r2`` in principal-point-centred
    pixels). ``f2_px2``: eq. 9 (NaN when undefined, may be ≤ 0 for noisy, ill-conditioned
    data). ``conditioning`` ∈ [0, 0.5]: ``|r1z r2z|``, the product of the out-of-image-plane
    components of the two edge directions, evaluated at the estimated f. It is 0 for a camera
    perpendicular to the rectangle (``n_w3 = n_h3 = 0``) and for a tilt about an axis
    parallel to one edge (one vanishing point at infinity); the relative error of f grows
    like ``pixel_noise / conditioning``.
    """

    f2_px2: float
    n_w: np.ndarray
    n_h: np.ndarray
    conditioning: float

    @property
    def f_px(self) -> float:
        return math.sqrt(self.f2_px2) if self.f2_px2 > 0 else math.nan


def rectangle_vectors(m_px: np.ndarray, principal_point_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 8 vectors ``n_w``, ``n_h`` (3,) from the rectangle's image corners (4, 2).

    Corner order: ``m1`` = (0, 0), ``m2`` = (w, 0), ``m3`` = (0, h), ``m4`` = (w, h) in the
    rectangle's frame (w along the first edge, h along the second). Pixels undistorted.
    """
    m = np.asarray(m_px, dtype=float).reshape(4, 2) - np.asarray(principal_point_px, float)
    m = np.column_stack([m, np.ones(4)])
    m1, m2, m3, m4 = m
    # (a × b)·c is the determinant of the homogeneous points (with w = 1): in closed form,
    # as np.cross costs ~50 µs a call and the focal search calls this thousands of times
    n_w = _triple(m1, m4, m3) / _triple(m2, m4, m3) * m2 - m1
    n_h = _triple(m1, m4, m2) / _triple(m3, m4, m2) * m3 - m1
    return n_w, n_h


def _triple(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """``(a × b)·c`` of three homogeneous image points (3,) whose third coordinate is 1."""
    ax, ay, _ = a
    bx, by, _ = b
    cx, cy, _ = c
    return float((ay - by) * cx + (bx - ax) * cy + (ax * by - ay * bx))


def rectangle_focal(m_px: np.ndarray, principal_point_px: np.ndarray) -> RectangleFocal:
    """f² from an imaged world rectangle (METHOD §6, eq. 7–9), corners (4, 2) px, see
    :func:`rectangle_vectors` for their order.

    With principal-point-centred pixels ``K⁻ᵀK⁻¹ = diag(f⁻², f⁻², 1)``, so eq. 7
    ``n_wᵀK⁻ᵀK⁻¹n_h = 0`` gives ``f² = −(n_w1 n_h1 + n_w2 n_h2) / (n_w3 n_h3)`` (eq. 9).
    """
    n_w, n_h = rectangle_vectors(m_px, principal_point_px)
    num = -(n_w[0] * n_h[0] + n_w[1] * n_h[1])
    den = n_w[2] * n_h[2]
    scale = np.linalg.norm(n_w[:2]) * np.linalg.norm(n_h[:2])
    if den == 0 or scale == 0:
        f2 = math.nan
    else:
        f2 = float(num / den)
    cond = 0.0
    if np.isfinite(f2) and f2 > 0:
        f = math.sqrt(f2)
        r1 = np.array([n_w[0] / f, n_w[1] / f, n_w[2]])
        r2 = np.array([n_h[0] / f, n_h[1] / f, n_h[2]])
        cond = float(abs(r1[2] * r2[2]) / (np.linalg.norm(r1) * np.linalg.norm(r2)))
    return RectangleFocal(f2_px2=f2, n_w=n_w, n_h=n_h, conditioning=cond)


def rectangle_aspect_sq(n_w: np.ndarray, n_h: np.ndarray, f_px: float | None) -> float:
    """``(w/h)² = (n_wᵀ ω n_w)/(n_hᵀ ω n_h)``, ``ω = K⁻ᵀK⁻¹`` (METHOD §6, eq. 16).

    ``f_px = None`` means no perspective (camera perpendicular to the plane): then
    ``n_w3 = n_h3 = 0`` and the ratio is the image aspect ratio ``|n_w,12|² / |n_h,12|²``.
    """
    n_w = np.asarray(n_w, dtype=float)
    n_h = np.asarray(n_h, dtype=float)
    if f_px is None:
        return float((n_w[:2] @ n_w[:2]) / (n_h[:2] @ n_h[:2]))
    w = np.array([1 / f_px**2, 1 / f_px**2, 1.0])
    return float((n_w * w @ n_w) / (n_h * w @ n_h))
