"""The per-frame fast paths give exactly what the plain OpenCV calls they stand for give."""

from __future__ import annotations

import cv2
import numpy as np

from foosworld.offline.realball import _blobs, _box_blur
from foosworld.vision.rodteams import BandGrid


def test_box_blur_is_opencvs_blur_to_the_pixel() -> None:
    rng = np.random.default_rng(0)
    for shape in [(431, 377, 3), (7, 5, 3), (2, 2, 3), (60, 91)]:
        img = rng.integers(0, 256, shape, dtype=np.uint8)
        for k in (2, 3):
            assert np.array_equal(_box_blur(img, k), cv2.blur(img, (k, k)))
    view = rng.integers(0, 256, (100, 120, 3), dtype=np.uint8)[13:77, 9:101]  # a crop, not contiguous
    assert np.array_equal(_box_blur(view, 2), cv2.blur(view, (2, 2)))


def test_blobs_on_their_box_are_the_whole_masks_blobs() -> None:
    rng = np.random.default_rng(1)
    for trial in range(200):
        h, w = rng.integers(5, 80, 2)
        mask = rng.random((h, w)) < rng.choice([0.002, 0.02, 0.1, 0.4])
        if trial % 3 == 0:  # a few blobs in one corner only
            mask[: h // 2] = False
            mask[:, : w // 3] = False
        closed = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((2, 2), np.uint8))
        n, lbl, stats, cents = cv2.connectedComponentsWithStats(closed, connectivity=8)
        got = _blobs(mask)
        if n <= 1:
            assert got is None
            continue
        assert got is not None
        box, n2, lbl2, stats2, cents2 = got
        assert n2 == n
        assert np.array_equal(lbl2, lbl[box]) and not lbl[~_inside(box, mask.shape)].any()
        assert np.array_equal(stats2[1:, 2:], stats[1:, 2:])  # width, height, area
        assert np.array_equal(stats2[1:, :2] + [box[1].start, box[0].start], stats[1:, :2])
        assert np.array_equal(cents2[1:], cents[1:])  # the same floats, not only close ones


def _inside(box: tuple[slice, slice], shape: tuple[int, ...]) -> np.ndarray:
    out = np.zeros(shape[:2], bool)
    out[box] = True
    return out


def test_band_grid_remap_is_the_remap_of_its_maps() -> None:
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    maps = rng.uniform(-3, 163, (8 * 40, 5, 2)).astype(np.float32)
    grid = BandGrid(maps, np.zeros((8, 40, 2)), np.ones(8), np.ones(8))
    plain = cv2.remap(img, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert np.array_equal(grid.remap(img).reshape(plain.shape), plain)
