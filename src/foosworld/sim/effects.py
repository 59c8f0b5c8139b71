"""What a real camera does to the image besides the lens: blur, colour, falloff, compression.

:class:`CameraEffects` is applied by :class:`foosworld.sim.render.CameraRenderer` to every
frame and ROI, in the order a camera applies them:

1. exposure motion blur: the frame is the mean of sub-frames rendered over the exposure
   ``exposure_s`` (the simulated state is integrated back along its velocities);
2. vignetting: light falls off towards the corners, ``gain = 1 − vignetting (r / r_corner)²``
   about the principal point;
3. white balance off: per-channel gains (R, G, B);
4. sensor noise (Gaussian, ``SimTable(noise_sigma=...)``);
5. JPEG compression at ``jpeg_quality`` (as a camera's MJPEG stream or a recorded video).

The defaults do nothing, so a default scene renders exactly as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.jsonio import fields_dict

MAX_SUBFRAMES = 5


@dataclass(frozen=True)
class CameraEffects:
    """Camera effects; every field's default leaves the image unchanged."""

    exposure_s: float = 0.0
    vignetting: float = 0.0  # fraction of light lost at the image corner
    white_balance_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    jpeg_quality: int | None = None  # 1..100; None: no compression

    def __post_init__(self) -> None:
        if not self.exposure_s >= 0:
            raise ValueError(f"exposure {self.exposure_s} s must be ≥ 0")
        if not 0.0 <= self.vignetting < 1.0:
            raise ValueError(f"vignetting {self.vignetting} must lie in [0, 1)")
        if any(not g > 0 for g in self.white_balance_rgb):
            raise ValueError(f"white-balance gains {self.white_balance_rgb} must be positive")
        if self.jpeg_quality is not None and not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"JPEG quality {self.jpeg_quality} must lie in 1..100")

    @property
    def has_gain(self) -> bool:
        return self.vignetting > 0 or tuple(self.white_balance_rgb) != (1.0, 1.0, 1.0)

    def as_dict(self) -> dict[str, object]:
        return fields_dict(self)


def gain_map(effects: CameraEffects, size_px: tuple[int, int], centre_px: np.ndarray) -> np.ndarray:
    """Per-pixel BGR gain (H, W, 3) float32 of vignetting and white balance."""
    W, H = size_px
    uu, vv = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    c = np.asarray(centre_px, dtype=np.float32)
    r2 = (uu - c[0]) ** 2 + (vv - c[1]) ** 2
    corners = np.array([[0, 0], [W - 1, 0], [0, H - 1], [W - 1, H - 1]], np.float32)
    r2_corner = float(np.max(np.sum((corners - c) ** 2, axis=1)))
    fall = 1.0 - np.float32(effects.vignetting) * r2 / np.float32(r2_corner)
    r, g, b = (np.float32(x) for x in effects.white_balance_rgb)
    return np.stack([fall * b, fall * g, fall * r], axis=-1).astype(np.float32)


def apply_gain(img_bgr: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """``img · gain``, rounded and clipped to 8 bits."""
    out = img_bgr.astype(np.float32) * gain
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def jpeg_round_trip(img_bgr: np.ndarray, quality: int) -> np.ndarray:
    """The image after JPEG compression at ``quality`` (its blocks and ringing)."""
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(img_bgr), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover
        raise RuntimeError("JPEG encoding failed")
    out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    assert out is not None
    return out
