"""Identify the controlled foosmen among colour blobs by projective invariants (METHOD §5).

The camera pose is unknown, so only what survives any perspective is used:

* a rod's foosmen are **collinear** in the image, and all rod lines meet in one point,
  the vanishing point ``V_Y`` of the rod direction (rods are parallel, invariant 1);
* equally spaced foosmen (invariant 4) keep their **cross-ratio**
  ``Cr = (AC·BD)/(BC·AD)`` (eq. 1): 4/3 for four consecutive ones, and ``AC/BC = 2``
  for three consecutive ones together with ``V_Y`` (the image of the point at infinity);
* rods are equally spaced along X (invariant 1), so the rod lines, as members of the
  pencil through ``V_Y``, cut any transversal at the image of ``X = i d_r`` under a 1-D
  projectivity ``q(X) = (a X + b)/(c X + 1)``: two rods fix it up to perspective
  (affine first guess), three fix it exactly and predict every other rod line.

Search order (generalised to any :class:`~foosworld.topology.Layout`): the controlled
rod with the most men first (5 midfielders: collinear and cross-ratios of equal
spacing), then the next largest (3 attackers: collinear through ``V_Y``, ``Cr = 2``
with ``V_Y``), whose side fixes the sign of X; then the remaining rods (defence pair
through ``V_Y``, keeper) near their predicted lines. A small beam of hypotheses is
kept at every step and the complete assignment with the lowest total normalised
residual wins, so false positives (opponents of a similar colour, the ball, a hand,
specks) are rejected by geometry rather than by thresholds on colour.

Along a rod the foosmen are ordered by increasing Y (foosman 0 nearest the α = 0
wall, METHOD §3). One image cannot tell Y from −Y in a mirrored picture, and the
motor wiring, not geometry, decides which wall α = 0 is. By default the order follows
the table frame's handedness for an unmirrored camera above the table (``+Y`` is
``+X`` turned a quarter turn clockwise on screen); pass ``y_direction_px`` (for
example from :func:`y_directions_from_sweep`, the image displacement from the L to the
R image of encoder calibration) to fix it from motion instead.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from foosworld.geometry import homogeneous_cross_ratio
from foosworld.topology import DEFAULT_LAYOUT, Layout, RodSpec, TableLayoutError

UndistortFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class IdentifyTolerances:
    """Tolerances of :func:`identify_foosmen`; pixel values refer to the input image.

    A subset passes a test when its normalised residual is ≤ 1; the normalised
    residuals are also summed into the hypothesis score.
    """

    line_min_px: float = 2.0
    """Floor of the collinearity tolerance (RMS distance to the rod line)."""
    line_rel: float = 0.015
    """Collinearity tolerance relative to the subset's extent (covers uncorrected barrel
    distortion: identification runs before λ is known, METHOD §7)."""
    cross_ratio_log: float = 0.10
    """Largest ``|log(Cr / Cr_expected)|`` for equal spacing (eq. 1)."""
    offset_affine: float = 1.5
    """Largest rod-line offset from its affine prediction (two rods known), in rod steps: loose,
    because strong perspective along X bends the spacing; the projective prediction of the
    next rod then checks the choice."""
    offset_projective: float = 0.3
    """Largest rod-line offset from its projective prediction (≥ three rods), in rod steps."""
    rod_step_over_spacing: tuple[float, float] = (0.3, 4.0)
    """Plausible image rod step (``d_r``) over the image spacing of the first rod's men."""
    max_rod_angle_deg: float = 35.0
    """Largest image angle between two rod lines."""
    beam: int = 6
    """Hypotheses kept per step."""
    max_candidates_per_man: float = 7.0
    """More candidates than this many per controlled foosman (77 for the 11 of the standard
    layout) are refused rather than searched: a team's colour shows its 11 men, perhaps the
    other team's 11 and a few hands and fittings; hundreds of blobs are a colour that also
    matches the field's or a wall's texture, and the search (whose collinear sets grow with the
    cube of the candidates) would not end in bounded time."""
    width_over_first_extent: float = 1.33
    """Rough d_w over the image extent of the first rod's men (5 midfielders span about
    3/4 of the width on common tables); scales the centring prior below."""
    skipped_weight: float = 1.0
    """Score added for every free candidate on a rod's line between its first and last man
    (a rod's men are consecutive along it; :meth:`_Searcher._skipped`)."""
    centring_weight: float = 1.0
    """Weight of the prior that a rod's men are centred on the table (their mean Y lies
    within 0.5 − (n − 1) δ / 2 of the centre, eq. 12). Breaks ties between candidates on
    the same rod line, e.g. a foosman and a team-coloured object beyond the wall."""


@dataclass(frozen=True)
class RodFit:
    """One identified rod.

    ``uv_px``: (n, 2) foosmen in the input pixel frame, ordered by increasing Y.
    ``candidate_index``: (n,) rows of the input candidates. ``line_h``: (3,) the rod
    line ``a u + b v + c = 0`` (a² + b² = 1) in undistorted pixels, through ``V_Y``.
    ``residual_px``: RMS distance of the (undistorted) men to ``line_h``.
    ``cross_ratio_error``: largest ``|log(Cr/Cr_expected)|`` over the rod's 4-point sets
    (with ``V_Y`` for three men); NaN when no test applies (one or two men).
    """

    role: str
    rod_index: int
    uv_px: np.ndarray
    candidate_index: np.ndarray
    line_h: np.ndarray
    residual_px: float
    cross_ratio_error: float


