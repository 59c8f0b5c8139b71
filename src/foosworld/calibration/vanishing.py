"""f from the vanishing points of the table's two axes: a check on eq. 9 that needs no eq. 12.

Eq. 7 says that the images ``n_w``, ``n_h`` of two orthogonal world directions are orthogonal
under ``K⁻ᵀK⁻¹``; written for the directions' vanishing points ``v_X``, ``v_Y`` (pixels) and
the principal point ``p`` it is ``f² = −(v_X − p)·(v_Y − p)``. Eq. 9 takes both points from one
rectangle of foosmen (first man at α = 0, last at α = 1 on two rods), so it holds only where
the rods reach equally far (eq. 12); real tables keep eq. 12 to about 1 % (METHOD §8), and
1 % of reach moves eq. 9's f by about 10 % in a mildly tilted view.

Here each vanishing point comes from lines that are parallel in the world whatever the
table's strokes and spacings and whatever depth the foosmen's blobs lie at:

* ``v_Y`` (along the rods): the foosmen's own tracks. A foosman's blob slides along a
  line parallel to its rod as α changes, whatever its depth below the rod.
* ``v_X`` (across the rods): the long straight edges parallel to the side walls (the walls'
  edges, their shadows, painted side lines), picked out as the straight edges whose direction
  in the image is the rod plane's X direction there (by the rod-plane homography of
  :func:`~foosworld.calibration.sightings.fit_sightings`), and joined into whole lines across
  the rods that cut them.

Both estimates assume the principal point at the image centre (METHOD §4), so they share
that error; what they do not share is eq. 12. :func:`focal_from_vanishing_points` returns f
with a Monte-Carlo std from the lines' own scatter (widened by the Birge ratio when the lines
do not meet in one point as well as their noise allows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.calibration.distortion import ArcSettings, chains_of_edges, edge_map
from foosworld.camera import undistort_px

LINE_NOISE_PX = 0.3
"""Least edge-localisation noise assumed for a line's direction (px)."""
MAX_LINE_RMS_PX = 1.0
"""An edge chain further than this from its straight line (after undistortion) is not a line."""
X_DIRECTION_TOL_DEG = 4.0
"""How far an edge may turn from the rod plane's X direction at its place and still count as
parallel to the side walls: the homography comes from foosmen, whose blobs lie a little below
the rods, so its directions are good to a degree or two."""
SAME_LINE_DY = 0.006
"""Segments whose rod-plane Y (d_w) differ by less than this are pieces of one edge (a wall
edge cut by the rods crossing it)."""
MIN_PLAIN_CHAINS = 40
"""Fewer plain edge chains than this: the frame's straight edges lie diagonally (a rolled
camera), and the chains are built again across Canny's staircases (as
:func:`~foosworld.calibration.distortion.frame_arcs` does, on the same edge map)."""
MIN_LINE_EXTENT = 0.35
"""An X line must span this fraction of the rods' extent in the image (rod 0 to rod 7)."""


@dataclass(frozen=True)
class VanishingFocal:
    """Result of :func:`focal_from_vanishing_points`: ``f_px`` and ``f_std_px`` (NaN / inf when
    the two vanishing points give none), how many lines made each point, and ``reason`` when
    there is no estimate."""

    f_px: float
    f_std_px: float
    n_x_lines: int
    n_tracks: int
    reason: str = ""

    @property
    def f_rel_std(self) -> float:
        return self.f_std_px / self.f_px if self.f_px > 0 else math.inf


@dataclass(frozen=True)
class _Line:
    centre: np.ndarray  # (2,) px
    angle: float  # direction angle (rad)
    length_px: float
    n_points: int
    rms_px: float

    def homogeneous(
        self, p: np.ndarray, scale: float, d_angle: float = 0.0, d_off: float = 0.0
    ) -> np.ndarray:
        a = self.angle + d_angle
        n = np.array([-math.sin(a), math.cos(a)])
        c = (self.centre - p) / scale
        return np.array([n[0], n[1], -(n @ c) - d_off / scale])


