"""Colour models in HSV for foosmen, ball and field (METHOD §5).

OpenCV's 8-bit HSV is used throughout: hue ``H ∈ [0, 180)`` (two degrees per unit,
wrapping at 180: red sits on both ends), saturation ``S`` and value ``V`` in
``[0, 255]``. A :class:`ColourModel` is hue-dominant — a hue interval that may
wrap, a saturation interval and a deliberately generous value interval — so that
a team colour survives shading and uneven light (METHOD §5: "hue separated from
intensity, for robustness to light"). Colours with almost no saturation (white,
grey, black teams) have no meaningful hue; they are modelled as *achromatic*: any
hue, low saturation, and a value interval. The ball's colour is the same kind of model,
learned by its own rule (:meth:`ColourModel.from_ball_pixels`): a ball is one uniform
colour (invariant 8), so its model can be tighter than a team's.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

HUE_PERIOD = 180.0
"""OpenCV 8-bit hue period (one unit = 2°)."""

ACHROMATIC_SAT = 45.0
"""Median saturation below which a colour is treated as achromatic (hue meaningless)."""

BALL_ACHROMATIC_SAT = 50.0
"""Median saturation below which a ball is treated as achromatic (:meth:`ColourModel.from_ball_pixels`)."""

BALL_ACHROMATIC_CHROMA = 20.0
"""Median chroma (S·V/255: grey levels between a pixel's strongest and weakest channel)
below which a ball is achromatic whatever its saturation. A dark pixel's saturation is a
ratio of two small numbers: a black ball's pixels at V ≈ 25 read S ≈ 60 from a tint of 6
levels (sensor noise, compression, the field's colour reflected), and their hue is noise."""

BALL_CHROMA_NOISE = 3.0
"""Grey levels added to a black ball's brightest chroma (95th percentile) for its bound: what
sensor noise and compression add to a grey pixel's channels between one frame and the next (one level
of rounding on each of the strongest and weakest, one of compression)."""

MIN_CHROMATIC_VALUE = 16.0
"""Darkest value (0-255) whose hue still means something: deep shadow on a coloured foosman."""

APART_BINS = 32
"""Saturation and value levels in bins of 8 when a colour is parted from the background
(:meth:`ColourModel.apart_from`): finer than lighting moves a surface, coarse enough to count fast."""
APART_KEEP = 0.85
"""Least share of a colour's own pixels a model parted from the background keeps (a foosman's
shaded side is what goes); below it the two are not told apart by brightness or saturation."""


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


def hex_to_bgr(color: str) -> tuple[int, int, int]:
    """``'#rrggbb'`` → (b, g, r) in 0–255, OpenCV's channel order; a ValueError otherwise."""
    c = color.strip()
    if len(c) != 7 or c[0] != "#":
        raise ValueError(f"colour must look like '#rrggbb', got {color!r}")
    r, g, b = (int(c[i : i + 2], 16) for i in (1, 3, 5))
    return b, g, r


def _chroma(hsv: np.ndarray) -> np.ndarray:
    """Chroma S·V/255 of HSV values (..., 3), rounded to whole grey levels: max − min of BGR."""
    hsv = np.asarray(hsv)
    return (hsv[..., 1].astype(np.int32) * hsv[..., 2].astype(np.int32) + 127) // 255


@dataclass(frozen=True)
class ColourModel:
    """A colour as an HSV box with a circular hue interval (OpenCV 8-bit units, METHOD §5).

    The one colour model of the house: team colours and the ball use it.
    ``hue_centre`` ∈ [0, 180) and ``hue_halfwidth`` describe the hue interval
    ``hue_centre ± hue_halfwidth`` (wrapping at 180); a hue belongs to it when its circular
    distance to the centre (:func:`hue_difference`) is at most the half-width.
    ``hue_halfwidth >= 90`` means any hue (achromatic colours: white, grey, black).
    ``sat_range``/``val_range`` are inclusive ``(lo, hi)`` in [0, 255]. ``chroma_max`` bounds
    the chroma ``S·V/255`` (the grey levels between a pixel's strongest and weakest channel;
    255: no bound): a black ball's one test of colour, where its saturation and hue are noise.
    """

    hue_centre: float
    hue_halfwidth: float
    sat_range: tuple[float, float]
    val_range: tuple[float, float]
    chroma_max: float = 255.0

    # -- construction --------------------------------------------------------------
    @classmethod
    def from_pixels(
        cls,
        pixels: np.ndarray,
        *,
        space: str = "bgr",
        hue_margin: float = 4.0,
        hue_scale: float = 1.5,
        min_hue_halfwidth: float = 7.0,
        max_hue_halfwidth: float = 20.0,
        val_slack: float = 0.8,
    ) -> ColourModel:
        """Learn a team colour from example pixels with robust statistics.

        Parameters
        ----------
        pixels : (N, 3) uint8 (or (..., 3)), BGR by default, HSV if ``space="hsv"``.
        hue_margin, hue_scale : the hue half-width is ``hue_scale × P90(|h − centre|) +
            hue_margin``, clipped to ``[min_hue_halfwidth, max_hue_halfwidth]`` so that a
            few outlying pixels cannot widen the model to a neighbouring colour.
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
        centre = circular_mean_hue(h, weights=s)
        dev = np.abs(hue_difference(h, centre))
        half = hue_scale * float(np.percentile(dev, 90)) + hue_margin
        half = float(np.clip(half, min_hue_halfwidth, max_hue_halfwidth))
        s_lo = max(ACHROMATIC_SAT * 0.6, 0.6 * float(np.percentile(s, 5)))
        return cls(centre, half, (s_lo, 255.0), (max(v_lo, MIN_CHROMATIC_VALUE), v_hi))

    @classmethod
    def from_ball_pixels(cls, pixels_bgr: np.ndarray) -> ColourModel:
        """Learn the ball's colour from its pixels (N, 3) (or (..., 3)) uint8 BGR, robustly.

        Percentiles, not extremes, so a few edge or highlight pixels cannot widen it.
        Hue: saturation-weighted circular mean, half-width from the 95th percentile of the
        circular deviation (+ 4 units), clipped to [5, 16] so the model never reaches a
        neighbouring team colour. Value: down to 45 % of the 10th percentile for a chromatic
        ball (its shaded side keeps its hue); for an achromatic one (median saturation
        below :data:`BALL_ACHROMATIC_SAT`), where value is what separates it from grey
        rods, down to half its lit side's value (95th percentile): the shaded side of a
        ball under table lights gets at least half the light. A black ball (median chroma
        below :data:`BALL_ACHROMATIC_CHROMA`): any hue and saturation, from black up.
        """
        px = np.asarray(pixels_bgr, dtype=np.uint8).reshape(-1, 1, 3)
        if len(px) < 5:
            raise ValueError(f"need at least 5 ball pixels to learn a colour, got {len(px)}")
        hsv = cv2.cvtColor(px, cv2.COLOR_BGR2HSV).reshape(-1, 3).astype(float)
        h, s, v = hsv[:, 0], hsv[:, 1], hsv[:, 2]
        v10 = float(np.percentile(v, 10))
        v_hi = min(255.0, float(np.percentile(v, 95)) * 1.25 + 15.0)
        if float(np.median(s)) < BALL_ACHROMATIC_SAT:
            s_hi = float(np.clip(np.percentile(s, 95) * 1.4 + 15.0, 35.0, 110.0))
            v_lo = 0.5 * float(np.percentile(v, 95))
            return cls(0.0, 90.0, (0.0, s_hi), (v_lo, v_hi))
        chroma = s * v / 255.0
        if float(np.median(chroma)) < BALL_ACHROMATIC_CHROMA:
            # A black ball: saturated only as dark pixels are (their hue is noise), and
            # its shaded side as dark as black gets. Told from the field by its darkness,
            # and from a coloured thing in deep shadow (a foosman's body under its rod,
            # as dark, whose hue is as noisy) by its chroma: a black surface stays grey.
            c_hi = float(np.percentile(chroma, 95)) * 1.25 + BALL_CHROMA_NOISE
            return cls(0.0, 90.0, (0.0, 255.0), (0.0, v_hi), min(c_hi, 255.0))
        centre = circular_mean_hue(h, weights=s)
        dev = np.abs(hue_difference(h, centre))
        half = float(np.clip(np.percentile(dev, 95) + 4.0, 5.0, 16.0))
        s_lo = max(40.0, 0.5 * float(np.percentile(s, 10)))
        return cls(centre, half, (s_lo, 255.0), (max(25.0, 0.45 * v10), 255.0))

    @classmethod
    def from_hex(cls, color: str, *, hue_halfwidth: float = 10.0) -> ColourModel:
        """A model around a user-given sRGB colour ``'#rrggbb'``.

        Generous by design: saturation down to half the colour's, value down to a
        third of it (shadow), any brightness above.
        """
        b, g, r = hex_to_bgr(color)
        h, s, v = cv2.cvtColor(np.array([[[b, g, r]]], np.uint8), cv2.COLOR_BGR2HSV)[0, 0].astype(float)
        if s < ACHROMATIC_SAT:
            return cls(
                0.0,
                90.0,
                (0.0, max(s * 1.5 + 15.0, 40.0)),
                (max(0.0, v * 0.6 - 10), min(255.0, v * 1.4 + 20)),
            )
        return cls(
            float(h), hue_halfwidth, (max(ACHROMATIC_SAT * 0.6, 0.5 * s), 255.0), (max(20.0, v / 3.0), 255.0)
        )

    # -- use -----------------------------------------------------------------------
    @property
    def achromatic(self) -> bool:
        return self.hue_halfwidth >= HUE_PERIOD / 2

    @functools.cached_property
    def hue_intervals(self) -> tuple[tuple[int, int], ...]:
        """The accepted 8-bit hues as inclusive intervals inside [0, 179] (none, one or two).

        Taken from the definition itself (``|hue_difference(h, centre)| ≤ half-width``
        for every integer hue), so the image mask and :meth:`contains_hsv` agree on every
        hue, also where the interval wraps at 180.
        """
        hues = np.arange(int(HUE_PERIOD))
        if self.achromatic:
            return ((0, int(HUE_PERIOD) - 1),)
        ok = np.abs(hue_difference(hues, self.hue_centre)) <= self.hue_halfwidth
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            return ()
        breaks = np.flatnonzero(np.diff(idx) > 1)
        starts = np.concatenate([idx[:1], idx[breaks + 1]])
        ends = np.concatenate([idx[breaks], idx[-1:]])
        return tuple((int(a), int(b)) for a, b in zip(starts, ends, strict=True))

    @functools.cached_property
    def _in_range_bounds(self) -> tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]:
        """``cv2.inRange`` bounds (lo, hi) per hue interval: the HSV box in 8-bit integers."""
        (s_lo, s_hi), (v_lo, v_hi) = self.sat_range, self.val_range
        s0, s1 = max(math.ceil(s_lo), 0), min(math.floor(s_hi), 255)
        v0, v1 = max(math.ceil(v_lo), 0), min(math.floor(v_hi), 255)
        return tuple(((h0, s0, v0), (h1, s1, v1)) for h0, h1 in self.hue_intervals)

    def mask_hsv(self, hsv: np.ndarray) -> np.ndarray:
        """Mask (h, w) uint8 ∈ {0, 255} of an HSV image (h, w, 3) uint8."""
        out: np.ndarray | None = None
        for lo, hi in self._in_range_bounds:
            m = cv2.inRange(hsv, lo, hi)
            out = m if out is None else cv2.bitwise_or(out, m)
        if out is None:
            return np.zeros(hsv.shape[:2], np.uint8)
        return self._within_chroma(hsv, out)

    def _within_chroma(self, hsv: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """``mask`` where the chroma S·V/255 of ``hsv`` (same shape) is at most :attr:`chroma_max`."""
        if self.chroma_max >= 255.0:
            return mask
        ok = _chroma(hsv) <= self.chroma_max
        return np.where(ok.reshape(mask.shape), mask, np.uint8(0))

    @functools.cached_property
    def _in_range_arrays(self) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """:attr:`_in_range_bounds` as uint8 arrays (3,): OpenCV's binding converts a tuple
        bound to a Scalar at every call, which on a ball's window costs as much as the test."""
        return tuple((np.array(lo, np.uint8), np.array(hi, np.uint8)) for lo, hi in self._in_range_bounds)

    def mask(self, image_bgr: np.ndarray) -> np.ndarray:
        """Mask (h, w) uint8 ∈ {0, 255} of the pixels of this colour in a BGR image (h, w, 3)."""
        h, w = image_bgr.shape[:2]
        # Converted as one long row: OpenCV (5.1) converts rows shorter than 64 px to HSV
        # pixel by pixel, ~3x slower than its vectorised path (a ball ROI's window is ~50 px).
        # (A (3,) bound is never taken for an array of the row's size: the row is 1 × h·w.)
        row = np.ascontiguousarray(image_bgr).reshape(1, h * w, 3)
        hsv = cv2.cvtColor(row, cv2.COLOR_BGR2HSV)
        bounds = self._in_range_arrays
        if len(bounds) == 1:
            return self._within_chroma(hsv, cv2.inRange(hsv, bounds[0][0], bounds[0][1])).reshape(h, w)
        return self.mask_hsv(hsv).reshape(h, w)

    def contains_hsv(self, hsv: np.ndarray) -> np.ndarray:
        """Boolean membership of HSV values (..., 3) (float or uint8)."""
        hsv = np.asarray(hsv, dtype=float)
        ok = (hsv[..., 1] >= self.sat_range[0]) & (hsv[..., 1] <= self.sat_range[1])
        ok &= (hsv[..., 2] >= self.val_range[0]) & (hsv[..., 2] <= self.val_range[1])
        if self.chroma_max < 255.0:
            ok &= _chroma(hsv) <= self.chroma_max
        if not self.achromatic:
            ok &= np.abs(hue_difference(hsv[..., 0], self.hue_centre)) <= self.hue_halfwidth
        return ok

    def score_hsv(self, hsv: np.ndarray) -> np.ndarray:
        """Colour likeness in [0, 1] of HSV values (..., 3): 1 at the model's hue, 0 at its edge."""
        hsv = np.asarray(hsv, dtype=float)
        if self.achromatic:
            return np.clip(1.0 - hsv[..., 1] / max(self.sat_range[1], 1.0), 0.0, 1.0)
        d = np.abs(hue_difference(hsv[..., 0], self.hue_centre)) / self.hue_halfwidth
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
        gap = abs(float(hue_difference(self.hue_centre, other.hue_centre)))
        return gap / (self.hue_halfwidth + other.hue_halfwidth)

    def apart_from(
        self, own_hsv: np.ndarray, other_hsv: np.ndarray, max_other: float, keep: float = APART_KEEP
    ) -> ColourModel:
        """This model with its saturation and value box narrowed to leave out ``other_hsv``.

        A team can share its hue with the field (a blue team on a blue field, a green one on
        green): hue then cannot tell them apart, brightness or saturation can. Of the boxes
        ``[s_lo, s_hi] × [v_lo, v_hi]`` inside this one that cover at most ``max_other`` of
        the ``other_hsv`` pixels (N, 3) (the still background), the one that keeps the most
        of ``own_hsv`` (M, 3) (the colour's own pixels) is taken, if it keeps at least
        ``keep`` of those this model covers; otherwise (the two cannot be parted) this model
        is returned unchanged, as it is when it already covers at most ``max_other``.
        """
        own = np.asarray(own_hsv, float).reshape(-1, 3)
        other = np.asarray(other_hsv, float).reshape(-1, 3)
        own, other = own[self.contains_hsv(own)], other[self.contains_hsv(other)]
        if len(other) <= max_other or len(own) == 0:
            return self
        n = APART_BINS
        edges = np.linspace(0.0, 256.0, n + 1)

        def boxes(px: np.ndarray) -> np.ndarray:
            # counts of every box [si..sj] × [vi..vj] of bins, via 2-D cumulative sums
            hist = np.histogram2d(px[:, 1], px[:, 2], bins=(edges, edges))[0]
            c = np.zeros((n + 1, n + 1))
            c[1:, 1:] = hist.cumsum(0).cumsum(1)
            i = np.arange(n)
            si, sj, vi, vj = np.ix_(i, i + 1, i, i + 1)
            return c[sj, vj] - c[si, vj] - c[sj, vi] + c[si, vi]  # (s_lo, s_hi, v_lo, v_hi)

        kept, covered = boxes(own), boxes(other)
        ok = covered <= max_other
        if not ok.any():
            return self
        score = np.where(ok, kept, -1.0)
        si, sj, vi, vj = np.unravel_index(int(np.argmax(score)), score.shape)
        if kept[si, sj, vi, vj] < keep * len(own):
            return self
        s_rng = (max(self.sat_range[0], edges[si]), min(self.sat_range[1], edges[sj + 1] - 1.0))
        v_rng = (max(self.val_range[0], edges[vi]), min(self.val_range[1], edges[vj + 1] - 1.0))
        return ColourModel(self.hue_centre, self.hue_halfwidth, s_rng, v_rng, self.chroma_max)
