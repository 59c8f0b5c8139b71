"""The ball in a real video without a model: found by shape and motion, then by its colour (METHOD §5).

The rods-first reading (:mod:`.scene`) gives, per stable segment, the field's outline, the
colour clusters of the field, the rods and the foosmen, and the foosmen's width. The ball
is looked for only inside the field and only where the whole field is in view:

* only what differs from the segment's still background (the median of some of its
  frames) is kept: field lines, the centre spot and the rods never move, a ball in play
  does (a ball resting for most of a segment is missed);
* of that, only pixels of none of the foosmen's or the field's colours (invariant 8: the
  ball's colour is distinct from both teams and the field);
* a ball is a compact blob of about a foosman's width (invariant 8), 0.3–2× the area of
  that disc (partly hidden under a rod or a foosman, or blurred).

The first time, the ball's colour is learned as the colour cluster most blobs of that
shape have over several frames (the ball recurs, a hand or a shadow does not); after
that each frame's ball is the best blob of that colour.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from foosworld.vision.rodteams import nearest_cluster

MOVED_OVER_NOISE = 6.0
"""A pixel moved when it differs from the background by this many times the median difference."""

AREA_RANGE = (0.3, 2.0)
"""A ball blob's area over π r² (r: half a foosman's width): partly hidden … blurred."""

REST_BALL_SIZES = 2.0
"""Half-side of the window (in ball radii) about the last position where a still ball is kept."""

LEARN_FRAMES = 3
"""Frames with ball-shaped candidates needed before the ball's colour is learned."""


def _lab(bgr: np.ndarray) -> np.ndarray:
    lab = cv2.cvtColor(bgr.reshape(-1, 1, 3), cv2.COLOR_BGR2LAB).reshape(-1, 3).astype(np.float32)
    lab[:, 0] *= 100.0 / 255.0
    lab[:, 1:] -= 128.0
    return lab


def moved_mask(image: np.ndarray, background: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """(H, W) bool: inside the field and different from the still background.

    The threshold is relative: the median difference over the field (image noise and
    compression) times :data:`MOVED_OVER_NOISE`.
    """
    diff = cv2.absdiff(image, background).max(axis=2)
    noise = float(np.median(diff[inside])) + 1.0 if inside.any() else 1.0
    return (diff > MOVED_OVER_NOISE * noise) & inside


@dataclass
class SceneBall:
    """Per-frame ball of a video read rods first (working-copy px)."""

    ball_clusters: tuple[int, ...] | None = None
    votes: dict[int, float] = field(default_factory=dict)
    frames_voted: int = 0
    last_uv: np.ndarray | None = None
    segment: int = -1
    last_score: float = 1.0

    def _blobs(
        self, image: np.ndarray, moved: np.ndarray, centres: np.ndarray, allowed: np.ndarray, r_exp: float
    ) -> list[tuple[np.ndarray, float, int]]:
        """Ball-shaped blobs of allowed colours: (centre (2,), score, dominant cluster)."""
        ys, xs = np.nonzero(moved)
        if not len(ys):
            return []
        lab = _lab(image[ys, xs])
        cl = nearest_cluster(lab, centres)
        keep = allowed[cl]
        raw = np.zeros(moved.shape, np.uint8)
        raw[ys[keep], xs[keep]] = 1
        mask = cv2.morphologyEx(raw, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        n, lbl, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        area0 = np.pi * r_exp * r_exp
        cl_img = np.full(moved.shape, -1, np.int32)
        cl_img[ys, xs] = cl
        out = []
        for j in range(1, n):
            a = float(stats[j, cv2.CC_STAT_AREA])
            w, h = stats[j, cv2.CC_STAT_WIDTH], stats[j, cv2.CC_STAT_HEIGHT]
            if not AREA_RANGE[0] * area0 <= a <= AREA_RANGE[1] * area0:
                continue
            # compact: neither a line nor a sliver (a disc fills π/4 of its box)
            fill = a / float(w * h)
            aspect = max(w, h) / max(1.0, min(w, h))
            if fill < 0.45 or aspect > 2.2:
                continue
            c = cl_img[lbl == j]
            c = c[c >= 0]
            dom = int(np.bincount(c).argmax()) if len(c) else -1
            size_fit = 1.0 - abs(np.log(a / area0)) / np.log(AREA_RANGE[1] / AREA_RANGE[0])
            out.append((np.array(cents[j], float), float(fill * size_fit), dom))
        return out

    def find(
        self,
        image: np.ndarray,
        background: np.ndarray,
        inside: np.ndarray,
        centres: np.ndarray,
        not_ball: tuple[int, ...],
        man_width_px: float,
        segment: int = 0,
    ) -> np.ndarray | None:
        """The ball's centre (2,) in this frame (working px, distorted), or None.

        ``inside``: (H, W) bool field mask; ``centres``: the segment's Lab colour
        clusters; ``not_ball``: the clusters of the foosmen and the field. Near the last
        position the ball may rest (colour alone, no motion needed, in a window of a few
        ball sizes); elsewhere it must have moved, so a still marking of the ball's
        colour never becomes the ball.
        """
        if segment != self.segment:
            self.segment, self.last_uv = segment, None
        r_exp = max(2.0, 0.5 * man_width_px)
        allowed = np.ones(len(centres), bool)
        allowed[list(not_ball)] = False
        if self.ball_clusters is not None:
            only = np.zeros(len(centres), bool)
            only[list(self.ball_clusters)] = True
            allowed &= only
        moved = moved_mask(image, background, inside)
        if self.ball_clusters is not None and self.last_uv is not None:
            # a resting ball: still, of its colour, where it was
            near = np.zeros(inside.shape, bool)
            c = self.last_uv.round().astype(int)
            h = int(REST_BALL_SIZES * r_exp)
            near[max(0, c[1] - h) : c[1] + h + 1, max(0, c[0] - h) : c[0] + h + 1] = True
            blobs = self._blobs(image, near & inside, centres, allowed, r_exp)
            blobs = [b for b in blobs if np.hypot(*(b[0] - c)) <= r_exp]
            if blobs:
                uv = min(blobs, key=lambda b: float(np.hypot(*(b[0] - c))))[0]
                self.last_uv = uv
                return uv
        blobs = self._blobs(image, moved, centres, allowed, r_exp)
        if not blobs:
            self.last_uv = None
            return None
        best = max(blobs, key=lambda b: b[1])
        if self.ball_clusters is None:
            return None
        self.last_score = best[1]
        self.last_uv = best[0]
        return best[0]

    def learn(
        self,
        image: np.ndarray,
        background: np.ndarray,
        inside: np.ndarray,
        centres: np.ndarray,
        not_ball: tuple[int, ...],
        man_width_px: float,
    ) -> None:
        """One frame's vote for the ball's colour: that of its most ball-like moving blob."""
        if self.ball_clusters is not None:
            return
        r_exp = max(2.0, 0.5 * man_width_px)
        allowed = np.ones(len(centres), bool)
        allowed[list(not_ball)] = False
        blobs = self._blobs(image, moved_mask(image, background, inside), centres, allowed, r_exp)
        if not blobs:
            return
        best = max(blobs, key=lambda b: b[1])
        self.votes[best[2]] = self.votes.get(best[2], 0.0) + 1.0
        self.frames_voted += 1
        if self.frames_voted >= LEARN_FRAMES:
            top = max(self.votes, key=lambda k: self.votes[k])
            if self.votes[top] >= 0.5 * self.frames_voted:
                self.ball_clusters = (top,)
