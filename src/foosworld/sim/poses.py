"""The four reference camera poses of the original evaluation (METHOD §8), for any table.

Each pose is a viewing direction; the distance is fitted so that the whole table (its
eight corners, :func:`foosworld.sim.scene.table_corners_dw`) is in the distorted image
with a margin. So the poses scale with the table and with the intrinsics.

1. perpendicular, straight above the centre, the image's long axis along table X;
2. above the table, tilted ~15° and offset;
3. little perspective: high, tilted only 4° about an axis parallel to the Y edges
   (the case where the focal length is unobservable, METHOD §8 Beyond);
4. strongly oblique, 35° from vertical, from beyond the corner (X < 0, Y < 0). Lower
   (45°) the end and side walls hide the keeper and the foosmen at the near wall.
"""

from __future__ import annotations

import math

import numpy as np

from foosworld.camera import Camera, look_at, rotation_matrix, rotation_vector
from foosworld.sim.profiles import TableProfile
from foosworld.sim.scene import WALL_TOP_Z_DW, table_corners_dw

POSES = (1, 2, 3, 4)
DEFAULT_FOCAL_PX = 1152.0
DEFAULT_LAMBDA = -153e-9
DEFAULT_IMAGE_SIZE_PX = (1080, 1440)

# (tilt from vertical, azimuth of the eye around the target, target offset (X, Y) d_w,
#  up vector, distance factor beyond the tightest fit)
_POSE_SPECS: dict[int, tuple[float, float, tuple[float, float], tuple[float, float, float], float]] = {
    1: (0.0, 0.0, (0.0, 0.0), (1.0, 0.0, 0.0), 1.0),
    2: (15.0, 200.0, (0.04, 0.03), (1.0, 0.0, 0.0), 1.02),
    3: (4.0, 180.0, (0.0, 0.0), (1.0, 0.0, 0.0), 1.15),
    4: (35.0, 225.0, (0.0, 0.0), (1.0, 0.0, 0.0), 1.02),
}


def default_intrinsics(
    focal_px: float | None = None,
    lam: float | None = None,
    image_size_px: tuple[int, int] | None = None,
    principal_point_px: tuple[float, float] | None = None,
) -> Camera:
    """The original camera (METHOD §4): f = 1152 px, principal point at the centre, λ = −153e-9."""
    size = tuple(image_size_px or DEFAULT_IMAGE_SIZE_PX)
    pp = principal_point_px or (size[0] / 2.0, size[1] / 2.0)
    return Camera(
        float(DEFAULT_FOCAL_PX if focal_px is None else focal_px),
        (float(pp[0]), float(pp[1])),
        float(DEFAULT_LAMBDA if lam is None else lam),
        image_size_px=(int(size[0]), int(size[1])),
    )


def corners_in_view(cam: Camera, profile: TableProfile, margin_frac: float = 0.0) -> bool:
    """Do all table corners project inside the (distorted) image, ``margin_frac`` of W from its edges?"""
    pts = table_corners_dw(profile)
    pc = cam.to_cam(pts)
    if np.any(pc[:, 2] <= 0):
        return False
    uv = cam.project(pts)
    W, H = cam.image_size_px
    m = margin_frac * W
    return bool(
        np.all(np.isfinite(uv))
        and np.all(uv[:, 0] >= m)
        and np.all(uv[:, 0] <= W - 1 - m)
        and np.all(uv[:, 1] >= m)
        and np.all(uv[:, 1] <= H - 1 - m)
    )


def _fit_distance(
    intr: Camera,
    profile: TableProfile,
    target: np.ndarray,
    direction: np.ndarray,
    up: np.ndarray,
    margin_frac: float,
) -> float:
    lo, hi = 0.3, 50.0  # d_w
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        rvec, tvec = look_at(target + mid * direction, target, up)
        if corners_in_view(intr.with_pose(rvec, tvec), profile, margin_frac):
            hi = mid
        else:
            lo = mid
    return hi


