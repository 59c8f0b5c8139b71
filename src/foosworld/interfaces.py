"""The seam between the program and a table: ``FrameSource``, ``Rods`` and ``Clock``.

The simulator (``foosworld.sim``) and real hardware (``foosworld.hardware``) both
implement these; calibration, vision, control and the runtime only ever see them.

Rod commands before encoder calibration are in raw encoder counts (the only unit a
motor driver knows); :class:`foosworld.world.EncoderCalibration` turns
α ∈ [0, 1] into counts afterwards (eq. 2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


class FrameError(RuntimeError):
    """A frame could not be read (unreadable, truncated, camera gone)."""


@dataclass(frozen=True)
class Frame:
    """One camera image, or a region of it.

    ``image``: (h, w, 3) uint8, BGR (OpenCV order). ``roi_px``: (x0, y0, w, h) of this
    image within the full frame; a full frame has ``(0, 0, W, H)``. ``timestamp_s`` is
    the time of exposure on the source's clock.
    """

    image: np.ndarray
    timestamp_s: float
    roi_px: tuple[int, int, int, int]
    index: int = 0

    @property
    def offset_px(self) -> np.ndarray:
        return np.array(self.roi_px[:2], dtype=float)


def clip_roi_px(
    x0: int, y0: int, w: int, h: int, image_size_px: tuple[int, int]
) -> tuple[int, int, int, int]:
    """The region (x0, y0, w, h) clipped to a (W, H) image; ValueError if nothing is left."""
    W, H = image_size_px
    xa, ya = max(0, int(x0)), max(0, int(y0))
    xb, yb = min(W, int(x0) + int(w)), min(H, int(y0) + int(h))
    if xb <= xa or yb <= ya:
        raise ValueError(f"ROI {(x0, y0, w, h)} lies outside the {W}×{H} image")
    return xa, ya, xb - xa, yb - ya


def crop_frame(frame: Frame, x0: int, y0: int, w: int, h: int) -> Frame:
    """A region of ``frame`` (full-frame pixel coordinates), clipped to what the frame holds.

    The frame may itself be an ROI: the request is clipped to ``frame.roi_px`` and the result's
    ``roi_px`` is in full-frame coordinates.
    """
    fx, fy, fw, fh = frame.roi_px
    xa, ya = max(fx, int(x0)), max(fy, int(y0))
    xb, yb = min(fx + fw, int(x0) + int(w)), min(fy + fh, int(y0) + int(h))
    if xb <= xa or yb <= ya:
        raise ValueError(f"ROI {(x0, y0, w, h)} lies outside the frame's region {frame.roi_px}")
    image = frame.image[ya - fy : yb - fy, xa - fx : xb - fx]
    return Frame(np.ascontiguousarray(image), frame.timestamp_s, (xa, ya, xb - xa, yb - ya), frame.index)


@runtime_checkable
class FrameSource(Protocol):
    """A camera: full frames or regions of interest, each with a timestamp."""

    @property
    def image_size_px(self) -> tuple[int, int]:
        """(width, height) of a full frame."""
        ...

    def grab(self) -> Frame:
        """The newest full frame. Raises :class:`FrameError` when none can be read."""
        ...

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        """The newest frame, cropped to a region (clipped to the image)."""
        ...


@runtime_checkable
class Rods(Protocol):
    """The controlled rods' motors and encoders, addressed by role (``topology.ROLES``).

    Raw positions are encoder counts, in whatever offset and scale the hardware has.
    Negative velocity drives a rod towards its left wall (α = 0).
    """

    @property
    def roles(self) -> tuple[str, ...]: ...

    def read_encoders(self) -> dict[str, float]:
        """Current raw encoder count of each controlled rod."""
        ...

    def drive(self, role: str, velocity: float) -> None:
        """Move at a fraction of full speed in [−1, 1] until told otherwise (or a wall)."""
        ...

    def move_to(self, role: str, counts: float) -> None:
        """Move to a raw encoder target (the driver applies its speed/acceleration limits)."""
        ...

    def set_angle(self, role: str, angle_rad: float) -> None:
        """Turn the rod's foosmen; 0 hangs them straight down to the field."""
        ...

    def stop(self) -> None:
        """Stop every motor now."""
        ...


@runtime_checkable
class Clock(Protocol):
    """Time, injected: the simulator advances its own, hardware uses the wall clock."""

    def now(self) -> float: ...

    def sleep(self, dt_s: float) -> None: ...


class WallClock:
    """The real clock, for hardware."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            time.sleep(dt_s)


class CommandFunnel:
    """Rods whose three motion commands take one path, :meth:`command` (a rate limiter, a
    log, a recording): ``drive``, ``move_to`` and ``set_angle`` are ``command(kind, role, value)``."""

    def command(self, kind: str, role: str, value: float) -> None:
        raise NotImplementedError

    def drive(self, role: str, velocity: float) -> None:
        self.command("drive", role, velocity)

    def move_to(self, role: str, counts: float) -> None:
        self.command("move_to", role, counts)

    def set_angle(self, role: str, angle_rad: float) -> None:
        self.command("set_angle", role, angle_rad)
