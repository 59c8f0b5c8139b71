"""Team-coloured scenery: what shows a team's colour but never moves (METHOD §5).

A wooden wall the colour of the team, a sticker, a team-coloured table edge: none is a
foosman. Over frames in which the foosmen have moved across their strokes, a pixel that
is team-coloured in nearly every frame is scenery; it is blanked before foosmen are
looked for by colour. Calibration (the rods' sweep) and offline tracking (play itself)
both use it.
"""

from __future__ import annotations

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
    masks from the same frames filter them once."""
    count = np.zeros(filtered[0].shape[:2], np.uint16)
    for img in filtered:
        count += colour.mask(img) > 0
    square = np.ones((5, 5), np.uint8)
    static = cv2.morphologyEx((count >= frac * len(filtered)).astype(np.uint8), cv2.MORPH_CLOSE, square)
    return cv2.dilate(static, square) > 0


def blank(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The image with the masked pixels (H, W) bool set to black (a copy; the image itself if none)."""
    if not mask.any():
        return image
    out = image.copy()
    out[mask] = 0
    return out
