"""The rods as a colour-free first anchor: 8 straight lines through one vanishing point.

The rods of every table are long straight steel bars, parallel in 3D and equally spaced
by ``d_r`` (METHOD §2, invariant 1). In any (undistorted) image they are therefore lines
through one vanishing point, and where they cross any transversal line the 8 crossings
are the image of 8 equally spaced points: consecutive quadruples have the cross-ratio
4/3 (eq. 1), equivalently the crossings are a 1D projective image of ``0, 1, …, 7``.
That needs no colour: it holds for silver, black or chromed rods, any team colours,
any field.

Detection (on a copy downscaled to a fixed working size, so the cost does not grow with
the image): line segments (LSD) → undistorted endpoints (division model, eq. 5) →
collinear segments merged into lines → the family through one vanishing point with the
most length → 8 of them chosen by the 1D projective fit of ``0..7`` → each rod's
straightness after undistortion as a self-check. Where a 9th line continues the 8 lines'
spacing (a table's front or end edge about one spacing beyond a keeper rod fits eq. 1 as
well as the keeper rod does), the reading shifted by one is returned too: which of the two
is the rods is for the foosmen on them to say (:func:`foosworld.offline.scene.choose_reading`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations

import cv2
import numpy as np

WORK_SIZE_PX = 960
"""Long side of the working copy: rods a few px thick, spacings tens of px at any input size."""


@dataclass(frozen=True)
class RodLines:
    """8 rod lines in one frame (undistorted full-resolution pixels).

    ``lines_h``: (8, 3) homogeneous lines ``a u + b v + c = 0`` with ``(a, b)`` unit,
    ordered along the transversal; ``vanishing_h``: (3,) their common point (may be at
    infinity); ``support_px``: (8,) segment length found on each line (full-res px);
    ``extent_px``: (8, 2, 2) the two ends of each rod's detected segments;
    ``fit_rms``: RMS of the 1D projective fit of 0..7, in rod spacings;
    ``straight_rms_px``: RMS distance of each rod's segment endpoints from its line
    (undistorted px): the straightness self-check.
    """

    lines_h: np.ndarray
    vanishing_h: np.ndarray
    support_px: np.ndarray
    extent_px: np.ndarray
    fit_rms: float
    straight_rms_px: np.ndarray

    @property
    def n_rods(self) -> int:
        return int(len(self.lines_h))


@dataclass(frozen=True)
class RodSearch:
    """Outcome of :func:`find_rod_lines`: the 8 rods, or how many were found and why not more."""

    rods: RodLines | None
    n_found: int
    reason: str
    other_lines_h: np.ndarray | None = None
    other_length_px: np.ndarray | None = None
    other_ends_px: np.ndarray | None = None
    alternatives: tuple[RodLines, ...] = ()
    """The other readings of the same equally spaced family: the 8 lines shifted by one rod
    where a 9th line lies where the family's next one would (:func:`shifted_by_one`)."""


def working_scale(image_size_px: tuple[int, int]) -> float:
    """Factor from full-resolution pixels to the working copy (≤ 1)."""
    return min(1.0, WORK_SIZE_PX / float(max(image_size_px)))


def _segments(gray_small: np.ndarray) -> np.ndarray:
    """LSD segments (N, 4) u1 v1 u2 v2 in working px."""
    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    seg = lsd.detect(gray_small)[0]
    if seg is None:
        return np.zeros((0, 4))
    return seg.reshape(-1, 4).astype(float)