def reference_pose(
    pose: int, profile: TableProfile, intrinsics: Camera | None = None, margin_frac: float = 0.04
) -> Camera:
    """Reference pose ``pose`` (1–4) of the module docstring for ``profile``'s table.

    ``intrinsics`` supplies f, principal point, λ and image size (default: the
    original camera); the returned camera has them and the fitted pose.
    """
    if pose not in _POSE_SPECS:
        raise ValueError(f"unknown pose {pose!r}: use one of {POSES}")
    intr = intrinsics or default_intrinsics()
    tilt, azim, (ox, oy), up, factor = _POSE_SPECS[pose]
    r = profile.ratios
    target = np.array([r.d_l / 2 + ox, 0.5 + oy, 0.5 * r.d_h])
    t, a = math.radians(tilt), math.radians(azim)
    direction = np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), -math.cos(t)])
    dist = _fit_distance(intr, profile, target, direction, np.asarray(up, float), margin_frac) * factor
    rvec, tvec = look_at(target + dist * direction, target, np.asarray(up, float))
    return intr.with_pose(rvec, tvec)


def pose_from_look_at(
    eye_m: np.ndarray,
    look_at_m: np.ndarray,
    up_m: np.ndarray,
    profile: TableProfile,
    intrinsics: Camera | None = None,
) -> Camera:
    """A camera at ``eye_m`` looking at ``look_at_m`` (metres, table frame; above the table Z < 0).

    ``up_m`` is the direction that appears up in the image. Raises ``ValueError``
    when the camera does not see the whole table.
    """
    d = profile.d_w_m
    eye, target, up = (np.asarray(v, float).reshape(3) for v in (eye_m, look_at_m, up_m))
    rvec, tvec = look_at(eye / d, target / d, up)
    cam = (intrinsics or default_intrinsics()).with_pose(rvec, tvec)
    if not eye[2] / d < WALL_TOP_Z_DW:
        raise ValueError(
            f"a camera at ({_xyz(eye)}) m is not above the table (its walls' tops are at Z = "
            f"{WALL_TOP_Z_DW * d:.3f} m and above the table Z is more negative): give a negative Z, "
            "e.g. --eye 0.5,0.3,-1.2"
        )
    if not corners_in_view(cam, profile):
        raise ValueError(
            f"a camera at ({_xyz(eye)}) m looking at ({_xyz(target)}) m does not see the "
            "whole table (a corner falls outside the image or behind the camera); move it further away "
            "or point it at the table centre "
            f"({profile.ratios.d_l * d / 2:.3f}, {0.5 * d:.3f}, 0) m; above the table Z is negative"
        )
    return cam


def _xyz(v: np.ndarray) -> str:
    return ", ".join(f"{float(x):.3f}" for x in v)


def camera_seeing_table(
    profile: TableProfile,
    intrinsics: Camera,
    tilt_deg: float,
    azimuth_deg: float,
    roll_deg: float,
    target_offset_dw: tuple[float, float] | list[float] = (0.0, 0.0),
    margin_frac: float = 0.04,
    distance_factor: float = 1.0,
) -> Camera | None:
    """A camera looking at the table centre from ``tilt_deg`` off vertical, from ``azimuth_deg``
    (0: beyond the far end, +X; 90: beyond the side Y = d_w), rolled by ``roll_deg`` about its
    axis, at ``distance_factor`` times the least distance that keeps the whole table in the image
    (``margin_frac`` of W from its edges). None if no distance up to 50 d_w does.
    """
    r = profile.ratios
    target = np.array([r.d_l / 2 + target_offset_dw[0], 0.5 + target_offset_dw[1], 0.5 * r.d_h])
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    direction = np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), -math.cos(t)])
    c, s = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
    roll = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    up = np.array([1.0, 0.0, 0.0]) if tilt_deg < 1e-6 else -np.array([direction[0], direction[1], 0.0])

    def at(dist: float) -> Camera:
        rvec, tvec = look_at(target + dist * direction, target, up)
        R = roll @ rotation_matrix(rvec)
        return intrinsics.with_pose(rotation_vector(R), roll @ tvec)

    lo, hi = 0.3, 50.0
    if not corners_in_view(at(hi), profile, margin_frac):
        return None
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if corners_in_view(at(mid), profile, margin_frac):
            hi = mid
        else:
            lo = mid
    cam = at(hi * distance_factor)
    return cam if corners_in_view(cam, profile, margin_frac) else None
