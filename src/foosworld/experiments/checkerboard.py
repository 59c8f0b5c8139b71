"""Checkerboard baseline: the original's reference calibration, on the simulated camera.

The original work took its reference focal length (1152 px) from an OpenCV checkerboard
calibration (METHOD §8). Here the same simulated camera (:class:`foosworld.camera.Camera`,
pinhole + one-parameter division distortion, METHOD §4) images a planar checkerboard in
several poses; :func:`cv2.calibrateCamera` then estimates its intrinsics from the detected
corners, exactly as one would with a real board.

Rendering is an exact inverse mapping: every output pixel (2 × 2 supersampled) is undistorted
(eq. 4–5), turned into a ray, intersected with the board plane, and given the checker colour
there; then the simulator's sensor noise is added. OpenCV's polynomial model (k1, k2, p1, p2,
k3) is not the division model, so λ has no direct counterpart; :func:`lambda_equivalent` fits
the division model to OpenCV's estimated distortion mapping and reports how well it fits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from foosworld.camera import Camera, look_at

PATTERN = (9, 6)  # inner corners per row, per column (OpenCV's patternSize)
MARGIN_SQ = 1.0  # white border around the squares, in squares
DARK, LIGHT, BACKGROUND = 25.0, 225.0, 110.0  # grey levels


@dataclass(frozen=True)
class BoardView:
    """One image of the board: ``board2cam`` pose (square = 1 unit) and the image."""

    rvec: np.ndarray
    tvec: np.ndarray
    image: np.ndarray  # (H, W) uint8


def board_corners() -> np.ndarray:
    """Inner corners in board coordinates (squares), Z = 0, OpenCV row-major order: (N, 3)."""
    nx, ny = PATTERN
    xs, ys = np.meshgrid(np.arange(1, nx + 1, dtype=float), np.arange(1, ny + 1, dtype=float))
    return np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)


def random_board_pose(camera: Camera, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A ``board2cam`` pose that shows the whole board, tilted up to 45°, often off-centre.

    Off-centre views put corners into the image periphery, where the distortion is.
    """
    nx, ny = PATTERN
    centre = np.array([(nx + 1) / 2, (ny + 1) / 2, 0.0])
    W, H = camera.image_size_px
    for _ in range(200):
        dist = rng.uniform(14.0, 22.0)
        tilt = np.radians(rng.uniform(0.0, 45.0))
        azim = rng.uniform(0, 2 * np.pi)
        # eye in board coordinates: above the board (Z < 0 side), tilted away from the normal
        direction = np.array([np.sin(tilt) * np.cos(azim), np.sin(tilt) * np.sin(azim), -np.cos(tilt)])
        look = centre + np.array([rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), 0.0])
        up_angle = rng.uniform(0, 2 * np.pi)
        up = np.array([np.cos(up_angle), np.sin(up_angle), 0.0])
        try:
            rvec, tvec = look_at(look + dist * direction, look, up)
        except ValueError:
            continue
        cam = camera.with_pose(rvec, tvec)
        outline = np.array(
            [
                [-MARGIN_SQ, -MARGIN_SQ, 0],
                [nx + 1 + MARGIN_SQ, -MARGIN_SQ, 0],
                [-MARGIN_SQ, ny + 1 + MARGIN_SQ, 0],
                [nx + 1 + MARGIN_SQ, ny + 1 + MARGIN_SQ, 0],
            ]
        )
        uv = cam.project(outline)
        if (
            np.all(np.isfinite(uv))
            and np.all(uv >= 5)
            and np.all(uv[:, 0] < W - 5)
            and np.all(uv[:, 1] < H - 5)
        ):
            return rvec, tvec
    raise RuntimeError("no board pose fits the image; is the camera's focal length plausible?")


