"""Off-plane features: the centre spot fixes where the foosmen's blobs really are (METHOD §8).

Every foosman detection sits at the same unknown depth below the rod axis (the body hangs
towards the field; what the camera sees of it depends on the view). From the foosmen alone
that depth is a gauge: PnP finds the plane of the blob centroids, not the rod plane, and the
ball's plane (``Z = d_h − r_b``, METHOD §3) must be taken from the real rod plane.

The centre spot is always at ``(0.5 d_l, 0.5 d_w)`` on the field, ``Z = d_h`` (METHOD §3).
With a pose found for an assumed blob depth ``z0``, a true depth ``z`` moves the table by
``z − z0`` along its normal; so the spot is seen where the old pose projects
``(0.5 d_l, 0.5, d_h − (z − z0))``. Finding the spot in the image therefore measures ``z``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from foosworld.world import WorldModel


@dataclass(frozen=True)
class SpotDepth:
    """The centre spot's pixel and the blob depth it implies (d_w), or why it was not used."""

    uv_px: np.ndarray | None
    blob_depth_dw: float | None
    residual_px: float
    reason: str
    radius_px: float = float("nan")  # of the blob seen (a disc of its area)


def _spot_px(world: WorldModel, e: np.ndarray) -> np.ndarray:
    c = np.column_stack([np.full(len(e), 0.5 * world.ratios.d_l), np.full(len(e), 0.5), e])
    return world.camera.project(c)


def find_centre_spot(image: np.ndarray, world: WorldModel, span_of_d_r: float = 0.4) -> SpotDepth:
    """Look for the centre spot along the segment its pixel can take for plausible depths.

    The spot is the brightest compact blob (any colour brighter than the field around it)
    that lies on that segment; its position along the segment gives the depth.
    """
    z0 = world.blob_z_dw
    d_h, d_r = world.ratios.d_h, world.ratios.d_r
    depths = np.linspace(z0 - span_of_d_r * d_r, z0 + span_of_d_r * d_r, 41)
    seg = _spot_px(world, d_h - (depths - z0))
    px_per_dw = float(
        np.linalg.norm(
            _spot_px(world, np.array([d_h]))[0]
            - world.camera.project(np.array([[0.5 * world.ratios.d_l + 0.01, 0.5, d_h]]))[0]
        )
        / 0.01
    )
    pad = int(max(6, 0.04 * px_per_dw))
    H, W = image.shape[:2]
    x0, y0 = (np.floor(seg.min(axis=0)) - pad).astype(int)
    x1, y1 = (np.ceil(seg.max(axis=0)) + pad).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
    if x1 - x0 < 5 or y1 - y0 < 5:
        return SpotDepth(None, None, np.nan, "the centre spot would lie outside the image")
    gray = cv2.cvtColor(image[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(np.float32)
    field = float(np.median(gray))
    bright = (gray > field + 0.25 * (255 - field)).astype(np.uint8)
    max_area = (0.06 * px_per_dw) ** 2 * np.pi  # a spot is smaller than 6 cm on a 1 m table
    min_area = max(3.0, (0.004 * px_per_dw) ** 2 * np.pi)
    best: np.ndarray | None = None
    best_d, best_r = np.inf, float("nan")
    # The spot usually sits on the centre line: open the mask with growing discs until the
    # line (thinner than the spot) is gone and the spot stands alone.
    for k in range(1, max(3, int(0.05 * px_per_dw)) + 1, 2):
        mask = (
            bright
            if k == 1
            else cv2.morphologyEx(
                bright, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
            )
        )
        n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)  # type: ignore[call-overload]
        for i in range(1, n):
            area = stats[i, cv2.CC_STAT_AREA]
            w, h = stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]
            if not (min_area <= area <= max_area) or max(w, h) > 1.6 * min(w, h):
                continue  # lines (centre line, circle) are long; specks are small
            if area < 0.6 * w * h:
                continue  # a ring or a corner, not a disc
            uv = cents[i] + (x0, y0)
            d = np.min(np.linalg.norm(seg - uv, axis=1))
            if d < best_d:
                best, best_d, best_r = uv, d, float(np.sqrt(area / np.pi))
        if best is not None and best_d <= max(3.0, 0.5 * pad):
            break
    if best is None:
        return SpotDepth(
            None, None, np.nan, "no bright round blob where the centre spot should be (hidden, or no spot)"
        )
    # refine the depth: nearest point of the segment, then a parabola through neighbours
    d2 = np.sum((seg - best) ** 2, axis=1)
    k = int(np.argmin(d2))
    if 0 < k < len(depths) - 1:
        a, b, c = d2[k - 1], d2[k], d2[k + 1]
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den > 0 else 0.0
        z = float(depths[k] + shift * (depths[1] - depths[0]))
    else:
        return SpotDepth(
            best, None, float(np.sqrt(d2[k])), "the centre spot implies an implausible blob depth", best_r
        )
    return SpotDepth(best, z, float(np.sqrt(d2[k])), "", best_r)


def with_blob_depth(world: WorldModel, z_dw: float) -> WorldModel:
    """The same images explained with blob depth ``z_dw``: the table moved along its normal."""
    dz = z_dw - world.blob_z_dw
    cam = world.camera
    t = cam.tvec - cam.R[:, 2] * dz
    return replace(world, camera=cam.with_pose(cam.rvec, t), blob_depth_dw=z_dw)
