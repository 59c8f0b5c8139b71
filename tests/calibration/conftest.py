"""Synthetic scenes for the calibration tests: EUTAFT topology, cameras, images.

Fixtures hand out factories so the tests can make their own variants (``--import-mode
=importlib`` means test modules cannot import a helper module directly).
"""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from foosworld.camera import Camera, look_at, undistort_px
from foosworld.topology import TopologyRatios, controlled_men_xy

EUTAFT = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
ROLES = ("keeper", "defence", "midfield", "attack")
PP_PX = (540.0, 720.0)
F_PX = 1152.0

# Camera centres (table frame, d_w; the camera is above the rods, Z < 0) all looking at the
# centre spot. "tilt_x"/"tilt_y": displaced along one axis only, so the camera is tilted
# about an axis parallel to one table edge (METHOD §8 "why f fails").
POSE_EYES = {
    "oblique_a": (0.5, -0.9, -1.5),
    "oblique_b": (1.4, 1.6, -1.3),
    "oblique_c": (-0.2, -0.4, -1.6),
    "perpendicular": (0.82, 0.5, -1.9),
    "tilt_x": (0.82, -0.7, -1.6),
    "tilt_y": (-0.4, 0.5, -1.7),
}
OBLIQUE = ("oblique_a", "oblique_b", "oblique_c")


def make_camera(pose: str, lam: float = 0.0, focal_px: float = F_PX) -> Camera:
    rvec, tvec = look_at(np.array(POSE_EYES[pose]), np.array([0.82, 0.5, 0.0]), np.array([-1.0, 0, 0]))
    return Camera(focal_px, PP_PX, lam, rvec, tvec)


def men_xyz(
    alpha: float | dict[str, float], ratios: TopologyRatios = EUTAFT, z_dw: float = 0.0
) -> np.ndarray:
    """Table XYZ (11, 3) of the controlled foosmen, every rod at ``alpha`` (or per role)."""
    alphas = alpha if isinstance(alpha, dict) else {r: float(alpha) for r in ROLES}
    xy = controlled_men_xy(ratios, alphas)
    return np.column_stack([xy, np.full(len(xy), z_dw)])


def lr_pixels(
    cam: Camera,
    noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
    ratios: TopologyRatios = EUTAFT,
) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted L (α = 0) and R (α = 1) pixels (11, 2) each, with optional noise."""
    rng = np.random.default_rng(0) if rng is None else rng
    uv_L = cam.project_undistorted(men_xyz(0.0, ratios))
    uv_R = cam.project_undistorted(men_xyz(1.0, ratios))
    return uv_L + rng.normal(0, noise_px, uv_L.shape), uv_R + rng.normal(0, noise_px, uv_R.shape)


def table_lines_image(
    lam: float,
    size_px: tuple[int, int] = (1080, 1440),
    rng: np.random.Generator | None = None,
    noise: float = 3.0,
    pad_px: int = 700,
    roll_deg: float = 0.0,
) -> np.ndarray:
    """Gray (H, W) uint8 image of a table-like line drawing seen through a division lens λ.

    Thick straight lines (a perspective field border, eight rods overhanging it, the centre
    line, two outer table edges) and a centre circle (a true circle: must be rejected) are
    drawn anti-aliased on an undistorted canvas larger than the image, then warped by
    ``cv2.remap`` with each distorted output pixel's source = its undistorted position.
    ``roll_deg`` turns the drawing about the image centre (a camera rolled about its axis).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    w, h = size_px
    jitter = rng.uniform(-25, 25, (4, 2))
    quad = np.array([(60, 70), (w - 80, 40), (w - 20, h - 60), (30, h - 30)], float) + jitter
    canvas = np.full((h + 2 * pad_px, w + 2 * pad_px), 60, np.uint8)

    c, s = np.cos(np.radians(roll_deg)), np.sin(np.radians(roll_deg))
    centre = np.array([w / 2, h / 2])

    def P(p: np.ndarray) -> tuple[int, int]:
        q = centre + np.array([[c, -s], [s, c]]) @ (np.asarray(p, float) - centre)
        return (int(round((q[0] + pad_px) * 16)), int(round((q[1] + pad_px) * 16)))

    def line(a: np.ndarray, b: np.ndarray, thick: int, val: int) -> None:
        cv2.line(canvas, P(a), P(b), val, thick, cv2.LINE_AA, shift=4)

    cv2.fillPoly(canvas, [np.array([P(q) for q in quad], np.int32)], 110, cv2.LINE_AA, shift=4)
    for i in range(4):
        line(quad[i], quad[(i + 1) % 4], 9, 230)
    for k in range(8):
        t = (k + 0.5) / 8
        a, b = quad[0] * (1 - t) + quad[3] * t, quad[1] * (1 - t) + quad[2] * t
        line(a - 0.15 * (b - a), b + 0.15 * (b - a), 7, 200)
    line(0.5 * (quad[0] + quad[3]), 0.5 * (quad[1] + quad[2]), 5, 240)
    cv2.circle(canvas, P(np.array([w / 2, h / 2])), 150 * 16, 240, 5, cv2.LINE_AA, shift=4)
    line(np.array([-200, -150]), np.array([w + 200, -180]), 15, 20)
    line(np.array([-250, h + 150]), np.array([w + 220, h + 190]), 15, 20)

    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    src = undistort_px(np.stack([u, v], -1), lam, np.array([w / 2, h / 2]))
    img = cv2.remap(
        canvas,
        (src[..., 0] + pad_px).astype(np.float32),
        (src[..., 1] + pad_px).astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=60,
    )
    img = img.astype(float) + rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture
def scene() -> SimpleNamespace:
    """Constants and factories of the synthetic scene, in one namespace."""
    return SimpleNamespace(
        ratios=EUTAFT,
        roles=ROLES,
        pp_px=PP_PX,
        f_px=F_PX,
        poses=tuple(POSE_EYES),
        oblique=OBLIQUE,
        camera=make_camera,
        men_xyz=men_xyz,
        lr_pixels=lr_pixels,
        image=table_lines_image,
    )
