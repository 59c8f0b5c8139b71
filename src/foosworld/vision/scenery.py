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


def median_filtered(frames: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The frames median-filtered (5 px) as :func:`static_colour_mask` reads them."""
    return [cv2.medianBlur(img, 5) for img in frames]


def static_mask_of_filtered(
    colour: ColourModel, filtered: Sequence[np.ndarray], frac: float = 0.9
) -> np.ndarray:
    """:func:`static_colour_mask` of frames already median-filtered (5 px): several colours'
    masks from the same frames filter them once.

    The colour is looked for only where a pixel may still be team-coloured in ``frac`` of
    the frames: a pixel missed by more frames than that allows is left out of the rest, and
    so is the image outside the box of the pixels left (the foosmen move on, the scenery
    stays): the same mask, some frames read in a small part of the image only.
    """
    n = len(filtered)
    H, W = filtered[0].shape[:2]
    count = np.zeros((H, W), np.uint16)
    need = math.ceil(frac * n)  # an integer count reaches frac·n when it reaches this
    x0, y0, x1, y1 = 0, 0, W, H  # the box where a pixel may still reach it
    for i, img in enumerate(filtered):
        box = count[y0:y1, x0:x1]
        box += colour.mask(img[y0:y1, x0:x1]) > 0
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