def _line_through(pts: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted total-least-squares line (3,) through points (N, 2), (a, b) unit."""
    c = np.average(pts, axis=0, weights=w)
    d = pts - c
    cov = (d * w[:, None]).T @ d
    evals, evecs = np.linalg.eigh(cov)
    n = evecs[:, 0]
    return np.array([n[0], n[1], -n @ c])


@dataclass
class _Line:
    pts: list[np.ndarray]
    wts: list[float]
    line: np.ndarray
    length: float


def _merge_collinear(seg: np.ndarray, tol_px: float, max_angle_rad: float) -> list[_Line]:
    """Greedy merge of segments (N, 4) lying on one line, longest first.

    Each line keeps running length-weighted moments of its endpoints, so adding a segment
    refits it in O(1) and each segment is tested against all lines at once.
    """
    p1, p2 = seg[:, :2], seg[:, 2:]
    length = np.linalg.norm(p2 - p1, axis=1)
    cap = len(seg)
    lines = np.zeros((cap, 3))
    mom = np.zeros((cap, 6))  # Σw, Σwu, Σwv, Σwuu, Σwuv, Σwvv
    members: list[list[int]] = []
    n = 0
    sin_max = np.sin(max_angle_rad)
    for k in np.argsort(-length):
        a, b, L = p1[k], p2[k], float(length[k])
        d = (b - a) / max(L, 1e-9)
        if n:
            nl = lines[:n, :2]
            ok = np.abs(nl @ d) <= sin_max
            ok &= np.maximum(np.abs(nl @ a + lines[:n, 2]), np.abs(nl @ b + lines[:n, 2])) <= tol_px
            hit = np.flatnonzero(ok)
        else:
            hit = np.zeros(0, int)
        if len(hit):
            i = int(hit[0])
        else:
            i = n
            n += 1
            members.append([])
        members[i].append(int(k))
        for q in (a, b):
            mom[i] += L * np.array([1.0, q[0], q[1], q[0] * q[0], q[0] * q[1], q[1] * q[1]])
        w, su, sv, suu, suv, svv = mom[i]
        c = np.array([su / w, sv / w])
        cov = np.array(
            [[suu / w - c[0] ** 2, suv / w - c[0] * c[1]], [suv / w - c[0] * c[1], svv / w - c[1] ** 2]]
        )
        nrm = np.linalg.eigh(cov)[1][:, 0]
        lines[i] = [nrm[0], nrm[1], -nrm @ c]
    out = []
    for i in range(n):
        idx = members[i]
        pts = [q for k in idx for q in (p1[k], p2[k])]
        wts = [float(length[k]) for k in idx for _ in (0, 1)]
        out.append(_Line(pts, wts, lines[i].copy(), float(length[idx].sum())))
    return out


def _vanishing_family(lines: np.ndarray, weight: np.ndarray, tol_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The vanishing point (3,) with the most line length through it, and the inlier mask.

    Every pair of the longest lines proposes a point; a line passes through a point when
    the direction to it from the line's middle differs by less than ``tol_rad``.
    """
    n = len(lines)
    order = np.argsort(-weight)[: min(n, 30)]
    mids = np.array([ln[3:5] for ln in lines])
    dirs = np.array([[ln[1], -ln[0]] for ln in lines])
    pairs = np.array(list(combinations(order, 2)), int).reshape(-1, 2)
    best, best_in = np.array([0.0, 0.0, 0.0]), np.zeros(n, bool)
    if not len(pairs):
        return best, best_in
    homog = np.array([ln[:3] for ln in lines])
    v = np.cross(homog[pairs[:, 0]], homog[pairs[:, 1]])  # (P, 3) every pair's crossing
    norm = np.linalg.norm(v, axis=1)
    valid = norm > 0
    v = np.where(valid[:, None], v / np.where(valid, norm, 1.0)[:, None], 0.0)
    # direction from each line's middle towards v (handles v at infinity: v[2] = 0)
    to_v = v[:, None, :2] - mids[None, :, :] * v[:, None, 2:3]  # (P, n, 2)
    nv = np.linalg.norm(to_v, axis=2)
    ok = nv > 1e-12
    cosang = np.where(ok, np.abs(np.sum(to_v * dirs[None], axis=2)) / np.where(ok, nv, 1.0), 0.0)
    inl = (cosang > np.cos(tol_rad)) & valid[:, None]
    score = np.where(valid, inl.astype(float) @ weight, -1.0)
    k = int(np.argmax(score))  # the first of equal scores, as the pair-by-pair scan kept
    if score[k] < 0:
        return best, best_in
    return v[k], inl[k]


def select_equally_spaced(
    t: np.ndarray, weight: np.ndarray, n_rods: int = 8, tol_spacing: float = 0.12, max_lines: int = 24
) -> tuple[np.ndarray, float] | None:
    """Indices (n_rods,) of the lines whose crossings t (N,) are a projective image of 0..n−1.

    Any three lines taken as rods ``k0, k0+g1, k0+g1+g2`` fix a 1D homography
    ``t = (p k + q)/(r k + 1)`` (eq. 1: the cross-ratio of equally spaced points is
    projectively invariant); the hypothesis that explains the most rods (each within
    ``tol_spacing`` of its local spacing), then the most line length, wins. Only the
    ``max_lines`` longest lines are tried (the rods cross the whole table). Returns
    (indices, -1 where a rod has no line; RMS residual in spacings) or None.
    """
    cand = np.argsort(-weight)[:max_lines]
    order = cand[np.argsort(t[cand])]
    ts, ws = t[order], weight[order]
    m = len(ts)
    if m < 3:
        return None
    tri = np.array(list(combinations(range(m), 3)))
    gaps = [(g1, g2) for g1 in (1, 2, 3) for g2 in (1, 2, 3) if g1 + g2 <= n_rods - 1]
    best_key, best = (-1, -1.0), None
    for g1, g2 in gaps:
        k3 = np.array([0.0, g1, g1 + g2])
        tt = ts[tri]  # (B, 3)
        A = np.stack([np.broadcast_to(k3, tt.shape), np.ones_like(tt), -k3 * tt], axis=-1)
        det = np.linalg.det(A)
        ok = np.abs(det) > 1e-9
        if not ok.any():
            continue
        pqr = np.linalg.solve(A[ok], tt[ok][..., None])[..., 0]  # (B', 3)
        tri_ok = tri[ok]
        for k0 in range(0, n_rods - g1 - g2):
            k = np.arange(n_rods, dtype=float) - k0
            den = pqr[:, 2:3] * k + 1.0
            good = np.all(den > 0, axis=1)
            pred = (pqr[:, 0:1] * k + pqr[:, 1:2]) / np.where(den > 0, den, 1.0)
            step = np.diff(pred, axis=1)
            good &= np.all(step > 0, axis=1)
            spacing = np.concatenate([step[:, :1], 0.5 * (step[:, 1:] + step[:, :-1]), step[:, -1:]], axis=1)
            j = np.clip(np.searchsorted(ts, pred), 1, m - 1)
            jj = np.where(np.abs(ts[j - 1] - pred) < np.abs(ts[j] - pred), j - 1, j)
            err = np.abs(ts[jj] - pred) / np.where(spacing > 0, spacing, 1.0)
            hit = (err < tol_spacing) & good[:, None]
            n_hit = hit.sum(axis=1)
            sup = np.sum(np.where(hit, ws[jj], 0.0), axis=1)
            score = n_hit * (1.0 + ws.sum()) + sup
            b = int(np.argmax(score))
            key = (int(n_hit[b]), float(sup[b]))
            if key > best_key:
                rms = float(np.sqrt(np.mean(err[b][hit[b]] ** 2))) if n_hit[b] else np.inf
                best_key, best = key, (np.where(hit[b], order[jj[b]], -1), rms)
                _ = tri_ok
    return best


def _projective_fit(t: np.ndarray) -> np.ndarray:
    """(p, q, r) of the 1D homography ``t = (p k + q)/(r k + 1)`` fitted to t_k, k = 0..n−1 (eq. 1).

    Linear least squares in p, q, r of ``p k + q − r k t = t``."""
    k = np.arange(len(t), dtype=float)
    A = np.stack([k, np.ones_like(k), -k * t], axis=1)
    return np.asarray(np.linalg.lstsq(A, t, rcond=None)[0])


def _projective_at(pqr: np.ndarray, k: np.ndarray | float) -> np.ndarray:
    k = np.asarray(k, float)
    return np.asarray((pqr[0] * k + pqr[1]) / (pqr[2] * k + 1.0))


def _fit_rms(t: np.ndarray, idx: np.ndarray) -> float:
    """RMS residual (in local spacings) of the 1D projective fit of 0..n−1 to t[idx]."""
    ts = t[idx]
    pqr = _projective_fit(ts)
    pred = _projective_at(pqr, np.arange(len(ts)))
    spacing = np.gradient(pred)
    return float(np.sqrt(np.mean(((ts - pred) / np.where(spacing != 0, spacing, 1.0)) ** 2)))


def _fit_max_err(ts: np.ndarray) -> float:
    """Largest residual (in local spacings) of the 1D projective fit of 0..n−1 to ts (ascending)."""
    pqr = _projective_fit(ts)
    k = np.arange(len(ts), dtype=float)
    if np.any(pqr[2] * k + 1.0 <= 0):  # a pole between the rods: no projective image of 0..n−1
        return float("inf")
    pred = _projective_at(pqr, k)
    spacing = np.gradient(pred)
    if np.any(spacing <= 0):
        return float("inf")
    return float(np.max(np.abs(ts - pred) / spacing))


def shifted_by_one(
    t: np.ndarray, idx: np.ndarray, tol_spacing: float = 0.12, n_next: int = 3
) -> list[np.ndarray]:
    """The rods' readings shifted by one: 8 lines that drop one end rod and take a 9th line beyond
    the other, and are equally spaced too.

    ``t``: the line crossings along the transversal, ascending; ``idx``: (n,) the chosen
    rods' indices into t, ascending. A shifted window is a reading when the 1D homography
    of 0..n−1 fitted to it (eq. 1) leaves every line within ``tol_spacing`` of its local
    spacing (the selection's tolerance); of the ``n_next`` nearest lines beyond an end, the
    best fitting one. A table's front or end edge seen about one spacing beyond a keeper rod
    fits as well as the keeper rod itself, so the 8 rods may be either window: which is for
    the foosmen on them to say (a table edge carries none). Returns 0, 1 or 2 index arrays.
    """
    n = len(idx)
    if n < 3 or np.any(idx < 0):
        return []
    out = []
    for side in (-1, 1):
        beyond = np.flatnonzero(t < t[idx[0]]) if side < 0 else np.flatnonzero(t > t[idx[-1]])
        beyond = beyond[np.argsort(np.abs(t[beyond] - t[idx[0] if side < 0 else idx[-1]]))][:n_next]
        best: tuple[float, np.ndarray] | None = None
        for j in beyond:
            alt = np.concatenate([[j], idx[:-1]]) if side < 0 else np.concatenate([idx[1:], [j]])
            err = _fit_max_err(t[alt])
            if err < tol_spacing and (best is None or err < best[0]):
                best = (err, alt.astype(int))
        if best is not None:
            out.append(best[1])
    return out


def _rod_lines(
    pts: list[np.ndarray], wts: list[np.ndarray], support: list[float], vanishing: np.ndarray, rms: float
) -> RodLines:
    """:class:`RodLines` from each rod's segment endpoints (N_i, 2) and their weights."""
    rod_lines, extent, straight = [], [], []
    for P, w in zip(pts, wts, strict=True):
        rod = _line_through(P, w)
        rod = rod / np.linalg.norm(rod[:2])
        rod_lines.append(rod)
        d = np.array([rod[1], -rod[0]])
        proj = P @ d
        foot = P - (P @ rod[:2] + rod[2])[:, None] * rod[:2]
        extent.append(np.array([foot[np.argmin(proj)], foot[np.argmax(proj)]]))
        straight.append(float(np.sqrt(np.average((P @ rod[:2] + rod[2]) ** 2, weights=w))))
    # one direction along all rods (the first rod's), so stations compare across rods
    d_ref = extent[0][1] - extent[0][0]
    extent = [e if (e[1] - e[0]) @ d_ref >= 0 else e[::-1].copy() for e in extent]
    return RodLines(
        np.array(rod_lines), vanishing, np.array(support), np.array(extent), rms, np.array(straight)
    )


def find_rod_lines(
    image: np.ndarray,
    undistort: Callable[[np.ndarray], np.ndarray] | None = None,
    n_rods: int = 8,
) -> RodSearch:
    """The table's rods in one BGR frame (H, W, 3) as lines through one vanishing point.

    ``undistort`` maps distorted full-resolution pixels (N, 2) to undistorted ones
    (eq. 5); None for a lens without distortion.
    """
    H, W = image.shape[:2]
    s = working_scale((W, H))
    small = cv2.resize(image, (round(W * s), round(H * s)), interpolation=cv2.INTER_AREA) if s < 1 else image
    gray = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY) if small.ndim == 3 else small
    seg = _segments(gray)
    diag = float(np.hypot(*gray.shape))
    if len(seg):
        seg = seg[np.linalg.norm(seg[:, 2:] - seg[:, :2], axis=1) > 0.02 * diag]
    if len(seg) < 3:
        return RodSearch(None, 0, "no straight edges in the picture")
    full = seg / s
    if undistort is not None:
        full = undistort(full.reshape(-1, 2)).reshape(-1, 4)
    # merge tolerance: a rod's thickness in the working copy, in full-res px
    merged = _merge_collinear(full, tol_px=2.5 / s, max_angle_rad=np.deg2rad(1.0))
    lines = []
    for ln in merged:
        P = np.array(ln.pts)
        d = np.array([ln.line[1], -ln.line[0]])
        proj = P @ d
        mid = P[np.argmin(proj)] + 0.5 * (proj.max() - proj.min()) * d
        lines.append(np.array([*ln.line, *mid, proj.min(), proj.max()]))
    L = np.array([ln.length for ln in merged])
    keep = L > 0.08 * diag / s
    if keep.sum() < 3:
        return RodSearch(None, int(keep.sum()), "fewer than 3 long straight lines")
    lines_arr = np.array(lines)[keep]
    merged_k = [m for m, k in zip(merged, keep, strict=True) if k]
    L = L[keep]
    v, inl = _vanishing_family(lines_arr, L, tol_rad=np.deg2rad(1.0))
    fam = np.flatnonzero(inl)
    if len(fam) < 3:
        return RodSearch(None, len(fam), "no family of long lines through one vanishing point")
    # the transversal: through the family's length-weighted centre, across the mean direction
    dirs = np.array([[lines_arr[i][1], -lines_arr[i][0]] for i in fam])
    dirs *= np.sign(dirs @ dirs[np.argmax(L[fam])])[:, None]
    dmean = np.average(dirs, axis=0, weights=L[fam])
    dmean /= np.linalg.norm(dmean)
    centre = np.average(lines_arr[fam, 3:5], axis=0, weights=L[fam])
    nrm = np.array([-dmean[1], dmean[0]])
    t = []
    for i in fam:
        ln = lines_arr[i][:3]
        den = ln[:2] @ nrm
        t.append(-(ln[:2] @ centre + ln[2]) / den if abs(den) > 1e-9 else np.inf)
    t_arr = np.array(t)
    ok = np.isfinite(t_arr)
    fam, t_arr = fam[ok], t_arr[ok]
    # a rod gives two edges (its top and bottom): merge crossings closer than a rod's width
    groups: list[list[int]] = []
    for j in np.argsort(t_arr):
        if groups and t_arr[j] - t_arr[groups[-1][-1]] < 4.0 / s:
            groups[-1].append(j)
        else:
            groups.append([j])
    g_t = np.array([np.average(t_arr[g], weights=L[fam[g]]) for g in groups])
    g_w = np.array([L[fam[g]].sum() for g in groups])
    sel = select_equally_spaced(g_t, g_w, n_rods)
    if sel is None:
        return RodSearch(None, 0, "the long lines are not equally spaced rods")
    idx, rms = sel
    n_found = int(np.sum(idx >= 0))
    if n_found < n_rods:
        return RodSearch(
            None, n_found, f"{n_found} of {n_rods} rods found: is the whole table in the picture?"
        )

    def rods_of(sel_idx: np.ndarray, rms: float) -> RodLines:
        P_all = [np.vstack([np.array(merged_k[fam[j]].pts) for j in groups[gi]]) for gi in sel_idx]
        w_all = [np.concatenate([np.array(merged_k[fam[j]].wts) for j in groups[gi]]) for gi in sel_idx]
        sup = [float(sum(merged_k[fam[j]].length for j in groups[gi])) for gi in sel_idx]
        return _rod_lines(P_all, w_all, sup, v, rms)

    primary = rods_of(idx, rms)
    alternatives = tuple(rods_of(alt, _fit_rms(g_t, alt)) for alt in shifted_by_one(g_t, idx))
    others = np.flatnonzero(~inl)
    ends = []
    for i in others:
        P = np.array(merged_k[i].pts)
        ln = lines_arr[i][:3]
        d = np.array([ln[1], -ln[0]])
        proj = P @ d
        ends.append(np.array([P[np.argmin(proj)], P[np.argmax(proj)]]))
    return RodSearch(
        primary,
        n_rods,
        "8 rods: equally spaced lines through one vanishing point",
        lines_arr[others, :3],
        L[others],
        np.array(ends).reshape(-1, 2, 2),
        alternatives,
    )
