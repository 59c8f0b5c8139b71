"""The ball in a real video without a model: found by shape, then followed by its colour (METHOD §5).

The rods-first reading (:mod:`.scene`) gives, per stable segment, the field's outline and
the rods' lines; the ball is searched only where the whole field is in view. Its expected
size comes from invariant 8 (diameter ≈ a foosman's width, measured along the rods). The
rods are bright straight bars that look like a white ball's edge, so they are painted over
(a rod's thickness about its line), and only what differs from the segment's still
background (the median of some of its frames) is kept: white field markings never move. The first time, the
ball is identified by shape (:func:`~foosworld.vision.ball.identify_ball`), which learns
its colour; after that each frame is searched by that colour over the field
(:func:`~foosworld.vision.ball.full_frame_search`: offline the whole frame is at hand).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.vision.ball import BallColour, BallIdentificationError, full_frame_search, identify_ball
from foosworld.vision.rodlines import RodLines
from foosworld.vision.rodteams import nearest_cluster

ROD_THICKNESS_SPACINGS = 0.1
"""A rod's image thickness over the rod spacing (16 mm bars at 12–20 cm spacing)."""

SEARCH_EVERY = 3
"""Frames between shape searches until the ball is first identified."""


def paint_rods(
    image: np.ndarray, rods: RodLines, distort: Callable[[np.ndarray], np.ndarray], spacing_px: float
) -> np.ndarray:
    """A copy of ``image`` with every rod line (undistorted px, drawn distorted) painted black."""
    out = image.copy()
    th = max(2, int(round(ROD_THICKNESS_SPACINGS * spacing_px)))
    for i in range(rods.n_rods):
        e0, e1 = rods.extent_px[i]
        pts = distort(e0[None] + np.linspace(0.0, 1.0, 24)[:, None] * (e1 - e0)[None])
        cv2.polylines(out, [pts.round().astype(np.int32)], False, (0, 0, 0), th, cv2.LINE_AA)
    return out


def moving_only(image: np.ndarray, background: np.ndarray) -> np.ndarray:
    """``image`` where it differs from the segment's still background, black elsewhere.

    Field lines, the centre spot and other white markings are in the background; a ball
    in play is not. The threshold is relative: the image noise (median absolute
    difference over the picture) times a factor well above it.
    """
    diff = cv2.absdiff(image, background).max(axis=2)
    noise = float(np.median(diff)) + 1.0
    moved = (diff > max(MOVED_OVER_NOISE * noise, 12.0)).astype(np.uint8)
    moved = cv2.dilate(moved, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
    return np.where(moved[..., None] > 0, image, 0).astype(np.uint8)


MOVED_OVER_NOISE = 6.0
"""A pixel moved when it differs from the background by this many times the median difference."""


@dataclass(frozen=True)
class ClusterMask:
    """A team colour as Lab clusters, usable where a colour mask is expected (``mask_hsv``)."""

    centres: np.ndarray
    members: tuple[int, ...]

    def mask_hsv(self, hsv: np.ndarray) -> np.ndarray:
        bgr = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
        lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2LAB).astype(np.float32)
        lab[..., 0] *= 100.0 / 255.0
        lab[..., 1:] -= 128.0
        return np.where(np.isin(nearest_cluster(lab, self.centres), self.members), 255, 0).astype(np.uint8)


@dataclass
class SceneBall:
    """Per-frame ball of a video read rods first (working-copy px)."""

    colour: BallColour | None = None
    radius_over_man: float = 0.5
    _since_search: int = SEARCH_EVERY
    last_error: str = ""

    def find(
        self,
        image: np.ndarray,
        background: np.ndarray,
        rods: RodLines,
        distort: Callable[[np.ndarray], np.ndarray],
        field_px: np.ndarray,
        spacing_px: float,
        man_width_px: float,
        team_masks: tuple[ClusterMask, ...] = (),
    ) -> np.ndarray | None:
        """The ball's centre (2,) in this frame (working px, distorted), or None."""
        img = moving_only(image, background)
        r_exp = max(2.0, self.radius_over_man * man_width_px)
        if self.colour is None:
            self._since_search += 1
            if self._since_search < SEARCH_EVERY:
                return None
            self._since_search = 0
            try:
                ident = identify_ball(
                    img, field_px, r_exp, radius_range=(0.5, 1.8), exclude_colours=list(team_masks)
                )
            except BallIdentificationError as exc:
                self.last_error = str(exc)
                return None
            self.colour = ident.colour
            self.radius_over_man = float(ident.radius_px / max(man_width_px, 1e-6))
            return np.asarray(ident.uv_px, float)
        uv = full_frame_search(img, self.colour, r_exp, field_px)
        return None if uv is None else np.asarray(uv, float)
