"""Simulated lenses beyond the division model: Brown–Conrady and equidistant fisheye.

The method models the lens by the one-parameter division model (METHOD §4, eq. 4–5).
A real lens is not that model, so the simulator can also image through:

* ``"brown"``: Brown–Conrady (OpenCV's convention) on normalised undistorted coordinates
  ``x = (u_u − c_u) / f``: ``x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)``,
  ``y_d = y (1 + …) + p1 (r² + 2 y²) + 2 p2 x y``, ``u_d = f x_d + c_u``;
* ``"fisheye"``: equidistant, ``r_d = f θ`` with ``θ = atan(r_u / f)`` the ray's angle
  from the optical axis (action cameras of 120° and more). Rays beyond ``max_theta_deg``
  are not imaged (the image is dark there, as outside a fisheye's image circle).

The distortion centre is the principal point. A :class:`LensCamera` is a
:class:`foosworld.camera.Camera` whose ``undistort``/``distort`` go through its lens,
so everything in the simulator that projects (rendering, truth, "does it see the
table") uses the real lens. Its ``lam`` is the division-model λ that best fits the
lens over the image (:func:`best_division_lambda`): what an ideal estimate would find.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from foosworld.camera import Camera

LENS_MODELS = ("division", "brown", "fisheye")
_ITERATIONS = 100
_POLISH = 4
_CONVERGED_PX = 1e-3


@dataclass(frozen=True)
class Lens:
    """A lens model and its parameters (see the module docstring)."""

    model: str = "division"
    lam: float = 0.0  # division, px⁻²
    k: tuple[float, float, float] = (0.0, 0.0, 0.0)  # brown radial k1, k2, k3
    p: tuple[float, float] = (0.0, 0.0)  # brown tangential p1, p2
    max_theta_deg: float = 89.0  # fisheye: widest ray imaged

    def __post_init__(self) -> None:
        if self.model not in LENS_MODELS:
            raise ValueError(f"unknown lens model {self.model!r}: use one of {', '.join(LENS_MODELS)}")

    def key(self) -> tuple[object, ...]:
        return (self.model, self.lam, self.k, self.p, self.max_theta_deg)

    def as_dict(self) -> dict[str, object]:
        if self.model == "division":
            return {"model": "division", "lambda": self.lam}
        if self.model == "brown":
            return {
                "model": "brown",
                "k1": self.k[0],
                "k2": self.k[1],
                "k3": self.k[2],
                "p1": self.p[0],
                "p2": self.p[1],
            }
        return {"model": "fisheye", "max_theta_deg": self.max_theta_deg}

    # -- normalised coordinates (x = (u − c) / f) ------------------------------------
    def distort_normalised(self, xy_u: np.ndarray) -> np.ndarray:
        """Undistorted normalised (..., 2) → distorted normalised (..., 2); NaN where not imaged."""
        xy = np.asarray(xy_u, dtype=float)
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        if self.model == "brown":
            k1, k2, k3 = self.k
            p1, p2 = self.p
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            return np.stack([xd, yd], axis=-1)
        if self.model == "fisheye":
            r = np.sqrt(r2)
            theta = np.arctan(r)
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(r > 1e-12, theta / np.where(r > 1e-12, r, 1.0), 1.0)
            scale = np.where(theta <= math.radians(self.max_theta_deg), scale, np.nan)
            return xy * scale[..., None]
        raise ValueError("the division model works in pixels: use foosworld.camera")

    def undistort_normalised(self, xy_d: np.ndarray) -> np.ndarray:
        """Distorted normalised (..., 2) → undistorted normalised (..., 2); NaN where not imaged."""
        xd = np.asarray(xy_d, dtype=float)
        if self.model == "fisheye":
            theta = np.sqrt(np.sum(xd * xd, axis=-1))
            ok = theta <= math.radians(self.max_theta_deg)
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(
                    theta > 1e-12, np.tan(np.minimum(theta, 1.5)) / np.where(theta > 1e-12, theta, 1.0), 1.0
                )
            return xd * np.where(ok, scale, np.nan)[..., None]
        # Brown–Conrady: fixed-point iteration x ← (x_d − tangential(x)) / radial(x), run
        # in OpenCV (C++), then polished here in the same model and checked
        k1, k2, k3 = self.k
        p1, p2 = self.p
        flat = np.ascontiguousarray(xd.reshape(-1, 1, 2), dtype=np.float64)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, _ITERATIONS, 1e-12)
        eye = np.eye(3)
        start = cv2.undistortPoints(flat, eye, np.array([k1, k2, p1, p2, k3]), R=None, P=eye, criteria=crit)
        start = start.reshape(xd.shape)
        x, y = start[..., 0].copy(), start[..., 1].copy()
        for _ in range(_POLISH):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x = (xd[..., 0] - dx) / radial
            y = (xd[..., 1] - dy) / radial
        out = np.stack([x, y], axis=-1)
        back = self.distort_normalised(out)
        bad = ~(np.linalg.norm(back - xd, axis=-1) < 1e-6)
        out[bad] = np.nan
        return out


@dataclass(frozen=True)
class LensCamera(Camera):
    """A :class:`Camera` imaging through a :class:`Lens` (distortion centre: the principal point)."""

    lens: Lens = field(default_factory=Lens)

    def undistort(self, uv_px: np.ndarray) -> np.ndarray:
        if self.lens.model == "division":
            return super().undistort(uv_px)
        f, c = float(self.focal_px), self.center_px
        return self.lens.undistort_normalised((np.asarray(uv_px, float) - c) / f) * f + c

    def distort(self, uv_px: np.ndarray) -> np.ndarray:
        if self.lens.model == "division":
            return super().distort(uv_px)
        f, c = float(self.focal_px), self.center_px
        return self.lens.distort_normalised((np.asarray(uv_px, float) - c) / f) * f + c


def lens_key(cam: Camera) -> tuple[object, ...]:
    """What of a camera's lens the renderer's maps depend on, beyond f, centre and λ."""
    return cam.lens.key() if isinstance(cam, LensCamera) else ()


def best_division_lambda(cam: Camera, n: int = 41) -> float:
    """The division-model λ (px⁻²) that best maps the lens's distorted pixels to its undistorted ones.

    Least squares over a grid of the image where the lens images: ``u_u − c = (u_d − c) / (1 + λ r_d²)``
    is linear in λ after multiplying out, ``(u_d − c) − (u_u − c) = λ r_d² (u_u − c)``.
    """
    W, H = cam.image_size_px
    uu, vv = np.meshgrid(np.linspace(0, W - 1, n), np.linspace(0, H - 1, n))
    uv_d = np.stack([uu.ravel(), vv.ravel()], axis=-1)
    uv_u = cam.undistort(uv_d)
    ok = np.all(np.isfinite(uv_u), axis=1)
    c = cam.center_px
    dd, du = uv_d[ok] - c, uv_u[ok] - c
    a = (np.sum(dd * dd, axis=1, keepdims=True) * du).ravel()
    b = (dd - du).ravel()
    den = float(a @ a)
    return float(a @ b / den) if den > 0 else 0.0


def make_camera(
    focal_px: float,
    principal_point_px: tuple[float, float],
    lens: Lens,
    image_size_px: tuple[int, int],
) -> Camera:
    """Intrinsics for ``lens``: a plain :class:`Camera` for the division model, else a :class:`LensCamera`."""
    pp = (float(principal_point_px[0]), float(principal_point_px[1]))
    size = (int(image_size_px[0]), int(image_size_px[1]))
    if lens.model == "division":
        return Camera(float(focal_px), pp, float(lens.lam), image_size_px=size)
    cam = LensCamera(float(focal_px), pp, 0.0, image_size_px=size, lens=lens)
    return LensCamera(float(focal_px), pp, best_division_lambda(cam), image_size_px=size, lens=lens)


def monotonic_over(lens: Lens, r_max: float, n: int = 400) -> bool:
    """Does the lens map radii 0..``r_max`` (normalised, undistorted) one to one (no fold-over)?"""
    if lens.model != "brown":
        return True
    r = np.linspace(0.0, r_max, n)
    rd = lens.distort_normalised(np.stack([r, np.zeros_like(r)], axis=-1))[:, 0]
    return bool(np.all(np.diff(rd) > 0))
