"""Pinhole camera with one-parameter division distortion (METHOD §4, §6).

Pixel convention: OpenCV's. Pixel ``(u, v)`` has its centre at integer coordinates,
``u`` to the right, ``v`` down. The pose maps table coordinates (METHOD §3, in units
of ``d_w``) to camera coordinates: ``P_cam = R P_table + t`` (``table2cam``).

Distortion (eq. 4–5): ``v_u = (v_d − c) / (1 + λ r_d²) + c`` with ``r_d = |v_d − c|``
and ``c`` the principal point. Barrel distortion has ``λ < 0``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

PRINCIPAL_POINT_STD_FRAC = 0.02
"""How far (1 σ, a fraction of the image's width and height) a camera's principal point is
taken to lie from the image centre that METHOD §4 assumes, by default: real cameras lie 1-2 %
off it; the generalize grid draws it uniformly within ±4 % (a std of 2.3 %)."""


def undistort_px(uv_d: np.ndarray, lam: float, center_px: np.ndarray) -> np.ndarray:
    """Undistort pixels by the division model (eq. 4–5). ``uv_d``: (..., 2) → (..., 2)."""
    uv_d = np.asarray(uv_d, dtype=float)
    d = uv_d - center_px
    r2 = np.add.reduce(d * d, axis=-1, keepdims=True)
    return d / (1.0 + lam * r2) + center_px


def distort_px(uv_u: np.ndarray, lam: float, center_px: np.ndarray) -> np.ndarray:
    """Inverse of :func:`undistort_px`: (..., 2) → (..., 2).

    Solves ``r_u = r_d / (1 + λ r_d²)`` for ``r_d`` in the numerically stable form
    ``r_d = 2 r_u / (1 + sqrt(1 − 4 λ r_u²))``. Where a pincushion lens (λ > 0) has no
    solution, the result is NaN.
    """
    uv_u = np.asarray(uv_u, dtype=float)
    d = uv_u - center_px
    r_u = np.sqrt(np.add.reduce(d * d, axis=-1, keepdims=True))
    disc = 1.0 - 4.0 * lam * r_u * r_u
    with np.errstate(invalid="ignore"):
        scale = 2.0 / (1.0 + np.sqrt(disc))  # r_d / r_u
    return d * scale + center_px


def rotation_matrix(rvec: np.ndarray) -> np.ndarray:
    """Rodrigues vector (3,) → rotation matrix (3, 3)."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))
    return R


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) → Rodrigues vector (3,)."""
    rvec, _ = cv2.Rodrigues(np.asarray(R, dtype=float))
    return rvec.reshape(3)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose of a camera at ``eye`` looking at ``target`` → (rvec, tvec), ``table2cam``.

    The camera's image ``−v`` axis (up in the picture) is as close to ``up`` as the
    viewing direction allows. All three points in one frame and unit.
    """
    eye, target, up = (np.asarray(a, dtype=float) for a in (eye, target, up))
    z = target - eye
    if np.linalg.norm(z) == 0:
        raise ValueError("eye and look-at points coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)  # image right = forward × up for a y-down image
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("the up vector is parallel to the viewing direction; give another --up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.vstack([x, y, z])  # rows: camera axes in table coordinates
    return rotation_vector(R), -R @ eye


@dataclass(frozen=True)
class Camera:
    """Intrinsics (f, principal point, λ) and pose (``table2cam``, t in d_w).

    Shapes: ``rvec`` (3,), ``tvec`` (3,). ``image_size_px`` is (width, height).
    """

    focal_px: float
    principal_point_px: tuple[float, float]
    lam: float
    rvec: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tvec: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    image_size_px: tuple[int, int] = (1080, 1440)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rvec", np.asarray(self.rvec, dtype=float).reshape(3))
        object.__setattr__(self, "tvec", np.asarray(self.tvec, dtype=float).reshape(3))

    @property
    def K(self) -> np.ndarray:
        u0, v0 = self.principal_point_px
        f = self.focal_px
        return np.array([[f, 0.0, u0], [0.0, f, v0], [0.0, 0.0, 1.0]])

    @functools.cached_property
    def R(self) -> np.ndarray:
        """Rotation (3, 3) ``table2cam`` of ``rvec``, computed once per camera (read-only)."""
        R = rotation_matrix(self.rvec)
        R.flags.writeable = False
        return R

    @functools.cached_property
    def center_px(self) -> np.ndarray:
        c = np.asarray(self.principal_point_px, dtype=float)
        c.flags.writeable = False
        return c

    @functools.cached_property
    def position(self) -> np.ndarray:
        """Camera centre in table coordinates (d_w), shape (3,) (read-only)."""
        c = -self.R.T @ self.tvec
        c.flags.writeable = False
        return c

    def with_pose(self, rvec: np.ndarray, tvec: np.ndarray) -> Camera:
        return replace(self, rvec=np.asarray(rvec, float), tvec=np.asarray(tvec, float))

    # -- pixels ----------------------------------------------------------------------
    def undistort(self, uv_px: np.ndarray) -> np.ndarray:
        return undistort_px(uv_px, self.lam, self.center_px)

    def distort(self, uv_px: np.ndarray) -> np.ndarray:
        return distort_px(uv_px, self.lam, self.center_px)

    def to_cam(self, xyz_table: np.ndarray) -> np.ndarray:
        """Table points (N, 3) → camera coordinates (N, 3)."""
        return np.asarray(xyz_table, dtype=float) @ self.R.T + self.tvec

    def project_undistorted(self, xyz_table: np.ndarray) -> np.ndarray:
        """Pinhole projection (eq. 3) without distortion: (N, 3) → (N, 2) px."""
        pc = self.to_cam(np.atleast_2d(xyz_table))
        return pc[:, :2] / pc[:, 2:3] * self.focal_px + self.center_px

    def project(self, xyz_table: np.ndarray) -> np.ndarray:
        """Table points (N, 3) in d_w → distorted pixels (N, 2) (eq. 3–5)."""
        return self.distort(self.project_undistorted(xyz_table))

    # -- back-projection -------------------------------------------------------------
    def ray(self, uv_px: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) → normalised image coordinates (x', y') (N, 2) (eq. 18)."""
        return (self.undistort(np.atleast_2d(uv_px)) - self.center_px) / self.focal_px

    def backproject_to_plane(self, uv_px: np.ndarray, z_dw: float) -> np.ndarray:
        """Pixels (N, 2) → table (X, Y) (N, 2) on the plane ``Z = z_dw`` (eq. 18–21).

        Solves ``[r13 Z + t_x, r23 Z + t_y, r33 Z + t_z]ᵀ = B [Z_c, X, Y]ᵀ`` per pixel
        with ``B = [[x', −r11, −r12], [y', −r21, −r22], [1, −r31, −r32]]``, all pixels in
        one batched solve. A singular ``B`` (ray parallel to the plane) is nudged by one
        pixel, as METHOD §6 allows.
        """
        uv = np.atleast_2d(np.asarray(uv_px, dtype=float))
        R, t = self.R, self.tvec
        rhs = R[:, 2] * z_dw + t
        B = np.empty((len(uv), 3, 3))
        B[:, :, 1:] = -R[:, :2]
        B[:, 2, 0] = 1.0
        B[:, :2, 0] = self.ray(uv)
        # det B = (x', y', 1) · (r1 × r2) = (x', y', 1) · r3: the ray's Z component
        flat = np.abs(B[:, :, 0] @ R[:, 2]) <= 1e-12
        if flat.any():
            B[flat, :2, 0] = self.ray(uv[flat] + 1.0)
        return np.linalg.solve(B, np.broadcast_to(rhs[:, None], (len(uv), 3, 1)))[:, 1:, 0]

    @functools.cached_property
    def _R_floats(self) -> tuple[float, ...]:
        """R's nine entries, row by row, as plain floats (for :meth:`backproject_point`)."""
        return tuple(float(x) for x in self.R.reshape(9))

    def backproject_point(self, u_px: float, v_px: float, z_dw: float) -> tuple[float, float]:
        """One pixel → table (X, Y) on the plane ``Z = z_dw`` (eq. 18–21), in plain floats.

        :meth:`backproject_to_plane` for a single pixel, solved by Cramer's rule: with
        ``a = (x', y', 1)`` and ``r_j`` the columns of R, ``det B = a · r3``,
        ``X = −a · (rhs × r2) / det B`` and ``Y = −a · (r1 × rhs) / det B``. The play loop
        needs one pixel per frame, where numpy's per-call overhead would cost ~20x the
        arithmetic.
        """
        r11, r12, r13, r21, r22, r23, r31, r32, r33 = self._R_floats
        tx, ty, tz = (float(x) for x in self.tvec)
        cu, cv = self.principal_point_px
        f = self.focal_px
        # rhs = r3 Z + t
        bx, by, bz = r13 * z_dw + tx, r23 * z_dw + ty, r33 * z_dw + tz
        for nudge in (0.0, 1.0):
            du, dv = u_px + nudge - cu, v_px + nudge - cv
            k = 1.0 / ((1.0 + self.lam * (du * du + dv * dv)) * f)  # undistort (eq. 4-5), normalise (eq. 18)
            x, y = du * k, dv * k
            det = x * r13 + y * r23 + r33
            if abs(det) > 1e-12:  # else the ray is parallel to the plane: nudge it by a pixel
                break
        # rhs × r2 and r1 × rhs
        c1 = (by * r32 - bz * r22, bz * r12 - bx * r32, bx * r22 - by * r12)
        c2 = (r21 * bz - r31 * by, r31 * bx - r11 * bz, r11 * by - r21 * bx)
        return (
            -(x * c1[0] + y * c1[1] + c1[2]) / det,
            -(x * c2[0] + y * c2[1] + c2[2]) / det,
        )


def perpendicular_camera(
    theta_rad: float,
    t_xy_dw: tuple[float, float],
    zc_over_f: float,
    focal_px: float,
    principal_point_px: tuple[float, float],
    lam: float = 0.0,
    image_size_px: tuple[int, int] = (1080, 1440),
) -> Camera:
    """Camera looking straight down the table's Z axis (METHOD §6, eq. 22–24).

    ``R`` is a rotation by θ about the optical axis; ``t_x, t_y`` and the scale
    ``Z_c / f`` (d_w per pixel at the rod plane) come from the foosmen topology.
    """
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([t_xy_dw[0], t_xy_dw[1], zc_over_f * focal_px])
    return Camera(focal_px, principal_point_px, lam, rotation_vector(R), t, image_size_px)


def ball_xy_perpendicular(uv_px: np.ndarray, cam: Camera, z_dw: float) -> np.ndarray:
    """Closed form of eq. 22–24: a perpendicular camera's ball pixel → table (X, Y), (N, 2).

    With ``r31 = r32 = 0`` the depth of the plane is ``Z_c = t_z + r33 Z`` for every pixel,
    and (X, Y) follows by rotating the scaled normalised ray back by −θ.
    """
    R = cam.R
    if abs(R[2, 0]) > 1e-9 or abs(R[2, 1]) > 1e-9:
        raise ValueError("ball_xy_perpendicular needs a camera looking straight down Z")
    xy_n = cam.ray(uv_px)
    z_c = cam.tvec[2] + R[2, 2] * z_dw
    p_cam_xy = xy_n * z_c - cam.tvec[:2]
    return p_cam_xy @ R[:2, :2]  # R2ᵀ applied to each row