@dataclass(frozen=True)
class FoosmenIdentification:
    """The controlled foosmen found in one image.

    Attributes
    ----------
    uv_px : (11, 2) pixel positions in the input frame (distorted, if the candidates
        were), METHOD §3 order: keeper, 2 defenders, 5 midfielders, 3 attackers; each
        rod ordered by increasing Y (see ``y_direction_px``).
    uv_undistorted_px : (11, 2) the same after the undistortion function (if any).
    candidate_index : (11,) rows of the candidate array.
    rods : role → :class:`RodFit`.
    vanishing_y_h : (3,) homogeneous vanishing point of the rod direction (unit norm),
        undistorted pixels.
    x_direction_px : (2,) unit image direction of increasing X (towards the attack).
    y_direction_px : role → (2,) unit image direction of increasing Y used for ordering.
    residual_px : RMS of all rod-line residuals.
    quality : in (0, 1]; 1 / (1 + mean normalised residual of the chosen hypothesis).
    """

    uv_px: np.ndarray
    uv_undistorted_px: np.ndarray
    candidate_index: np.ndarray
    rods: dict[str, RodFit]
    vanishing_y_h: np.ndarray
    x_direction_px: np.ndarray
    y_direction_px: dict[str, np.ndarray]
    residual_px: float
    quality: float
    layout: Layout = field(default=DEFAULT_LAYOUT, repr=False)

    def with_y_direction(
        self, y_direction_px: np.ndarray | Mapping[str, np.ndarray]
    ) -> FoosmenIdentification:
        """Re-order each rod so its men run along ``y_direction_px`` (one (2,) or role → (2,))."""
        rods: dict[str, RodFit] = {}
        ydirs: dict[str, np.ndarray] = {}
        for rod in self.layout.controlled:
            fit = self.rods[rod.role]
            ref = np.asarray(
                y_direction_px[rod.role] if isinstance(y_direction_px, Mapping) else y_direction_px, float
            )
            d = _line_direction(fit.line_h)
            if d @ ref < 0:
                d = -d
            und = self.uv_undistorted_px[_rows_of(self, rod.role)]
            order = np.argsort(und @ d, kind="stable")
            cur = np.arange(len(order))
            if not np.array_equal(order, cur):
                fit = replace(fit, uv_px=fit.uv_px[order], candidate_index=fit.candidate_index[order])
            rods[rod.role] = fit
            ydirs[rod.role] = d
        return _assemble(self, rods, ydirs)


def _rows_of(ident: FoosmenIdentification, role: str) -> np.ndarray:
    start = 0
    for rod in ident.layout.controlled:
        if rod.role == role:
            return np.arange(start, start + rod.n_men)
        start += rod.n_men
    raise KeyError(role)


def _assemble(
    ident: FoosmenIdentification, rods: dict[str, RodFit], ydirs: dict[str, np.ndarray]
) -> FoosmenIdentification:
    idx = np.concatenate([rods[r.role].candidate_index for r in ident.layout.controlled])
    # Map candidate rows back through the stored arrays (identity on the unordered set).
    lookup = {int(c): i for i, c in enumerate(ident.candidate_index)}
    rows = np.array([lookup[int(c)] for c in idx])
    return replace(
        ident,
        uv_px=ident.uv_px[rows],
        uv_undistorted_px=ident.uv_undistorted_px[rows],
        candidate_index=idx,
        rods=rods,
        y_direction_px=ydirs,
    )


def y_directions_from_sweep(
    ident_alpha0: FoosmenIdentification, ident_alpha1: FoosmenIdentification
) -> dict[str, np.ndarray]:
    """Per rod, the image direction (2,) from its men at α = 0 (L image) to α = 1 (R image).

    The men's order within a rod does not matter (the rod centroid moves along +Y).
    Feed the result to :meth:`FoosmenIdentification.with_y_direction` of either image.
    """
    out = {}
    for rod in ident_alpha0.layout.controlled:
        a = ident_alpha0.uv_undistorted_px[_rows_of(ident_alpha0, rod.role)].mean(axis=0)
        b = ident_alpha1.uv_undistorted_px[_rows_of(ident_alpha1, rod.role)].mean(axis=0)
        d = b - a
        n = float(np.linalg.norm(d))
        if n == 0:
            raise TableLayoutError(f"the {rod.role} rod did not move between the L and R images")
        out[rod.role] = d / n
    return out


# ---------------------------------------------------------------------------------------
# projective helpers (internal coordinates: candidates normalised to O(1))


def _line_direction(line_h: np.ndarray) -> np.ndarray:
    d = np.array([line_h[1], -line_h[0]], dtype=float)
    return d / np.linalg.norm(d)


def _equal_spacing_error(t_sorted: np.ndarray, v1d: np.ndarray | None) -> float:
    """Largest |log(Cr/Cr_expected)| over 4-point sets of equally spaced points (+ V at index ∞)."""
    pts = [np.array([t, 1.0]) for t in t_sorted]
    idx = [np.array([float(k), 1.0]) for k in range(len(pts))]
    if v1d is not None:
        pts.append(np.asarray(v1d, float))
        idx.append(np.array([1.0, 0.0]))
    if len(pts) < 4:
        return np.nan
    worst = 0.0
    for comb in itertools.combinations(range(len(pts)), 4):
        cr = homogeneous_cross_ratio(*(pts[i] for i in comb))
        ce = homogeneous_cross_ratio(*(idx[i] for i in comb))
        if not np.isfinite(cr) or cr <= 0:
            return np.inf
        worst = max(worst, abs(np.log(cr / ce)))
    return worst


