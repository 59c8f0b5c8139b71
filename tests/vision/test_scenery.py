"""Team-coloured scenery: what shows the team's colour in nearly every frame (METHOD §5)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from foosworld.vision.colour import ColourModel
from foosworld.vision.scenery import median_filtered, static_mask_of_filtered


def _by_definition(colour: ColourModel, filtered: list[np.ndarray], frac: float) -> np.ndarray:
    count = sum((colour.mask(img) > 0).astype(int) for img in filtered)
    square = np.ones((5, 5), np.uint8)
    static = cv2.morphologyEx((count >= frac * len(filtered)).astype(np.uint8), cv2.MORPH_CLOSE, square)
    return cv2.dilate(static, square) > 0


@pytest.mark.parametrize("frac", [0.0, 0.5, 0.9, 1.0])
@pytest.mark.parametrize("n", [1, 4, 22])
def test_the_static_mask_is_the_colour_seen_in_nearly_every_frame(n: int, frac: float) -> None:
    rng = np.random.default_rng(n)
    red = (30, 30, 200)
    frames = []
    for i in range(n):
        img = rng.integers(0, 60, (90, 160, 3), dtype=np.uint8)
        cv2.rectangle(img, (5, 60), (40, 66), red, -1)  # a red wall: always there
        if i % 5:
            cv2.rectangle(img, (120, 10), (150, 20), red, -1)  # there in 4 frames of 5
        x = 10 + 7 * i % 100
        cv2.circle(img, (x, 30), 6, red, -1)  # a red man sweeping by
        frames.append(img)
    colour = ColourModel.from_hex("#c81e1e")
    filtered = median_filtered(frames)
    got = static_mask_of_filtered(colour, filtered, frac)
    assert np.array_equal(got, _by_definition(colour, filtered, frac))
    if n == 22 and frac == 0.9:
        assert got[63, 20] and not got[15, 135] and not got[30, 60]


def test_frames_filtered_when_read_are_those_filtered_whole() -> None:
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (40, 57, 3), dtype=np.uint8) for _ in range(3)]
    filtered = median_filtered(frames)
    boxes = [(0, 0, 57, 40), (0, 0, 1, 1), (3, 5, 20, 9), (50, 30, 57, 40), (10, 0, 11, 40)]
    for i, box in enumerate(boxes * 3):
        x0, y0, x1, y1 = box
        want = cv2.medianBlur(frames[i % 3], 5)[y0:y1, x0:x1]
        assert np.array_equal(filtered.box(i % 3, *box), want)
    assert all(np.array_equal(f, cv2.medianBlur(img, 5)) for f, img in zip(filtered, frames, strict=True))
    assert len(filtered) == 3 and len(filtered[1:]) == 2
