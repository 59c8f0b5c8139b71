"""Virtual L and R images from where each rod was seen at its walls (METHOD §4, §6; invariant 5).

Encoder calibration drives every rod to its left and right wall and takes one image at
each (eq. 2; the L and R images of eq. 7–14). A video of play has no such images, but
every non-keeper rod slides wall to wall (invariant 5) and the keeper between its
stoppers (invariant 6): where a rod is seen at its two extremes over the video is
where it stands at α = 0 and α = 1, *if* it reached both during the video. Rods are
fixed in the image (the camera does not move), so the extremes of different rods, seen
at different times, combine into one L and one R image.

Along a rod's image line, Y maps to the image by a 1-D projectivity, monotone over the
visible table, so the extreme in the image is the extreme in Y. Only sightings of a rod
with all its men found, none partly hidden (blob much smaller than usual, e.g. behind a
wall) and the rod upright (its men on the rod's usual image line: a turned rod swings
the blob centroids off it) count.

Whether a rod really reached its walls is checked by an invariant, not assumed: at
α = 0 the first foosman of *every* multi-man rod is at ``Y = 0`` (METHOD §3: ``Y = α s
+ j δ``), and at α = 1 the last one at ``Y = d_w``. Those points of all rods lie on one
image line each (the images of the lines Y = 0 and Y = d_w). A rod whose extreme is off
the line its other rods' extremes define did not get to that wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foosworld.geometry import line_fit
from foosworld.topology import DEFAULT_LAYOUT, Layout, controlled_slices


@dataclass(frozen=True)
class RodExtremes:
    """One rod's sightings at its extremes.

    ``frames_L``/``frames_R``: indices of the frames averaged for α = 0 / α = 1;
    ``uv_L_px``/``uv_R_px``: (n, 2) mean undistorted pixels of its men there;
    ``travel_px``: image distance between the two; ``usable``: sightings that counted.
    """

    role: str
    frames_L: np.ndarray
    frames_R: np.ndarray
    uv_L_px: np.ndarray
    uv_R_px: np.ndarray
    travel_px: float
    usable: int


@dataclass(frozen=True)
class WallCheck:
    """Distance (in units of the rod's own foosman spacing) of each rod's extreme from the
    wall line through the other rods' extremes; NaN where fewer than two others exist."""

    offset_L: dict[str, float]
    offset_R: dict[str, float]


def usable_sightings(
    uv_px: np.ndarray, area_px: np.ndarray, layout: Layout = DEFAULT_LAYOUT, hidden_frac: float = 0.8
) -> np.ndarray:
    """(F, 11) bool: sightings found, whole (area ≥ ``hidden_frac`` × the man's median) and upright.

    ``uv_px`` (F, 11, 2) undistorted pixels (NaN: not found), ``area_px`` (F, 11).
    Upright: the rod's men centroid lies within ``max(1 px, 3 × MAD)`` of its median
    distance from the rod's median image line (a turned rod moves its blobs across it).
    """
    found = np.all(np.isfinite(uv_px), axis=-1) & np.isfinite(area_px)
    ref = np.nanmedian(np.where(found, area_px, np.nan), axis=0, keepdims=True)
    ok = found & (area_px >= hidden_frac * ref)
    for sl in controlled_slices(layout).values():
        n = sl.stop - sl.start
        if n < 2:
            continue
        rows = np.all(found[:, sl], axis=1)
        if rows.sum() < 3:
            continue
        pts = uv_px[rows][:, sl].reshape(-1, 2)
        c, d = line_fit(pts)
        nrm = np.array([-d[1], d[0]])
        off = np.nanmean((uv_px[:, sl] - c) @ nrm, axis=1)
        med = np.nanmedian(off[rows])
        mad = np.nanmedian(np.abs(off[rows] - med))
        upright = np.abs(off - med) <= max(1.0, 3.0 * 1.4826 * mad)
        ok[:, sl] &= upright[:, None]
    return ok


def rod_extremes(
    uv_px: np.ndarray,
    usable: np.ndarray,
    y_direction_px: dict[str, np.ndarray],
    layout: Layout = DEFAULT_LAYOUT,
    dwell_px: float = 0.3,
) -> dict[str, RodExtremes]:
    """Per controlled rod, its men where it was seen furthest towards −Y and +Y.

    ``uv_px`` (F, 11, 2) undistorted, ``usable`` (F, 11) from :func:`usable_sightings`,
    ``y_direction_px`` role → (2,) image direction of +Y. Sightings within ``dwell_px`` of
    the extreme (a rod resting against its wall) are averaged, which halves the noise of
    a rod that stays there a few frames.
    """
    out: dict[str, RodExtremes] = {}
    for rod in layout.controlled:
        sl = controlled_slices(layout)[rod.role]
        rows = np.nonzero(np.all(usable[:, sl], axis=1))[0]
        if len(rows) < 2:
            continue
        d = np.asarray(y_direction_px[rod.role], float)
        t = (uv_px[rows][:, sl] @ d).mean(axis=1)
        lo, hi = rows[t <= t.min() + dwell_px], rows[t >= t.max() - dwell_px]
        uv_L = uv_px[lo][:, sl].mean(axis=0)
        uv_R = uv_px[hi][:, sl].mean(axis=0)
        travel = float(np.linalg.norm(uv_R.mean(axis=0) - uv_L.mean(axis=0)))
        out[rod.role] = RodExtremes(rod.role, lo, hi, uv_L, uv_R, travel, len(rows))
    return out


def check_walls(
    extremes: dict[str, RodExtremes],
    layout: Layout = DEFAULT_LAYOUT,
    more_L_px: np.ndarray | None = None,
    more_R_px: np.ndarray | None = None,
) -> WallCheck:
    """Leave-one-out distance of each multi-man rod's wall point from the others' wall line.

    ``more_L_px``/``more_R_px``: (M, 2) further undistorted points known to lie on the
    lines Y = 0 / Y = d_w, e.g. the opponent's rods at their walls (the opponent's α = 0
    wall is our Y = d_w: it faces the other way). With our three multi-man rods alone one
    rod short of a wall bends every leave-one-out line, so all three look suspect; the
    opponent's rods tell which one it is.
    """
    multi = [r for r in layout.controlled if r.n_men >= 2 and r.role in extremes]
    more = {"L": np.zeros((0, 2)) if more_L_px is None else np.asarray(more_L_px, float).reshape(-1, 2)}
    more["R"] = np.zeros((0, 2)) if more_R_px is None else np.asarray(more_R_px, float).reshape(-1, 2)
    res: list[dict[str, float]] = []
    for side in ("L", "R"):
        pts = {}
        for r in multi:
            e = extremes[r.role]
            pts[r.role] = e.uv_L_px[0] if side == "L" else e.uv_R_px[-1]
        offs: dict[str, float] = {}
        for r in multi:
            others = np.vstack(
                [np.array([p for k, p in pts.items() if k != r.role]).reshape(-1, 2), more[side]]
            )
            e = extremes[r.role]
            uv = e.uv_L_px if side == "L" else e.uv_R_px
            spacing = float(np.median(np.linalg.norm(np.diff(uv, axis=0), axis=1)))
            if len(others) < 2 or not spacing > 0:
                offs[r.role] = float("nan")
                continue
            c, d = _robust_line(others)
            # distance along the rod (how far short of the wall), not across the table
            rod_d = uv[-1] - uv[0]
            rod_d /= np.linalg.norm(rod_d)
            denom = rod_d[0] * d[1] - rod_d[1] * d[0]
            p = pts[r.role]
            if abs(denom) < 1e-9:
                offs[r.role] = float("nan")
                continue
            # p + s·rod_d meets the line c + u·d: solve for s
            w = c - p
            s = (w[0] * d[1] - w[1] * d[0]) / denom
            offs[r.role] = float(abs(s) / spacing)
        res.append(offs)
    return WallCheck(res[0], res[1])


def _robust_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point (2,), unit direction (2,)) of the line through ≥ 2 points; from 4 on, least
    median of squares over point pairs, so one rod short of its wall does not bend it."""
    if len(pts) < 4:
        return line_fit(pts)
    best, best_cost = (pts[0], pts[1] - pts[0]), np.inf
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = pts[j] - pts[i]
            d = d / np.linalg.norm(d)
            dist = np.abs((pts - pts[i]) @ np.array([-d[1], d[0]]))
            cost = float(np.median(dist))
            if cost < best_cost:
                best, best_cost = (pts[i], d), cost
    p, d = best
    dist = np.abs((pts - p) @ np.array([-d[1], d[0]]))
    inliers = pts[dist <= max(3.0 * 1.4826 * best_cost, 0.5)]
    return line_fit(inliers) if len(inliers) >= 2 else (p, d)
