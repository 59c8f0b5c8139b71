"""Blobs: sub-pixel centroids, size filter, fragment merging (METHOD §5)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from foosworld.vision.blobs import detect_colour_blobs, filter_by_size, find_blobs, label_components
from foosworld.vision.colour import ColourModel


def test_centroid_is_sub_pixel_and_colour_is_measured() -> None:
    img = np.zeros((120, 160, 3), np.uint8)
    cv2.circle(img, (40 * 16 + 5, 60 * 16 + 9), 10 * 16, (30, 30, 200), -1, cv2.LINE_8, shift=4)
    mask = ColourModel.from_hex("#c81e1e").mask(img)
    b = find_blobs(mask, img)
    assert len(b) == 1
    np.testing.assert_allclose(b.uv_px[0], (40 + 5 / 16, 60 + 9 / 16), atol=0.1)
    assert b.area_px[0] == pytest.approx(np.pi * 100, rel=0.12)
    assert b.mean_hsv[0, 1] > 150


def test_size_filter_is_relative_to_the_median() -> None:
    mask = np.zeros((100, 300), np.uint8)
    for x in (30, 80, 130, 180):
        cv2.circle(mask, (x, 50), 8, 255, -1)
    cv2.circle(mask, (260, 50), 30, 255, -1)  # a hand-sized blob
    cv2.circle(mask, (230, 20), 2, 255, -1)  # a speck
    b = filter_by_size(find_blobs(mask, open_px=0, min_area_px=1))
    assert sorted(b.uv_px[:, 0].round().tolist()) == [30, 80, 130, 180]


def test_a_foosman_cut_by_its_rod_stays_one_blob() -> None:
    img = np.zeros((200, 300, 3), np.uint8)
    for x in (60, 160, 260):
        cv2.ellipse(img, (x, 100), (14, 22), 0, 0, 360, (30, 30, 200), -1)
    cv2.rectangle(img, (0, 88), (299, 95), (180, 180, 180), -1)  # the rod, in front
    b = detect_colour_blobs(img, ColourModel.from_hex("#c81e1e"))
    assert len(b) == 3
    # The merged centroid is that of all visible red pixels.
    red = ColourModel.from_hex("#c81e1e").mask(img)[:, :110]
    ys, xs = np.nonzero(red)
    np.testing.assert_allclose(b.uv_px[np.argmin(b.uv_px[:, 0])], (xs.mean(), ys.mean()), atol=0.2)


@pytest.mark.parametrize("kwargs", [{}, {"open_px": 0, "close_px": 3}, {"merge_gap_px": 7.3}])
def test_blobs_in_a_corner_of_the_image_are_found_as_in_the_whole_image(kwargs: dict) -> None:
    # find_blobs works on the bounding box of the mask's pixels; two lone pixels in opposite
    # corners (removed by the opening) make it work on the whole image instead
    rng = np.random.default_rng(5)
    mask = np.zeros((480, 640), np.uint8)
    for _ in range(25):
        x, y = rng.integers(301, 420), rng.integers(37, 150)
        axes = (int(rng.integers(2, 9)), int(rng.integers(2, 9)))
        cv2.ellipse(mask, (int(x), int(y)), axes, 0, 0, 360, 255, -1)
    hsv = rng.integers(0, 180, (480, 640, 3), dtype=np.uint8)
    whole = mask.copy()
    whole[0, 0] = whole[-1, -1] = 255
    opened = {"open_px": 3, **kwargs}
    a = find_blobs(mask, hsv=hsv, **opened)
    b = find_blobs(whole, hsv=hsv, **opened)
    assert len(a) > 5 and len(a) == len(b)
    assert np.array_equal(a.area_px, b.area_px) and np.array_equal(a.bbox_px, b.bbox_px)
    assert np.allclose(a.uv_px, b.uv_px, atol=1e-9) and np.allclose(a.mean_hsv, b.mean_hsv, atol=1e-9)


@pytest.mark.parametrize("shape", [(37, 53), (400, 300), (1500, 90)])
def test_label_components_gives_opencvs_labels_stats_and_centroids(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(shape[0])
    for p in (0.01, 0.3, 0.7):
        mask = cv2.morphologyEx(
            (rng.random(shape) < p).astype(np.uint8) * 255, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)
        )
        want = cv2.connectedComponentsWithStats(mask, connectivity=8)
        got = label_components(mask)
        assert got[0] == want[0]
        assert np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2])
        assert np.array_equal(got[3], want[3], equal_nan=True)  # an empty background's is NaN


def test_label_components_of_more_components_than_uint16_labels() -> None:
    mask = np.zeros((600, 600), np.uint8)
    mask[::2, ::2] = 255  # 90,000 single pixels
    n, labels, _, _ = label_components(mask)
    assert n == 90_001 and labels.max() == 90_000
