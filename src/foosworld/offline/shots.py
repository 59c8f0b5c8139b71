"""Shot changes and camera motion in a video: the stable segments (issue #12, item 7).

Broadcast-style video cuts between cameras, zooms and pans. A calibration holds only
while the camera holds still, so the video is split into *segments*: runs of frames
between which the picture moved by less than the rod-line localisation accuracy.
The motion between consecutive frames is a similarity (scale, rotation, shift) fitted
with RANSAC to corners tracked by pyramidal Lucas–Kanade on a small grey copy; the
table and the floor are most of the picture, so moving hands and people are outliers.
A cut is a frame where too few corners can be followed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MOTION_SIZE_PX = 480
"""Long side of the grey copy used for motion: enough corners, a few ms per frame."""

STILL_SHIFT_FRAC = 1.5e-3
"""Largest image motion (of the long side) between frames of one segment: ~ the rod-line accuracy."""

DRIFT_SHIFT_FRAC = 1e-2
"""Largest image motion (of the long side) between frames of a slow camera motion (a pan or zoom that
the corners are followed through): each such frame is its own geometry, re-fitted."""


@dataclass(frozen=True)
class FrameMotion:
    """Motion of frame i relative to frame i − 1.

    ``shift_frac``: the largest displacement the fitted similarity gives any image corner,
    over the image's long side; ``tracked``: whether enough corners were followed (False
    at a cut).
    """

    shift_frac: float
    tracked: bool


def motion_grey(image: np.ndarray) -> np.ndarray:
    """The small grey copy (long side :data:`MOTION_SIZE_PX`) used for motion."""
    H, W = image.shape[:2]
    s = min(1.0, MOTION_SIZE_PX / max(H, W))
    g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    return cv2.resize(g, (round(W * s), round(H * s)), interpolation=cv2.INTER_AREA) if s < 1 else g


def frame_motion(prev: np.ndarray, cur: np.ndarray) -> FrameMotion:
    """Similarity motion between two small grey frames (:func:`motion_grey`)."""
    h, w = prev.shape[:2]
    pts = cv2.goodFeaturesToTrack(prev, 200, 0.01, max(4, min(h, w) // 40))
    if pts is None or len(pts) < 12:
        return FrameMotion(np.inf, False)
    nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev, cur, pts, None, winSize=(15, 15), maxLevel=3)
    ok = st.ravel() == 1
    if ok.sum() < 12:
        return FrameMotion(np.inf, False)
    M, inl = cv2.estimateAffinePartial2D(pts[ok], nxt[ok], method=cv2.RANSAC, ransacReprojThreshold=1.0)
    if M is None or inl is None or inl.sum() < max(12, 0.3 * ok.sum()):
        return FrameMotion(np.inf, False)
    corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], float)
    moved = corners @ M[:, :2].T + M[:, 2]
    return FrameMotion(float(np.max(np.linalg.norm(moved - corners, axis=1)) / max(h, w)), True)


def segments_from_motion(
    motion: list[FrameMotion], still_frac: float = STILL_SHIFT_FRAC
) -> list[tuple[int, int]]:
    """[start, stop) frame ranges between which the camera held still.

    ``motion[i]`` is frame i relative to i − 1 (``motion[0]`` is ignored). A frame that
    moved by more than ``still_frac`` of the image, or could not be followed (a cut),
    starts a new segment. (Per frame, not accumulated: the fitted motion of a still
    camera is a few tenths of a working pixel of noise, which would add up. A pan slower
    than ``still_frac`` per frame therefore stays in one segment.)
    """
    segs: list[tuple[int, int]] = []
    start = 0
    for i in range(1, len(motion)):
        m = motion[i]
        if not m.tracked or m.shift_frac > still_frac:
            segs.append((start, i))
            start = i
    segs.append((start, len(motion)))
    return segs


def drifting(motion: list[FrameMotion], min_frames: int, drift_frac: float = DRIFT_SHIFT_FRAC) -> np.ndarray:
    """(N,) bool: frames of a slow camera motion (a pan or zoom followed frame to frame).

    A frame is drifting when it lies in a run of at least ``min_frames`` consecutive frames
    each followed from the one before (no cut) by a motion of at most ``drift_frac`` of the
    picture. Such a frame holds a calibration of its own (the camera moved, the table did
    not): unlike a cut or a fast zoom, it is searched, with its own rods and field.
    """
    n = len(motion)
    out = np.zeros(n, bool)
    start = 0
    for i in range(1, n + 1):
        linked = i < n and motion[i].tracked and motion[i].shift_frac <= drift_frac
        if not linked:
            if i - start >= min_frames:
                out[start:i] = True
            start = i
    return out
