"""Team-coloured scenery: what shows a team's colour but never moves (METHOD §5).

A wooden wall the colour of the team, a sticker, a team-coloured table edge: none is a
foosman. Over frames in which the foosmen have moved across their strokes, a pixel that
is team-coloured in nearly every frame is scenery; it is blanked before foosmen are
looked for by colour. Calibration (the rods' sweep) and offline tracking (play itself)
both use it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import overload

import cv2
import numpy as np

from foosworld.vision.colour import ColourModel


def static_colour_mask(colour: ColourModel, frames: Sequence[np.ndarray], frac: float = 0.9) -> np.ndarray:
    """Pixels (H, W) bool that show the team colour in nearly every frame.

    The frames must be spread over the rods' strokes, so that a foosman covers any one
    pixel in a few of them only (a body width over the stroke); what stays team-coloured
    is scenery. Scenery near the colour's edge would flicker in and out of the mask with
    the sensor noise: the frames are median-filtered first, and the mask's holes closed,
    then grown by a few pixels for the blur.
    """
    return static_mask_of_filtered(colour, median_filtered(frames), frac)


MEDIAN_PX = 5
"""Side of the median filter the frames are read through."""


class MedianFiltered(Sequence[np.ndarray]):
    """Frames median-filtered (:data:`MEDIAN_PX`) when read: a frame read whole is filtered
    once and kept; :meth:`box` filters only a part of one (the same pixels there).

    :func:`static_mask_of_filtered` reads most frames in a small part only, so most of
    the filtering (the most costly step of finding the scenery) is never done.
    """

    def __init__(self, frames: Sequence[np.ndarray]) -> None:
        self._frames = list(frames)
        self._whole: list[np.ndarray | None] = [None] * len(self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    @overload
    def __getitem__(self, i: int) -> np.ndarray: ...

    @overload
    def __getitem__(self, i: slice) -> list[np.ndarray]: ...

    def __getitem__(self, i: int | slice) -> np.ndarray | list[np.ndarray]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        whole = self._whole[i]
        if whole is None:
            whole = self._whole[i] = cv2.medianBlur(self._frames[i], MEDIAN_PX)
        return whole

    def box(self, i: int, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        """``self[i][y0:y1, x0:x1]``, filtering only that box (and the filter's margin).

        The median of a pixel reads the pixels within ``MEDIAN_PX // 2`` of it, and
        replicates the image's edge beyond it: the box is filtered with that margin of the
        image around it (where there is one), and the margin dropped.
        """
        whole = self._whole[i]
        if whole is not None:
            return whole[y0:y1, x0:x1]
        frame = self._frames[i]
        H, W = frame.shape[:2]
        if (x0, y0, x1, y1) == (0, 0, W, H):
            return self[i]
        r = MEDIAN_PX // 2
        X0, Y0, X1, Y1 = max(x0 - r, 0), max(y0 - r, 0), min(x1 + r, W), min(y1 + r, H)
        part = cv2.medianBlur(np.ascontiguousarray(frame[Y0:Y1, X0:X1]), MEDIAN_PX)
        return part[y0 - Y0 : y1 - Y0, x0 - X0 : x1 - X0]


def median_filtered(frames: Sequence[np.ndarray]) -> MedianFiltered:
    """The frames median-filtered (5 px) as :func:`static_colour_mask` reads them (each
    when read: :class:`MedianFiltered`)."""
    return MedianFiltered(frames)


def static_mask_of_filtered(
    colour: ColourModel, filtered: Sequence[np.ndarray], frac: float = 0.9
) -> np.ndarray:
    """:func:`static_colour_mask` of frames already median-filtered (5 px): several colours'
    masks from the same frames filter them once.

    The colour is looked for only where a pixel may still be team-coloured in ``frac`` of
    the frames: a pixel missed by more frames than that allows is left out of the rest, and
    so is the image outside the box of the pixels left (the foosmen move on, the scenery
    stays): the same mask, some frames read (and, from :func:`median_filtered`, filtered) in a
    small part of the image only.
    """
    n = len(filtered)
    H, W = filtered[0].shape[:2]
    count = np.zeros((H, W), np.uint16)
    need = math.ceil(frac * n)  # an integer count reaches frac·n when it reaches this
    x0, y0, x1, y1 = 0, 0, W, H  # the box where a pixel may still reach it
    for i in range(n):
        box = count[y0:y1, x0:x1]
        part = (
            filtered.box(i, x0, y0, x1, y1)
            if isinstance(filtered, MedianFiltered)
            else filtered[i][y0:y1, x0:x1]
        )
        box += colour.mask(part) > 0
        left = n - i - 1  # frames still to come: a pixel below need − left can no longer reach need
        if 0 < need - left <= i + 1 and left > 0:
            bx, by, bw, bh = cv2.boundingRect((box >= need - left).astype(np.uint8))
            if bw == 0:
                break  # no pixel can: nothing is static
            x0, y0, x1, y1 = x0 + bx, y0 + by, x0 + bx + bw, y0 + by + bh
    square = np.ones((5, 5), np.uint8)
    static = cv2.morphologyEx((count >= frac * n).astype(np.uint8), cv2.MORPH_CLOSE, square)
    return cv2.dilate(static, square) > 0


def blank(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The image with the masked pixels (H, W) bool set to black (a copy; the image itself if none)."""
    if not mask.any():
        return image
    out = image.copy()
    out[mask] = 0
    return out
