"""Colour models in HSV for foosmen, ball and field (METHOD §5).

OpenCV's 8-bit HSV is used throughout: hue ``H ∈ [0, 180)`` (two degrees per unit,
wrapping at 180: red sits on both ends), saturation ``S`` and value ``V`` in
``[0, 255]``. A :class:`ColourModel` is hue-dominant — a hue interval that may
wrap, a saturation interval and a deliberately generous value interval — so that
a team colour survives shading and uneven light (METHOD §5: "hue separated from
intensity, for robustness to light"). Colours with almost no saturation (white,
grey, black teams) have no meaningful hue; they are modelled as *achromatic*: any
hue, low saturation, and a value interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

HUE_PERIOD = 180.0
"""OpenCV 8-bit hue period (one unit = 2°)."""

ACHROMATIC_SAT = 45.0
"""Median saturation below which a colour is treated as achromatic (hue meaningless)."""

MIN_CHROMATIC_VALUE = 16.0
"""Darkest value (0-255) whose hue still means something: deep shadow on a coloured foosman."""


def hue_difference(h1: np.ndarray | float, h2: np.ndarray | float) -> np.ndarray:
    """Signed circular difference ``h1 − h2`` in OpenCV hue units, in ``[−90, 90)``."""
    d = (np.asarray(h1, dtype=float) - np.asarray(h2, dtype=float) + HUE_PERIOD / 2) % HUE_PERIOD
    return d - HUE_PERIOD / 2


def circular_mean_hue(h: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Circular mean of hues (N,) in OpenCV units, optionally weighted (e.g. by saturation)."""
    ang = np.asarray(h, dtype=float) * (2 * np.pi / HUE_PERIOD)
    w = np.ones_like(ang) if weights is None else np.asarray(weights, dtype=float)
    c, s = np.sum(w * np.cos(ang)), np.sum(w * np.sin(ang))
    return float((np.arctan2(s, c) * HUE_PERIOD / (2 * np.pi)) % HUE_PERIOD)