def _fit_line(pts: np.ndarray) -> _Line:
    c = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - c, full_matrices=False)
    d = vt[0]
    along = (pts - c) @ d
    rms = float(sv[1] / math.sqrt(len(pts))) if len(sv) > 1 else 0.0
    return _Line(c, math.atan2(d[1], d[0]), float(np.ptp(along)), len(pts), rms)


def track_lines(uv_und: np.ndarray, hidden: np.ndarray, min_length_px: float = 10.0) -> list[_Line]:
    """The foosmen's tracks over the rod positions: (M, N, 2) undistorted px, (M, N) hidden."""
    out = []
    for j in range(uv_und.shape[1]):
        ok = ~hidden[:, j] & np.all(np.isfinite(uv_und[:, j]), axis=-1)
        if ok.sum() >= 3:
            line = _fit_line(uv_und[ok, j])
            if line.length_px >= min_length_px:
                out.append(line)
    return out


def _plane_point(Hinv: np.ndarray, uv: np.ndarray) -> np.ndarray:
    q = cv2.perspectiveTransform(np.asarray(uv, float).reshape(1, -1, 2), Hinv)[0]
    return q


def x_lines(image: np.ndarray, lam: float, pp: np.ndarray, homography: np.ndarray) -> list[_Line]:
    """Long straight edges parallel to the rod plane's X axis (the side walls' direction).

    ``homography``: rod plane (rod index, Y in d_w) → undistorted px. Edges whose direction
    at their place is within :data:`X_DIRECTION_TOL_DEG` of the plane's X direction there are
    grouped by their rod-plane Y into whole lines, each fitted to all its pieces.
    """
    H = np.asarray(homography, float)
    Hinv = np.linalg.inv(H)
    settings = ArcSettings()
    edges = edge_map(image, settings)
    chains = chains_of_edges(edges, settings, False)
    if len(chains) < MIN_PLAIN_CHAINS:
        chains = chains_of_edges(edges, settings, True)
    tol = math.radians(X_DIRECTION_TOL_DEG)
    pieces: list[tuple[float, np.ndarray]] = []
    for ch in chains:
        pts = undistort_px(ch, lam, pp)
        seg = _fit_line(pts)
        if seg.rms_px > MAX_LINE_RMS_PX:
            continue
        q = _plane_point(Hinv, seg.centre[None])[0]
        ends = cv2.perspectiveTransform(np.array([[q, q + [0.5, 0.0]]], float), H)[0]
        dx = ends[1] - ends[0]
        turn = abs((seg.angle - math.atan2(dx[1], dx[0]) + math.pi / 2) % math.pi - math.pi / 2)
        if turn <= tol:
            pieces.append((float(q[1]), pts))
    if not pieces:
        return []
    rods = cv2.perspectiveTransform(np.array([[[0.0, 0.5], [7.0, 0.5]]]), H)[0]
    min_extent = MIN_LINE_EXTENT * float(np.linalg.norm(rods[1] - rods[0]))
    pieces.sort(key=lambda t: t[0])
    groups: list[list[np.ndarray]] = [[pieces[0][1]]]
    last_y = pieces[0][0]
    for y, pts in pieces[1:]:
        if y - last_y > SAME_LINE_DY:
            groups.append([])
        groups[-1].append(pts)
        last_y = y
    out = []
    for g in groups:
        pts = np.vstack(g)
        line = _fit_line(pts)
        for _ in range(2):  # drop what a piece brought along that is off the joint line
            n = np.array([-math.sin(line.angle), math.cos(line.angle)])
            off = np.abs((pts - line.centre) @ n)
            keep = off <= max(3.0 * line.rms_px, 1.5)
            if keep.sum() < 0.8 * len(pts) or keep.all():
                break
            pts = pts[keep]
            line = _fit_line(pts)
        if line.length_px >= min_extent and line.rms_px <= MAX_LINE_RMS_PX:
            out.append(line)
    return out


def _meet(lines: list[_Line], p: np.ndarray, scale: float, dang: np.ndarray, doff: np.ndarray) -> np.ndarray:
    """The homogeneous point nearest to all lines (normalised coordinates), length-weighted."""
    L = np.array(
        [
            ln.homogeneous(p, scale, a, o) * math.sqrt(ln.length_px)
            for ln, a, o in zip(lines, dang, doff, strict=True)
        ]
    )
    _, _, vt = np.linalg.svd(L)
    return vt[-1]


