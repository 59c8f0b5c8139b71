"""The centre spot fixes the foosmen's blob depth (calibration/field.py, METHOD §8 Beyond)."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np

from foosworld.calibration.field import find_centre_spot
from foosworld.camera import Camera
from foosworld.world import WorldModel, default_blob_depth


def _world(scene: SimpleNamespace) -> WorldModel:
    cam = scene.camera("oblique_a")
    cam = Camera(cam.focal_px, cam.principal_point_px, 0.0, cam.rvec, cam.tvec, image_size_px=(1080, 1440))
    return WorldModel(cam, scene.ratios, 0.02, blob_depth_dw=default_blob_depth(scene.ratios))


def _field(world: WorldModel, spot_at_depth: float | None) -> np.ndarray:
    """A grey field, with a white centre spot as it images for a true blob depth (d_w)."""
    img = np.full((1440, 1080, 3), 90, np.uint8)
    if spot_at_depth is not None:
        r = world.ratios
        dz = spot_at_depth - world.blob_z_dw
        uv = world.camera.project(np.array([[0.5 * r.d_l, 0.5, r.d_h - dz]]))[0]
        cv2.circle(img, (int(round(uv[0])), int(round(uv[1]))), 9, (255, 255, 255), -1, cv2.LINE_AA)
    return img


def test_a_spot_gives_the_blob_depth(scene: SimpleNamespace) -> None:
    world = _world(scene)
    true_z = world.blob_z_dw + 0.1 * world.ratios.d_r
    spot = find_centre_spot(_field(world, true_z), world)
    assert spot.blob_depth_dw is not None, spot.reason
    # the spot's pixel is rounded to whole pixels: a fraction of a pixel along the segment
    assert abs(spot.blob_depth_dw - true_z) < 0.02 * world.ratios.d_r


def test_no_spot_is_a_reason_not_a_crash(scene: SimpleNamespace) -> None:
    """Point 9 of issue 10: no candidate at all used to end in a TypeError (best was None)."""
    world = _world(scene)
    spot = find_centre_spot(_field(world, None), world)
    assert spot.uv_px is None and spot.blob_depth_dw is None
    assert "centre spot" in spot.reason