@dataclass(frozen=True)
class ColourModel:
    """A colour as an HSV box with a circular hue interval (OpenCV 8-bit units).

    ``hue_mean`` ∈ [0, 180) and ``hue_spread`` (half-width) describe the hue interval
    ``hue_mean ± hue_spread`` (wrapping at 180). ``hue_spread >= 90`` means any hue
    (achromatic colours). ``sat_range``/``val_range`` are inclusive ``(lo, hi)``.
    """

    hue_mean: float
    hue_spread: float
    sat_range: tuple[float, float]
    val_range: tuple[float, float]

    # -- construction --------------------------------------------------------------
    @classmethod
    def from_pixels(
        cls,
        pixels: np.ndarray,
        *,
        space: str = "bgr",
        hue_margin: float = 4.0,
        hue_scale: float = 1.5,
        min_hue_spread: float = 7.0,
        max_hue_spread: float = 20.0,
        val_slack: float = 0.8,
    ) -> ColourModel:
        """Learn a model from example pixels with robust statistics.

        Parameters
        ----------
        pixels : (N, 3) uint8 (or (..., 3)), BGR by default, HSV if ``space="hsv"``.
        hue_margin, hue_scale : the hue half-width is ``hue_scale × P90(|h − mean|) +
            hue_margin``, clipped to ``[min_hue_spread, max_hue_spread]`` so that a few
            outlying pixels cannot widen the model to a neighbouring colour.
        val_slack : the value interval's lower end is ``(1 − val_slack) × P5(V)``: a
            foosman in shadow keeps its hue, not its brightness.
        """
        px = np.asarray(pixels).reshape(-1, 3)
        if len(px) == 0:
            raise ValueError("cannot learn a colour from zero pixels")
        if space == "bgr":
            hsv = cv2.cvtColor(px.astype(np.uint8).reshape(-1, 1, 3), cv2.COLOR_BGR2HSV).reshape(-1, 3)
        elif space == "hsv":
            hsv = px
        else:
            raise ValueError(f"space must be 'bgr' or 'hsv', got {space!r}")
        h, s, v = (hsv[:, i].astype(float) for i in range(3))
        s_med = float(np.median(s))
        v_lo = (1.0 - val_slack) * float(np.percentile(v, 5))
        v_hi = 255.0
        if s_med < ACHROMATIC_SAT:
            s_hi = min(255.0, float(np.percentile(s, 95)) * 1.3 + 10.0)
            v_lo = max(0.0, float(np.percentile(v, 5)) * 0.7)
            v_hi = min(255.0, float(np.percentile(v, 95)) * 1.3 + 10.0)
            return cls(0.0, 90.0, (0.0, s_hi), (v_lo, v_hi))
        # A chromatic colour: washed-out pixels (a grey rod, a shadow caught with the
        # foosmen) carry no hue, and the mask drops them anyway (its saturation floor).
        keep = s >= ACHROMATIC_SAT * 0.6
        h, s, v = h[keep], s[keep], v[keep]
        v_lo = (1.0 - val_slack) * float(np.percentile(v, 5))
        # Weight hue by saturation: the hue of a washed-out pixel is noise.
        mean = circular_mean_hue(h, weights=s)
        dev = np.abs(hue_difference(h, mean))
        spread = hue_scale * float(np.percentile(dev, 90)) + hue_margin
        spread = float(np.clip(spread, min_hue_spread, max_hue_spread))
        s_lo = max(ACHROMATIC_SAT * 0.6, 0.6 * float(np.percentile(s, 5)))
        return cls(mean, spread, (s_lo, 255.0), (max(v_lo, MIN_CHROMATIC_VALUE), v_hi))

    @classmethod
    def from_hex(cls, color: str, *, hue_spread: float = 10.0) -> ColourModel:
        """A model around a user-given sRGB colour ``'#rrggbb'``.

        Generous by design: saturation down to half the colour's, value down to a
        third of it (shadow), any brightness above.
        """
        c = color.strip()
        if len(c) != 7 or c[0] != "#":
            raise ValueError(f"colour must look like '#rrggbb', got {color!r}")
        r, g, b = (int(c[i : i + 2], 16) for i in (1, 3, 5))
        h, s, v = cv2.cvtColor(np.array([[[b, g, r]]], np.uint8), cv2.COLOR_BGR2HSV)[0, 0].astype(float)
        if s < ACHROMATIC_SAT:
            return cls(
                0.0,
                90.0,
                (0.0, max(s * 1.5 + 15.0, 40.0)),
                (max(0.0, v * 0.6 - 10), min(255.0, v * 1.4 + 20)),
            )
        return cls(
            float(h), hue_spread, (max(ACHROMATIC_SAT * 0.6, 0.5 * s), 255.0), (max(20.0, v / 3.0), 255.0)
        )

    # -- use -----------------------------------------------------------------------
    @property
    def achromatic(self) -> bool:
        return self.hue_spread >= HUE_PERIOD / 2

    def _hue_ranges(self) -> list[tuple[float, float]]:
        """One or two inclusive hue intervals inside [0, 179] covering mean ± spread."""
        if self.achromatic:
            return [(0.0, 179.0)]
        lo, hi = self.hue_mean - self.hue_spread, self.hue_mean + self.hue_spread
        if lo < 0:
            return [(0.0, hi), (lo + HUE_PERIOD, 179.0)]
        if hi > 179.0:
            return [(lo, 179.0), (0.0, hi - HUE_PERIOD)]
        return [(lo, hi)]

    def mask_hsv(self, hsv: np.ndarray) -> np.ndarray:
        """Mask (h, w) uint8 ∈ {0, 255} of an HSV image (h, w, 3) uint8."""
        s0, s1 = self.sat_range
        v0, v1 = self.val_range
        out: np.ndarray | None = None
        for h0, h1 in self._hue_ranges():
            lower = np.array([np.ceil(h0), np.ceil(s0), np.ceil(v0)], dtype=np.uint8)
            upper = np.array([np.floor(h1), np.floor(s1), np.floor(v1)], dtype=np.uint8)
            m = cv2.inRange(hsv, lower, upper)
            out = m if out is None else cv2.bitwise_or(out, m)
        assert out is not None
        return out

    def mask(self, image_bgr: np.ndarray) -> np.ndarray:
        """Mask (h, w) uint8 ∈ {0, 255} of the pixels of this colour in a BGR image (h, w, 3)."""
        return self.mask_hsv(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV))

    def contains_hsv(self, hsv: np.ndarray) -> np.ndarray:
        """Boolean membership of HSV values (..., 3) (float or uint8)."""
        hsv = np.asarray(hsv, dtype=float)
        ok = (hsv[..., 1] >= self.sat_range[0]) & (hsv[..., 1] <= self.sat_range[1])
        ok &= (hsv[..., 2] >= self.val_range[0]) & (hsv[..., 2] <= self.val_range[1])
        if not self.achromatic:
            ok &= np.abs(hue_difference(hsv[..., 0], self.hue_mean)) <= self.hue_spread
        return ok

    def score_hsv(self, hsv: np.ndarray) -> np.ndarray:
        """Colour likeness in [0, 1] of HSV values (..., 3): 1 at the model's hue, 0 at its edge."""
        hsv = np.asarray(hsv, dtype=float)
        if self.achromatic:
            return np.clip(1.0 - hsv[..., 1] / max(self.sat_range[1], 1.0), 0.0, 1.0)
        d = np.abs(hue_difference(hsv[..., 0], self.hue_mean)) / self.hue_spread
        return np.clip(1.0 - d, 0.0, 1.0)

    def distance(self, other: ColourModel) -> float:
        """Dimensionless separation of two models; > 1 means their hue intervals do not overlap.

        Chromatic pairs: circular hue gap over the sum of the half-widths. A chromatic
        and an achromatic model are told apart by saturation: the gap between the
        chromatic model's lowest saturation and the achromatic one's highest, in units
        of 30 saturation levels. Two achromatic models: the gap between value intervals.
        """
        if self.achromatic and other.achromatic:
            a, b = self.val_range, other.val_range
            gap = max(a[0] - b[1], b[0] - a[1])
            mid = 0.5 * (a[0] + a[1]) - 0.5 * (b[0] + b[1])
            return float(max(gap, 0.0) / 30.0 + abs(mid) / 255.0)
        if self.achromatic or other.achromatic:
            chrom, achrom = (other, self) if self.achromatic else (self, other)
            return float(max(chrom.sat_range[0] - achrom.sat_range[1], 0.0) / 30.0 + 1.0)
        gap = abs(float(hue_difference(self.hue_mean, other.hue_mean)))
        return gap / (self.hue_spread + other.hue_spread)