def _equal_spacing_errors(T: np.ndarray, v1d: np.ndarray | None) -> np.ndarray:
    """:func:`_equal_spacing_error` of K point sets at once: ``T`` (K, L) sorted positions on
    one line, ``v1d`` (2,) the homogeneous 1-D V on it (index ∞) or None; (K,) worst error."""
    K, L = T.shape
    t = [T[:, k] for k in range(L)]
    w = [np.ones(K)] * L
    idx = [(float(k), 1.0) for k in range(L)]
    if v1d is not None:
        t.append(np.full(K, float(v1d[0])))
        w.append(np.full(K, float(v1d[1])))
        idx.append((1.0, 0.0))
    worst = np.zeros(K)
    if len(t) < 4:
        return np.full(K, np.nan)

    def det(i: int, j: int) -> np.ndarray:
        return t[i] * w[j] - w[i] * t[j]

    for a, b, c, d in itertools.combinations(range(len(t)), 4):
        ia, ib, ic, i_d = idx[a], idx[b], idx[c], idx[d]
        ce = ((ia[0] * ic[1] - ia[1] * ic[0]) * (ib[0] * i_d[1] - ib[1] * i_d[0])) / (
            (ib[0] * ic[1] - ib[1] * ic[0]) * (ia[0] * i_d[1] - ia[1] * i_d[0])
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            cr = det(a, c) * det(b, d) / (det(b, c) * det(a, d))
            err = np.abs(np.log(cr / ce))
        worst = np.maximum(worst, np.where(np.isfinite(cr) & (cr > 0), err, np.inf))
    return worst


def _fit_line(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Total least squares: (line_h (3,), centroid (2,), direction (2,), rms, extent)."""
    c = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - c)
    d, nrm = vt[0], vt[1]
    dist = (P - c) @ nrm
    t = (P - c) @ d
    line = np.array([nrm[0], nrm[1], -nrm @ c])
    return line, c, d, float(np.sqrt(np.mean(dist**2))), float(t.max() - t.min())


def _vanishing_from_rod(P_sorted: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``V_Y`` (3,) from n ≥ 3 equally spaced points via the 1-D homography k ↦ t (DLT)."""
    t = (P_sorted - c) @ d
    k = np.arange(len(t), dtype=float)
    A = np.column_stack([k, np.ones_like(k), -t * k, -t])
    _, _, vt = np.linalg.svd(A)
    h11, _, h21, _ = vt[-1]
    v = np.array([h11 * d[0] + h21 * c[0], h11 * d[1] + h21 * c[1], h21])
    return v / np.linalg.norm(v)


def _through_v(P: np.ndarray, v_h: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Line through ``V`` and the centroid of P: (line_h (3,), rms residual, direction (2,))."""
    c = P.mean(axis=0)
    dv = v_h[:2] - v_h[2] * c
    n = np.linalg.norm(dv)
    dv = dv / n if n > 0 else np.array([1.0, 0.0])
    nrm = np.array([-dv[1], dv[0]])
    dist = (P - c) @ nrm
    return np.array([nrm[0], nrm[1], -nrm @ c]), float(np.sqrt(np.mean(dist**2))), dv


def _v_on_line(v_h: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """1-D homogeneous coordinate (t, w) of V projected onto the line c + t d."""
    return np.array([d @ (v_h[:2] - v_h[2] * c), v_h[2]])


def _intersect_q(line_h: np.ndarray, o: np.ndarray, d0: np.ndarray, n0: np.ndarray) -> float:
    """Coordinate along n0 where a rod line cuts the transversal through o (normal d0)."""
    t_line = np.array([d0[0], d0[1], -d0 @ o])
    x = np.cross(line_h, t_line)
    if abs(x[2]) < 1e-12:
        return np.nan
    return float(n0 @ (x[:2] / x[2] - o))


def _pencil_map(xs: list[float], qs: list[float]) -> Callable[[float], tuple[float, float]]:
    """X ↦ (q, dq/dX): affine from two rods, 1-D projective from three or more."""
    X, Q = np.asarray(xs, float), np.asarray(qs, float)
    if len(X) == 2:
        a = (Q[1] - Q[0]) / (X[1] - X[0])
        return lambda x: (float(Q[0] + a * (x - X[0])), float(a))
    A = np.column_stack([X, np.ones_like(X), -Q * X, -Q])
    _, _, vt = np.linalg.svd(A)
    h11, h12, h21, h22 = vt[-1]

    def f(x: float) -> tuple[float, float]:
        den = h21 * x + h22
        q = (h11 * x + h12) / den
        dq = (h11 * h22 - h12 * h21) / den**2
        return float(q), float(dq)

    return f


# ---------------------------------------------------------------------------------------
# the search


@dataclass
class _Rod:
    spec: RodSpec
    idx: tuple[int, ...]  # candidate rows, sorted along the rod line
    line: np.ndarray
    q: float
    residual: float  # internal units
    cr_error: float
    score: float


@dataclass
class _Hyp:
    rods: dict[int, _Rod]
    used: frozenset[int]
    v_h: np.ndarray
    score: float
    # The transversal that measures rod offsets q, fixed by the first rod: through o,
    # along n0, perpendicular to the first rod's direction d0.
    o: np.ndarray
    d0: np.ndarray
    n0: np.ndarray


SKIP_APART_OF_SPACING = 0.25
"""A candidate between a rod's men counts as passed over (:meth:`_Searcher._skipped`) only this
far (in the rod's mean spacing) from each of them: a piece of a man lies by him."""


class _Searcher:
    def __init__(
        self, p_n: np.ndarray, scale: float, weights: np.ndarray, layout: Layout, tol: IdentifyTolerances
    ) -> None:
        self.p = p_n
        self.scale = scale  # pixels per internal unit
        self.w = weights
        self.layout = layout
        self.tol = tol
        self.n = len(p_n)
        self.failures: list[tuple[int, str]] = []  # (depth, message)
        self._line_sets = self._collinear_sets()

    # tolerances in internal units
    def line_tol(self, extent: float) -> float:
        return max(self.tol.line_min_px / self.scale, self.tol.line_rel * extent)

    def _collinear_sets(self) -> list[tuple[int, ...]]:
        """Maximal-ish sets of candidates on the line through each pair (loose tolerance)."""
        p = self.p
        sets: set[tuple[int, ...]] = set()
        for i, j in itertools.combinations(range(self.n), 2):
            d = p[j] - p[i]
            L = float(np.linalg.norm(d))
            if L == 0:
                continue
            nrm = np.array([-d[1], d[0]]) / L
            dist = np.abs((p - p[i]) @ nrm)
            t = (p - p[i]) @ (d / L)
            band = dist < 3 * self.line_tol(L)
            ext = max(L, float(np.ptp(t[band])))
            inl = np.nonzero(dist < 2.5 * self.line_tol(ext))[0]
            if len(inl) >= 3:
                sets.add(tuple(int(k) for k in inl))
        return sorted(sets, key=len, reverse=True)

    def subsets(self, n: int, used: frozenset[int]) -> list[tuple[int, ...]]:
        free = [i for i in range(self.n) if i not in used]
        if n == 1:
            return [(i,) for i in free]
        if n == 2:
            return list(itertools.combinations(free, 2))
        out: set[tuple[int, ...]] = set()
        for s in self._line_sets:
            s_free = [i for i in s if i not in used]
            if len(s_free) < n or len(s_free) > 14:
                continue
            out.update(itertools.combinations(s_free, n))
        return sorted(out)

    def colour_penalty(self, idx: tuple[int, ...]) -> float:
        return float(np.sum(1.0 - self.w[list(idx)]))

    # -- the first rod: collinearity + cross-ratios -------------------------------------
    def first_rod(self, spec: RodSpec) -> list[_Hyp]:
        n = spec.n_men
        hyps: list[_Hyp] = []
        best_collinear = 0
        subs = self.subsets(n, frozenset()) if n >= 3 else []
        collinear, spaced = self._prefilter(subs, n)
        for k in np.flatnonzero(collinear & spaced):
            idx = subs[k]
            P = self.p[list(idx)]
            line, c, d, rms, ext = _fit_line(P)
            lt = self.line_tol(ext)
            if rms > lt:
                continue
            best_collinear = max(best_collinear, n)
            order = np.argsort((P - c) @ d)
            idx_s = tuple(idx[k] for k in order)
            t = np.sort((P - c) @ d)
            cr = _equal_spacing_error(t, None) if n >= 4 else 0.0
            if not cr <= self.tol.cross_ratio_log:
                continue
            v_h = _vanishing_from_rod(P[order], c, d) if n >= 3 else np.array([d[0], d[1], 0.0])
            score = rms / lt + (cr / self.tol.cross_ratio_log if n >= 4 else 0.0) + self.colour_penalty(idx_s)
            rod = _Rod(spec, idx_s, line, 0.0, rms, cr, score)
            _, _, d0 = _through_v(P, v_h)
            n0 = np.array([-d0[1], d0[0]])
            hyps.append(_Hyp({spec.index: rod}, frozenset(idx_s), v_h, score, c, d0, n0))
        if not hyps:
            if any(self._tight(subs[k]) for k in np.flatnonzero(collinear)):
                best_collinear = n  # collinear, though not equally spaced
            found = max([len(s) for s in self._line_sets if self._tight(s)] + [min(self.n, 2)])
            if best_collinear >= n or found >= n:
                msg = (
                    f"found {found} collinear candidates but no {n} equally spaced ones (cross-ratio "
                    f"{4 / 3:.3f}, eq. 1) for the {n}-man {spec.role} rod; is the team colour right, "
                    "or is the lens strongly distorted?"
                )
            else:
                msg = (
                    f"found {found} collinear candidates for the {n}-man {spec.role} rod; "
                    "is the team colour right, and are all its foosmen in view?"
                )
            raise TableLayoutError(msg)
        hyps.sort(key=lambda h: h.score)
        # Drop hypotheses sharing most members with a better one (same rod, one swapped man).
        kept: list[_Hyp] = []
        for h in hyps:
            if all(len(h.used & k.used) < n - 1 for k in kept):
                kept.append(h)
            if len(kept) >= self.tol.beam:
                break
        return kept

    def _prefilter(self, subs: list[tuple[int, ...]], n: int) -> tuple[np.ndarray, np.ndarray]:
        """Which subsets may pass the first rod's line and cross-ratio tests: (K,) bool twice.

        The same two tests as :meth:`first_rod`, on every subset at once: the total-least-squares
        line from the 2×2 scatter matrix in closed form, and the largest cross-ratio error
        (eq. 1) over the 4-point sets of the points sorted along it. Both are conservative by
        a relative 1e-6, so only subsets the exact tests would reject anyway are dropped, and
        the search gives the same hypotheses, only faster: a 5-man rod among 14 collinear
        candidates is 2002 subsets per candidate line.
        """
        K = len(subs)
        if K == 0:
            return np.zeros(0, bool), np.zeros(0, bool)
        P = self.p[np.asarray(subs, dtype=np.intp)]  # (K, n, 2)
        Q = P - P.mean(axis=1, keepdims=True)
        sxx = np.einsum("ki,ki->k", Q[..., 0], Q[..., 0])
        syy = np.einsum("ki,ki->k", Q[..., 1], Q[..., 1])
        sxy = np.einsum("ki,ki->k", Q[..., 0], Q[..., 1])
        root = np.hypot(sxx - syy, 2 * sxy)
        lam_min = np.maximum(0.5 * (sxx + syy - root), 0.0)
        theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # the major axis: the line's direction
        t = np.sort(Q[..., 0] * np.cos(theta)[:, None] + Q[..., 1] * np.sin(theta)[:, None], axis=1)
        rms = np.sqrt(lam_min / n)
        ext = t[:, -1] - t[:, 0]
        lt = np.maximum(self.tol.line_min_px / self.scale, self.tol.line_rel * ext)
        slack = 1e-6
        collinear = rms <= lt * (1 + slack) + 1e-12 * (1.0 + ext)
        if n < 4:
            return collinear, np.ones(K, bool)
        worst = np.zeros(K)
        for a, b, c, d in itertools.combinations(range(n), 4):
            with np.errstate(divide="ignore", invalid="ignore"):
                cr = (t[:, a] - t[:, c]) * (t[:, b] - t[:, d]) / ((t[:, b] - t[:, c]) * (t[:, a] - t[:, d]))
                err = np.abs(np.log(cr / ((a - c) * (b - d) / ((b - c) * (a - d)))))
            worst = np.maximum(worst, np.where(np.isfinite(cr) & (cr > 0), err, np.inf))
        spaced = ~(worst > self.tol.cross_ratio_log * (1 + slack) + 1e-9)
        return collinear, spaced

    def _tight(self, s: tuple[int, ...]) -> bool:
        _, _, _, rms, ext = _fit_line(self.p[list(s)])
        return rms <= self.line_tol(ext)

    # -- later rods: through V_Y, predicted offset --------------------------------------
    def extend(self, hyp: _Hyp, spec: RodSpec, first: RodSpec) -> list[_Hyp]:
        n = spec.n_men
        r0 = hyp.rods[first.index]
        P0 = self.p[list(r0.idx)]
        o, d0, n0 = hyp.o, hyp.d0, hyp.n0
        spacing0 = float(np.median(np.diff(np.sort((P0 - o) @ d0)))) if len(P0) > 1 else np.nan
        known = sorted(hyp.rods.values(), key=lambda r: r.spec.index)
        xs = [float(r.spec.index) for r in known]
        qs = [r.q for r in known]
        dx = spec.index - first.index
        pred = _pencil_map(xs, qs) if len(known) >= 2 else None
        off_tol = self.tol.offset_affine if len(known) == 2 else self.tol.offset_projective
        track = None
        if pred is not None:
            q_pred, dq = pred(float(spec.index))
            step = abs(dq)
            # Centre track: through the men centroids of the first two rods (both near Y = 1/2).
            r1 = next(
                r
                for r in known
                if r.spec.index != first.index
                and len(r.idx) == max(len(k.idx) for k in known if k.spec.index != first.index)
            )
            track = np.cross(
                np.append(P0.mean(axis=0), 1.0), np.append(self.p[list(r1.idx)].mean(axis=0), 1.0)
            )
            rho = np.sqrt(step / abs(pred(float(first.index))[1]))
            width_local = self.tol.width_over_first_extent * (len(P0) - 1) * spacing0 * rho
        out: list[_Hyp] = []
        near = 0
        subs = self.subsets(n, hyp.used)
        if pred is None:
            lo, hi = self.tol.rod_step_over_spacing
            unit = abs(dx) * spacing0 if np.isfinite(spacing0) else np.nan
            window = (lo * unit, hi * unit, 0.0)  # |q| within [lo, hi] rod steps
        else:
            window = (0.0, off_tol * step, q_pred)  # |q − q_pred| within off_tol steps
        for k in np.flatnonzero(self._may_extend(subs, hyp, window, spacing0)):
            idx = subs[k]
            P = self.p[list(idx)]
            line, rms, dv = _through_v(P, hyp.v_h)
            ang = np.degrees(np.arccos(min(1.0, abs(float(dv @ d0)))))
            if ang > self.tol.max_rod_angle_deg:
                continue
            q = _intersect_q(line, o, d0, n0)
            if not np.isfinite(q):
                continue
            if pred is None:
                ratio = abs(q) / (abs(dx) * spacing0) if np.isfinite(spacing0) else 1.0
                lo, hi = self.tol.rod_step_over_spacing
                if not lo <= ratio <= hi:
                    continue
                off = 0.0
            else:
                off = abs(q - q_pred) / step
                if off > off_tol or not _pencil_ok([*xs, float(spec.index)], [*qs, q], self.layout.n_rods):
                    continue
            near = max(near, n)
            c = P.mean(axis=0)
            t = (P - c) @ dv
            order = np.argsort(t)
            ext = float(t.max() - t.min()) if n > 1 else 0.0
            lt = self.line_tol(max(ext, spacing0 if np.isfinite(spacing0) else 0.0))
            if n >= 2 and rms > lt:
                continue
            cr = np.nan
            if n >= 3:
                cr = _equal_spacing_error(t[order], _v_on_line(hyp.v_h, c, dv))
                if not cr <= self.tol.cross_ratio_log:
                    continue
            idx_s = tuple(idx[k] for k in order)
            if n >= 2 and self._part_of_longer_rod(idx_s, line, lt, hyp):
                continue  # e.g. two men of a three-man rod are not this two-man rod
            score = (rms / lt if n >= 2 else 0.0) + off / off_tol
            if track is not None and np.isfinite(width_local) and width_local > 0:
                x = np.cross(line, track)
                if abs(x[2]) > 1e-12:
                    along = float(np.linalg.norm(c - x[:2] / x[2])) / width_local
                    score += self.tol.centring_weight * along**2
            score += (cr / self.tol.cross_ratio_log if n >= 3 else 0.0) + self.colour_penalty(idx_s)
            if n >= 3:  # a pair has no equal spacing to hold: there the blob passed over may be a piece
                score += self.tol.skipped_weight * self._skipped(idx_s, line, lt, hyp, c, dv, t)
            rod = _Rod(spec, idx_s, line, q, rms, cr, score)
            rods = dict(hyp.rods)
            rods[spec.index] = rod
            v_h = hyp.v_h
            if n >= 3:  # refine V_Y with every free rod-line fit of three or more men
                v_h = _refine_vanishing([self.p[list(r.idx)] for r in rods.values() if len(r.idx) >= 3])
            out.append(_Hyp(rods, hyp.used | frozenset(idx_s), v_h, hyp.score + score, o, d0, n0))
        if not out:
            where = "on a line through the rods' vanishing point"
            if pred is not None:
                where += f" near its predicted place ({'affine' if len(known) == 2 else 'projective'})"
            self.failures.append(
                (
                    len(hyp.rods),
                    f"found no {n} candidate{'s' if n > 1 else ''} for the {n}-man {spec.role} rod {where}; "
                    "is a foosman hidden or the team colour wrong?",
                )
            )
        out.sort(key=lambda h: h.score)
        return out[: self.tol.beam]

    def _may_extend(
        self,
        subs: list[tuple[int, ...]],
        hyp: _Hyp,
        window: tuple[float, float, float],
        spacing0: float = np.nan,
    ) -> np.ndarray:
        """Which subsets may pass :meth:`extend`'s first tests: (K,) bool.

        On every subset at once: the line through V_Y and the subset's centroid must lie
        within ``max_rod_angle_deg`` of the first rod, and cut the transversal at an offset q
        with ``lo ≤ |q − q0| ≤ hi`` (``window = (lo, hi, q0)``; NaN bounds test nothing);
        for two men or more, the men's RMS distance from that line must be within the line
        tolerance of their extent (at least ``spacing0``, the first rod's spacing).
        Conservative by a relative 1e-6, and undecided (kept) where the line nearly parallels
        the transversal, so the exact tests that follow decide exactly as before.
        """
        K = len(subs)
        if K == 0:
            return np.zeros(0, bool)
        P = self.p[np.asarray(subs, dtype=np.intp)]  # (K, n, 2)
        c = P.mean(axis=1)  # (K, 2)
        v = hyp.v_h
        dv = v[:2][None, :] - v[2] * c
        norm = np.hypot(dv[:, 0], dv[:, 1])
        ok = norm > 0
        dv = np.where(ok[:, None], dv / np.where(ok, norm, 1.0)[:, None], [1.0, 0.0])
        along = dv @ hyp.d0  # the cosine of the angle to the first rod, signed
        keep = np.abs(along) >= np.cos(np.radians(self.tol.max_rod_angle_deg)) * (1 - 1e-6)
        steady = np.abs(along) > 1e-6
        with np.errstate(divide="ignore", invalid="ignore"):
            s = ((hyp.o - c) @ hyp.d0) / along
        q = ((c + s[:, None] * dv) - hyp.o) @ hyp.n0
        lo, hi, q0 = window
        off = np.abs(q - q0)
        inside = np.ones(K, bool)
        if np.isfinite(lo):
            inside &= off >= lo * (1 - 1e-6) - 1e-9
        if np.isfinite(hi):
            inside &= off <= hi * (1 + 1e-6) + 1e-9
        out = keep & (inside | ~steady | ~np.isfinite(q))
        if P.shape[1] >= 2:
            Q = P - c[:, None, :]
            dist = Q[..., 0] * -dv[:, 1, None] + Q[..., 1] * dv[:, 0, None]
            t = Q[..., 0] * dv[:, 0, None] + Q[..., 1] * dv[:, 1, None]
            rms = np.sqrt(np.mean(dist**2, axis=1))
            ext = np.maximum(t.max(axis=1) - t.min(axis=1), spacing0 if np.isfinite(spacing0) else 0.0)
            lt = np.maximum(self.tol.line_min_px / self.scale, self.tol.line_rel * ext)
            out &= rms <= lt * (1 + 1e-6) + 1e-12
        return out

    def _skipped(
        self,
        idx: tuple[int, ...],
        line: np.ndarray,
        lt: float,
        hyp: _Hyp,
        c: np.ndarray,
        dv: np.ndarray,
        t: np.ndarray,
    ) -> int:
        """How many free candidates lie on this rod's line between its first and last man.

        A rod's men are consecutive along it: nothing of the team colour lies on the rod
        between two of them. Team-coloured bumpers outside both walls are rigid with the
        rod and symmetric about its middle man, so (bumper, middle man, bumper) is as
        collinear and as equally spaced as the three attackers, and wider (a smaller
        collinearity residual for its extent); but it passes over the two outer attackers.
        """
        extra = self._free_on_line(idx, line, lt, hyp)
        if not extra:
            return 0
        te = (self.p[extra] - c) @ dv
        between = (te > t.min()) & (te < t.max())
        # a piece of one of the men (a blob the rod cut in two) lies by him, not between two
        gap = float(np.ptp(t)) / max(len(t) - 1, 1)
        apart = np.min(np.abs(te[:, None] - t[None, :]), axis=1) >= SKIP_APART_OF_SPACING * gap
        return int(np.count_nonzero(between & apart))

    def _free_on_line(self, idx: tuple[int, ...], line: np.ndarray, lt: float, hyp: _Hyp) -> list[int]:
        """The candidates within ``lt`` of ``line`` that neither ``hyp`` nor ``idx`` holds."""
        dist = np.abs(self.p @ line[:2] + line[2])
        return [int(i) for i in np.flatnonzero(dist <= lt) if i not in hyp.used and i not in idx]

    def _part_of_longer_rod(self, idx: tuple[int, ...], line: np.ndarray, lt: float, hyp: _Hyp) -> bool:
        """Do free candidates on this line extend ``idx`` to a longer equally spaced rod?"""
        extra = self._free_on_line(idx, line, lt, hyp)
        if not extra:
            return False
        d = _line_direction(line)
        c0 = self.p[list(idx)].mean(axis=0)
        t_all = (self.p - c0) @ d
        v0 = _v_on_line(hyp.v_h, c0, d)
        for m in range(1, min(len(extra), 3) + 1):
            adds = list(itertools.combinations(extra, m))
            # every extension at once, on one origin (cross-ratios do not depend on it), as a
            # conservative prefilter: only those that may pass are tested exactly below
            T = np.sort(t_all[np.column_stack([np.tile(idx, (len(adds), 1)), np.array(adds)])], axis=1)
            loose = _equal_spacing_errors(T, v0) <= 0.5 * self.tol.cross_ratio_log * (1 + 1e-6) + 1e-9
            for add in (adds[k] for k in np.flatnonzero(loose)):
                Q = self.p[list(idx) + list(add)]
                c = Q.mean(axis=0)
                t = np.sort((Q - c) @ d)
                if len(t) < 3 or np.min(np.diff(t)) <= 0:
                    continue
                if _equal_spacing_error(t, _v_on_line(hyp.v_h, c, d)) <= 0.5 * self.tol.cross_ratio_log:
                    return True
        return False


def _pencil_ok(xs: list[float], qs: list[float], n_rods: int, max_step_ratio: float = 8.0) -> bool:
    """Is X ↦ q a plausible image of equally spaced rods? (horizon off the table, monotone)."""
    if len(xs) < 3:
        return True
    f = _pencil_map(xs, qs)
    steps = np.array([f(x)[1] for x in (-0.5, n_rods - 0.5)] + [f(x)[1] for x in xs])
    if not np.all(np.isfinite(steps)) or np.any(steps == 0):
        return False
    if not (np.all(steps > 0) or np.all(steps < 0)):
        return False  # the horizon (pole of the map) would cut the table
    a = np.abs(steps)
    return bool(a.max() / a.min() <= max_step_ratio)


def _refine_vanishing(rods_pts: list[np.ndarray]) -> np.ndarray:
    """Least-squares common point (3,) of the free line fits of several rods."""
    lines = np.array([_fit_line(P)[0] for P in rods_pts])
    if len(lines) == 1:
        raise AssertionError
    _, _, vt = np.linalg.svd(lines)
    v = vt[-1]
    return v / np.linalg.norm(v)


def _search_order(layout: Layout) -> list[RodSpec]:
    rods = list(layout.controlled)
    first = max(rods, key=lambda r: (r.n_men, -r.index))
    rest = [r for r in rods if r is not first]
    rest.sort(key=lambda r: (-r.n_men, abs(r.index - first.index)))
    return [first, *rest]


def identify_foosmen(
    uv_px: np.ndarray,
    *,
    undistort: UndistortFn | None = None,
    weights: np.ndarray | None = None,
    layout: Layout = DEFAULT_LAYOUT,
    y_direction_px: np.ndarray | Mapping[str, np.ndarray] | None = None,
    mirrored: bool = False,
    tolerances: IdentifyTolerances | None = None,
) -> FoosmenIdentification:
    """Pick the controlled foosmen out of team-colour candidates (METHOD §5).

    Parameters
    ----------
    uv_px : (N, 2) candidate blob centroids in pixels (distorted is fine; see ``undistort``).
    undistort : optional (M, 2) → (M, 2) map to undistorted pixels (e.g. ``Camera.undistort``),
        so that rod lines are straight; without it the tolerances absorb mild distortion.
    weights : optional (N,) in [0, 1], how much each candidate looks like a foosman
        (colour/size likeness); ``1 − w`` is added to a hypothesis' score per member.
    layout : rod layout; the controlled rod with the most men is searched first.
    y_direction_px : image direction (2,), or role → (2,), of increasing Y (towards the
        α = 1 wall), e.g. from :func:`y_directions_from_sweep`. Default: from handedness.
    mirrored : the image is mirrored (only used without ``y_direction_px``).

    Returns
    -------
    FoosmenIdentification

    Raises
    ------
    TableLayoutError
        when the candidates do not contain the layout (too few, not collinear, a rod with
        more foosmen than the layout says, ...); the message says what was found.
    """
    tol = tolerances or IdentifyTolerances()
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    n_need = layout.n_controlled_men
    if len(uv) < n_need:
        raise TableLayoutError(
            f"found only {len(uv)} team-colour candidates, {n_need} foosmen expected; "
            "is the team colour right and are all foosmen in view?"
        )
    n_max = int(tol.max_candidates_per_man * n_need)
    if len(uv) > n_max:
        raise TableLayoutError(
            f"{len(uv)} candidate blobs of the team colour, more than {n_max} for {n_need} foosmen: "
            "the colour also matches something large and textured (the field, a wall, clothes?); "
            "give the team colour (--team-color #RRGGBB), or light the table more evenly"
        )
    und = np.asarray(undistort(uv), float) if undistort is not None else uv.copy()
    w = np.ones(len(uv)) if weights is None else np.clip(np.asarray(weights, float), 0.0, 1.0)
    centre = und.mean(axis=0)
    scale = float(np.max(np.ptp(und, axis=0))) or 1.0
    p_n = (und - centre) / scale
    searcher = _Searcher(p_n, scale, w, layout, tol)

    order = _search_order(layout)
    first = order[0]
    beam = searcher.first_rod(first)
    for spec in order[1:]:
        nxt: list[_Hyp] = []
        for h in beam:
            nxt.extend(searcher.extend(h, spec, first))
        if not nxt:
            depth, msg = max(searcher.failures, key=lambda f: f[0])
            raise TableLayoutError(msg)
        nxt.sort(key=lambda h: h.score)
        beam = nxt[: tol.beam]
    best = beam[0]
    _check_extra_men(searcher, best, layout)
    return _finish(best, uv, und, centre, scale, layout, first, y_direction_px, mirrored)


def _check_extra_men(s: _Searcher, hyp: _Hyp, layout: Layout) -> None:
    """Raise if a rod line holds more equally spaced candidates than its foosmen (METHOD §2)."""
    for rod in layout.controlled:
        r = hyp.rods[rod.index]
        P = s.p[list(r.idx)]
        ref_ext = float(np.ptp((P - P.mean(0)) @ _line_direction(r.line))) if len(P) > 1 else 0.0
        dist = np.abs(s.p @ r.line[:2] + r.line[2])
        on = [i for i in range(s.n) if dist[i] <= s.line_tol(max(ref_ext, 0.05))]
        m_min = max(rod.n_men + 1, 3)
        for m in range(min(len(on), rod.n_men + 3), m_min - 1, -1):
            for sub in itertools.combinations(on, m):
                Q = s.p[list(sub)]
                c = Q.mean(axis=0)
                d = _line_direction(r.line)
                t = np.sort((Q - c) @ d)
                if np.min(np.diff(t)) <= 0:
                    continue
                err = _equal_spacing_error(t, _v_on_line(hyp.v_h, c, d))
                if err <= s.tol.cross_ratio_log * 0.3:
                    raise TableLayoutError(
                        f"{rod.role} rod has {m} foosmen: this table breaks the 1-2-3-5-5-3-2-1 "
                        f"layout (METHOD §2) or its layout ({rod.n_men} on the {rod.role} rod); "
                        "describe its layout in the table profile"
                    )


def _finish(
    hyp: _Hyp,
    uv: np.ndarray,
    und: np.ndarray,
    centre: np.ndarray,
    scale: float,
    layout: Layout,
    first: RodSpec,
    y_direction_px: np.ndarray | Mapping[str, np.ndarray] | None,
    mirrored: bool,
) -> FoosmenIdentification:
    # Back to pixels: a line n·p_n + c = 0 with p_n = (p − centre)/scale.
    v = hyp.v_h
    v_px = np.array([v[0] * scale + v[2] * centre[0], v[1] * scale + v[2] * centre[1], v[2]])
    v_px /= np.linalg.norm(v_px)
    # +X: along the transversal, towards the rods with larger index.
    r_first = hyp.rods[first.index]
    other = max((r for r in hyp.rods.values() if r is not r_first), key=lambda r: abs(r.q))
    x_dir = hyp.n0 * np.sign(other.q) * np.sign(other.spec.index - first.index)
    if y_direction_px is None:
        y_ref: np.ndarray | Mapping[str, np.ndarray] = np.array([-x_dir[1], x_dir[0]]) * (
            -1.0 if mirrored else 1.0
        )
    else:
        y_ref = y_direction_px
    rods: dict[str, RodFit] = {}
    idx_all: list[int] = []
    res_all: list[float] = []
    for spec in layout.controlled:
        r = hyp.rods[spec.index]
        P = und[list(r.idx)]
        line_px, rms_px, _ = _through_v(P, v_px)
        if len(P) == 1:
            rms_px = 0.0
        res_all.extend(((P - P.mean(0)) @ line_px[:2]).tolist())
        rods[spec.role] = RodFit(
            spec.role, spec.index, uv[list(r.idx)], np.array(r.idx), line_px, rms_px, float(r.cr_error)
        )
        idx_all.extend(r.idx)
    idx = np.array(idx_all)
    n_terms = sum(max(1, len(r.idx)) for r in hyp.rods.values())
    ident = FoosmenIdentification(
        uv_px=uv[idx],
        uv_undistorted_px=und[idx],
        candidate_index=idx,
        rods=rods,
        vanishing_y_h=v_px,
        x_direction_px=x_dir,
        y_direction_px={},
        residual_px=float(np.sqrt(np.mean(np.square(res_all)))),
        quality=float(1.0 / (1.0 + hyp.score / n_terms)),
        layout=layout,
    )
    return ident.with_y_direction(y_ref)