def render_board(
    camera: Camera,
    rvec: np.ndarray,
    tvec: np.ndarray,
    rng: np.random.Generator,
    noise_sigma: float = 2.0,
    supersample: int = 2,
) -> np.ndarray:
    """Image of the board seen by ``camera`` at pose ``board2cam = (rvec, tvec)``: (H, W) uint8.

    Each output pixel averages ``supersample²`` samples; each sample is undistorted (eq. 4–5),
    back-projected and intersected with the board plane Z = 0.
    """
    W, H = camera.image_size_px
    s = supersample
    # sample centres of an s × s grid inside each pixel, as (H·s, W·s) arrays
    u = ((np.arange(W * s, dtype=np.float32) + 0.5) / s - 0.5)[None, :]
    v = ((np.arange(H * s, dtype=np.float32) + 0.5) / s - 0.5)[:, None]
    cu, cv = (np.float32(c) for c in camera.center_px)
    du, dv = u - cu, v - cv
    scale = np.float32(1.0 / camera.focal_px) / (
        np.float32(1.0) + np.float32(camera.lam) * (du * du + dv * dv)
    )
    x, y = du * scale, dv * scale  # normalised undistorted coordinates (eq. 4–5, 18)
    # the board plane Z = 0 maps to normalised coordinates by the homography [r1 r2 t]
    R = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]
    Hinv = np.linalg.inv(np.column_stack([R[:, 0], R[:, 1], np.asarray(tvec, float).reshape(3)]))
    Hinv = Hinv.astype(np.float32)
    w = Hinv[2, 0] * x + Hinv[2, 1] * y + Hinv[2, 2]
    bx = (Hinv[0, 0] * x + Hinv[0, 1] * y + Hinv[0, 2]) / w
    by = (Hinv[1, 0] * x + Hinv[1, 1] * y + Hinv[1, 2]) / w
    # b = depth · Hinv [x, y, 1] with b_3 = 1, so depth = 1 / w: w ≤ 0 is behind the camera
    depth_ok = w > 0
    nx, ny = PATTERN
    on_board = (
        depth_ok
        & (bx >= -MARGIN_SQ)
        & (bx <= nx + 1 + MARGIN_SQ)
        & (by >= -MARGIN_SQ)
        & (by <= ny + 1 + MARGIN_SQ)
    )
    in_squares = (bx >= 0) & (bx < nx + 1) & (by >= 0) & (by < ny + 1)
    dark = ((np.floor(bx) + np.floor(by)) % 2 == 0) & in_squares
    val = np.where(on_board, np.where(dark, np.float32(DARK), np.float32(LIGHT)), np.float32(BACKGROUND))
    img = val.reshape(H, s, W, s).mean(axis=(1, 3))
    img = img + rng.normal(0.0, noise_sigma, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def detect_corners(image: np.ndarray) -> np.ndarray | None:
    """Inner corners to sub-pixel accuracy, (N, 1, 2) float32, or None when not found."""
    found, corners = cv2.findChessboardCorners(
        image, PATTERN, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    return cv2.cornerSubPix(image, corners, (11, 11), (-1, -1), criteria)


def lambda_equivalent(
    K: np.ndarray, dist: np.ndarray, image_size_px: tuple[int, int], max_radius_px: float | None = None
) -> dict[str, float]:
    """Division-model λ (eq. 4) that best matches OpenCV's distortion over the image.

    Samples distorted pixels on a grid (within ``max_radius_px`` of the principal point: a
    polynomial model is only fitted, and only trustworthy, where the corners were), undistorts
    them with OpenCV's model (``P = K``), and fits ``r_u = r_d / (1 + λ r_d²)`` about OpenCV's
    principal point by linear least squares.
    Returns λ (px⁻²) and the fit's RMS and max residual in pixels: the λ is only meaningful
    when those are small.
    """
    W, H = image_size_px
    us, vs = np.meshgrid(np.linspace(0, W - 1, 41), np.linspace(0, H - 1, 53))
    uv_d = np.stack([us.ravel(), vs.ravel()], axis=1)
    if max_radius_px is not None:
        uv_d = uv_d[np.linalg.norm(uv_d - K[:2, 2], axis=1) <= max_radius_px]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    if hasattr(cv2, "undistortPointsIter"):
        uv_u = cv2.undistortPointsIter(uv_d.reshape(-1, 1, 2), K, dist, None, K, crit).reshape(-1, 2)
    else:  # pragma: no cover - older OpenCV
        uv_u = cv2.undistortPoints(uv_d.reshape(-1, 1, 2), K, dist, P=K).reshape(-1, 2)
    c = np.array([K[0, 2], K[1, 2]])
    r_d = np.linalg.norm(uv_d - c, axis=1)
    r_u = np.linalg.norm(uv_u - c, axis=1)
    a = r_u * r_d**2  # r_d − r_u = λ r_u r_d²
    lam = float(np.sum((r_d - r_u) * a) / np.sum(a * a))
    resid = r_d / (1.0 + lam * r_d**2) - r_u
    return {
        "lambda": lam,
        "fit_rms_px": float(np.sqrt(np.mean(resid**2))),
        "fit_max_px": float(np.max(np.abs(resid))),
    }


def calibrate_checkerboard(
    camera: Camera, n_views: int = 12, seed: int = 0, noise_sigma: float = 2.0
) -> dict[str, Any]:
    """Render ``n_views`` board images through ``camera``'s intrinsics and calibrate with OpenCV.

    Uses OpenCV's default model (free f_x, f_y, principal point, k1, k2, p1, p2, k3).
    Returns the estimate, the truth and errors as a JSON-ready dict.
    """
    rng = np.random.default_rng(seed)
    obj = board_corners().astype(np.float32)
    obj_pts, img_pts = [], []
    n_missed = 0
    for _ in range(n_views):
        rvec, tvec = random_board_pose(camera, rng)
        img = render_board(camera, rvec, tvec, rng, noise_sigma=noise_sigma)
        corners = detect_corners(img)
        if corners is None:
            n_missed += 1
            continue
        obj_pts.append(obj)
        img_pts.append(corners)
    if len(obj_pts) < 3:
        raise RuntimeError(f"checkerboard found in only {len(obj_pts)} of {n_views} views")
    W, H = camera.image_size_px
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, (W, H), None, None)
    fx, fy = float(K[0, 0]), float(K[1, 1])
    f = 0.5 * (fx + fy)
    r_max = max(float(np.max(np.linalg.norm(c.reshape(-1, 2) - K[:2, 2], axis=1))) for c in img_pts)
    lam_eq = lambda_equivalent(K, dist, (W, H), max_radius_px=r_max)
    return {
        "seed": seed,
        "views": n_views,
        "views_detected": len(obj_pts),
        "estimate": {
            "focal_px": f,
            "fx_px": fx,
            "fy_px": fy,
            "principal_point_px": [float(K[0, 2]), float(K[1, 2])],
            "dist_k1_k2_p1_p2_k3": [float(x) for x in np.ravel(dist)[:5]],
            "lambda_equivalent": lam_eq["lambda"],
            "lambda_fit_rms_px": lam_eq["fit_rms_px"],
            "lambda_fit_max_px": lam_eq["fit_max_px"],
            "lambda_fit_radius_px": r_max,
            "reprojection_px": float(rms),
        },
        "truth": {
            "focal_px": float(camera.focal_px),
            "lambda": float(camera.lam),
            "principal_point_px": [float(x) for x in camera.principal_point_px],
        },
        "error": {
            "focal_rel": f / float(camera.focal_px) - 1.0,
            "lambda_rel": (lam_eq["lambda"] - camera.lam) / camera.lam if camera.lam else lam_eq["lambda"],
        },
    }
