"""Re-detect the identified foosmen for the world-model update (METHOD §5 "afterwards", §7.3).

After identification the foosmen need no invariants any more: the world model
predicts where each one is for the current α's, and the tracker looks for a blob of
the team colour near each prediction, in small windows only (fast enough for the
slow update loop on a full 1080 × 1440 frame). A foosman with no blob near its
prediction — hidden by a hand, or the camera moved — is reported missing, never
guessed; deciding whether the model is stale is the caller's job.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from foosworld.interfaces import Frame
from foosworld.vision.blobs import find_blobs
from foosworld.vision.colour import ColourModel


@dataclass(frozen=True)
class TrackResult:
    """One update.

    ``uv_px``: (M, 2) detected centroids in full-frame pixels (NaN where missing);
    ``found``: (M,) bool; ``predicted_uv_px``: (M, 2) where they were looked for;
    ``area_px``: (M,) blob areas (NaN where missing).
    """

    uv_px: np.ndarray
    found: np.ndarray
    predicted_uv_px: np.ndarray
    area_px: np.ndarray

    @property
    def missing(self) -> np.ndarray:
        """Indices (METHOD §3 order) of the foosmen not found."""
        return np.nonzero(~self.found)[0]


class FoosmenTracker:
    """Colour detection near predicted positions.

    Parameters
    ----------
    colour : the team's colour model.
    uv_px : (M, 2) positions from identification (full-frame pixels).
    area_px : (M,) or scalar expected blob area; default: learned on the first update.
    search_radius_px : half-size of each search window; default 0.45 × the smallest
        distance between two foosmen in ``uv_px`` (so a window never reaches a neighbour).
    """

    def __init__(
        self,
        colour: ColourModel,
        uv_px: np.ndarray,
        *,
        area_px: np.ndarray | float | None = None,
        search_radius_px: float | None = None,
        open_px: int = 3,
        close_px: int = 5,
        area_bounds: tuple[float, float] = (0.3, 3.0),
    ) -> None:
        self.colour = colour
        self.uv_px = np.asarray(uv_px, dtype=float).reshape(-1, 2).copy()
        m = len(self.uv_px)
        if search_radius_px is None:
            d = np.linalg.norm(self.uv_px[:, None] - self.uv_px[None], axis=2)
            d[np.arange(m), np.arange(m)] = np.inf
            search_radius_px = 0.45 * float(d.min()) if m > 1 else 40.0
        self.radius_px = float(search_radius_px)
        self.area_px = None if area_px is None else np.broadcast_to(np.asarray(area_px, float), (m,)).copy()
        self.open_px, self.close_px = open_px, close_px
        self.area_bounds = area_bounds

    def update(self, frame: Frame, predicted_uv_px: np.ndarray | None = None) -> TrackResult:
        """Detect each foosman near its prediction (default: where it was last found)."""
        pred = self.uv_px if predicted_uv_px is None else np.asarray(predicted_uv_px, float).reshape(-1, 2)
        img = frame.image
        h, w = img.shape[:2]
        off = frame.offset_px
        # Windows reach a blob's size beyond the search radius, so a blob near the edge is
        # not cut (a biased centroid); fragments split by the rod are merged (blobs.find_blobs).
        size = float(np.sqrt(np.nanmedian(self.area_px))) if self.area_px is not None else self.radius_px
        r = int(np.ceil(self.radius_px + size))
        cand_uv: list[np.ndarray] = []
        cand_area: list[float] = []
        for p in pred:
            if not np.all(np.isfinite(p)):
                continue
            cu, cv = np.round(p - off).astype(int)
            x0, y0, x1, y1 = max(cu - r, 0), max(cv - r, 0), min(cu + r + 1, w), min(cv + r + 1, h)
            if x1 <= x0 or y1 <= y0:
                continue
            blobs = find_blobs(
                self.colour.mask(img[y0:y1, x0:x1]),
                open_px=self.open_px,
                close_px=self.close_px,
                min_area_px=4.0,
                merge_gap_px=0.5 * size,
            )
            for uv_b, a_b in zip(blobs.uv_px, blobs.area_px, strict=True):
                cand_uv.append(uv_b + (x0, y0) + off)
                cand_area.append(float(a_b))
        m = len(pred)
        uv = np.full((m, 2), np.nan)
        area = np.full(m, np.nan)
        found = np.zeros(m, bool)
        if cand_uv:
            C = np.array(cand_uv)
            A = np.array(cand_area)
            # A blob seen from two overlapping windows appears twice: keep one.
            _, first = np.unique(np.round(C, 3), axis=0, return_index=True)
            C, A = C[first], A[first]
            cost = np.linalg.norm(pred[:, None] - C[None], axis=2)
            bad = ~np.isfinite(cost) | (cost > self.radius_px * np.sqrt(2))
            if self.area_px is not None:
                lo, hi = self.area_bounds
                bad |= (A[None] < lo * self.area_px[:, None]) | (A[None] > hi * self.area_px[:, None])
            else:
                bad |= (A < 0.25 * np.median(A))[None]  # drop specks before sizes are known
            big = 1e9
            rows, cols = linear_sum_assignment(np.where(bad, big, cost))
            for i, j in zip(rows, cols, strict=True):
                if not bad[i, j]:
                    uv[i], area[i], found[i] = C[j], A[j], True
        if self.area_px is None and found.sum() >= max(1, m // 2):
            self.area_px = np.where(found, area, np.nanmedian(area))
        self.uv_px = np.where(found[:, None], uv, pred)
        return TrackResult(uv, found, pred.copy(), area)
