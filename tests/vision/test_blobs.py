"""Blobs: sub-pixel centroids, size filter, fragment merging (METHOD §5)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from foosworld.vision.blobs import detect_colour_blobs, filter_by_size, find_blobs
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
