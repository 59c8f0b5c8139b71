"""Camera pose from the controlled foosmen (METHOD §6, extrinsics).

SQPnP (globally optimal PnP, OpenCV ``SOLVEPNP_SQPNP``) on *undistorted* pixels with the
intrinsics ``K``, optionally polished by Levenberg–Marquardt (``solvePnPRefineLM``).
The pose is ``table2cam``: ``P_cam = R P_table + t``, t in units of d_w.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.errors import CalibrationError


@dataclass(frozen=True)
class PoseEstimate:
    """``rvec`` (3,), ``tvec`` (3,) table→camera (d_w); ``rms_px``: reprojection RMS;
    ``residuals_px`` (N, 2): observed − reprojected, undistorted pixels."""

    rvec: np.ndarray
    tvec: np.ndarray
    rms_px: float
    residuals_px: np.ndarray

    @property
    def R(self) -> np.ndarray:
        return cv2.Rodrigues(self.rvec.reshape(3, 1))[0]


def intrinsic_matrix(focal_px: float, principal_point_px: tuple[float, float] | np.ndarray) -> np.ndarray:
    """K (3, 3) with zero skew and square pixels (METHOD §4, eq. 3)."""
    u0, v0 = (float(x) for x in principal_point_px)
    return np.array([[focal_px, 0.0, u0], [0.0, focal_px, v0], [0.0, 0.0, 1.0]])


def project_undistorted_px(
    xyz_dw: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, K: np.ndarray
) -> np.ndarray:
    """Pinhole projection (eq. 3) of table points (N, 3) → undistorted pixels (N, 2)."""
    R = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]
    pc = np.asarray(xyz_dw, float) @ R.T + np.asarray(tvec, float).reshape(3)
    uvw = pc @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def solve_pose(xyz_dw: np.ndarray, uv_px: np.ndarray, K: np.ndarray, *, refine: bool = True) -> PoseEstimate:
    """Pose from N ≥ 4 table points (N, 3) in d_w and their undistorted pixels (N, 2).

    Raises :class:`CalibrationError` when PnP fails or puts the table behind the camera.
    """
    obj = np.ascontiguousarray(np.asarray(xyz_dw, float).reshape(-1, 3))
    img = np.ascontiguousarray(np.asarray(uv_px, float).reshape(-1, 2))
    if len(obj) != len(img) or len(obj) < 4:
        raise CalibrationError(f"PnP needs ≥ 4 matched points, got {len(obj)} world and {len(img)} image")
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise CalibrationError("SQPnP found no pose for the foosmen; check their identification")
    if refine:
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
    rvec, tvec = rvec.reshape(3), tvec.reshape(3)
    R = cv2.Rodrigues(rvec.reshape(3, 1))[0]
    if np.any(obj @ R.T[:, 2] + tvec[2] <= 0):
        raise CalibrationError("PnP put foosmen behind the camera; the point correspondences are wrong")
    res = img - project_undistorted_px(obj, rvec, tvec, K)
    return PoseEstimate(rvec, tvec, float(np.sqrt(np.mean(np.sum(res**2, axis=1)))), res)