def _line_sigmas(lines: list[_Line]) -> tuple[np.ndarray, np.ndarray]:
    """Per line: the std of its direction (rad) and of its offset (px) from its points' noise."""
    s = np.array([max(ln.rms_px, LINE_NOISE_PX) for ln in lines])
    n = np.array([ln.n_points for ln in lines], float)
    length = np.array([max(ln.length_px, 1.0) for ln in lines])
    return s * math.sqrt(12.0) / (length * np.sqrt(n)), s / np.sqrt(n)


def _birge(lines: list[_Line], V: np.ndarray, p: np.ndarray, scale: float, sig_a: np.ndarray) -> float:
    """sqrt(χ²/dof) of the lines' directions about the common point (1 when they meet as their
    noise allows, or with fewer than three lines)."""
    if len(lines) < 3:
        return 1.0
    res = []
    for ln in lines:
        c = (ln.centre - p) / scale
        to = V[:2] - c * V[2]
        a = math.atan2(to[1], to[0]) if np.linalg.norm(to) > 0 else ln.angle
        res.append((ln.angle - a + math.pi / 2) % math.pi - math.pi / 2)
    chi2 = float(np.sum((np.array(res) / sig_a) ** 2))
    return max(1.0, math.sqrt(chi2 / (len(lines) - 2)))


def focal_from_vanishing_points(
    x: list[_Line],
    y: list[_Line],
    image_size_px: tuple[int, int],
    *,
    n_mc: int = 200,
    seed: int = 0,
) -> VanishingFocal:
    """f (eq. 7 as ``f² = −(v_X − p)·(v_Y − p)``, p the image centre) from lines along X and Y."""
    W, H = image_size_px
    p = np.array([W / 2.0, H / 2.0])
    scale = float(max(W, H))
    if len(x) < 2 or len(y) < 2:
        return VanishingFocal(
            math.nan,
            math.inf,
            len(x),
            len(y),
            f"too few straight lines along the table's sides ({len(x)}) or foosman tracks ({len(y)})",
        )
    sx_a, sx_o = _line_sigmas(x)
    sy_a, sy_o = _line_sigmas(y)
    zx, zy = np.zeros(len(x)), np.zeros(len(y))
    Vx, Vy = _meet(x, p, scale, zx, zx), _meet(y, p, scale, zy, zy)
    bx, by = _birge(x, Vx, p, scale, sx_a), _birge(y, Vy, p, scale, sy_a)

    def f_of(vx: np.ndarray, vy: np.ndarray) -> float:
        # normalised coordinates: f² / scale² = −(x_X · x_Y) for finite points
        if abs(vx[2]) < 1e-12 or abs(vy[2]) < 1e-12:
            return math.nan
        f2 = -float(vx[:2] @ vy[:2]) / (vx[2] * vy[2])
        return math.sqrt(f2) * scale if f2 > 0 else math.nan

    f0 = f_of(Vx, Vy)
    if not np.isfinite(f0):
        return VanishingFocal(
            math.nan,
            math.inf,
            len(x),
            len(y),
            "the table's axes converge too little for a focal length (little perspective)",
        )
    rng = np.random.default_rng(seed)
    fs = []
    for _ in range(n_mc):
        vx = _meet(x, p, scale, rng.normal(0, sx_a * bx), rng.normal(0, sx_o * bx))
        vy = _meet(y, p, scale, rng.normal(0, sy_a * by), rng.normal(0, sy_o * by))
        fs.append(f_of(vx, vy))
    arr = np.array(fs)
    if np.mean(~np.isfinite(arr)) > 0.1:
        return VanishingFocal(f0, math.inf, len(x), len(y), "the vanishing points are too uncertain")
    arr = arr[np.isfinite(arr)]
    q16, q84 = np.percentile(arr, [15.87, 84.13])
    return VanishingFocal(f0, float((q84 - q16) / 2.0), len(x), len(y))
