"""The opponent's foosmen, seen from the camera along its rod lines (METHOD §2, invariants 1-3, 8).

Our world model (METHOD §6) knows where every rod lies in the image, the opponent's as
well as ours: rod i is the line X = i·d_r of the topology plane, and a hanging foosman's
blob centroid sits ``blob_z_dw`` below it. So finding the opponent's men is a
one-dimensional search: sample the image in a thin band along each opponent rod's line
(stations every few millimetres of table Y) and take the runs of the opponent's colour.
Nothing here reads a simulator: the men's Y come from pixels only.

The opponent's colour is not calibrated (its rods never move for us); it is learned from
one frame by the layout (invariant 8: one uniform colour per team, distinct from the
field; invariant 2: 3, 5, 2 and 1 men on its attack, midfield, defence and keeper rods):
each peak of the hue histogram of the band pixels is a candidate, and the opponent's colour
is the one whose runs along the four rods count those men, each run about a foosman wide.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.vision.colour import ColourModel, hue_difference
from foosworld.world import WorldModel

STATION_STEP_DW = 0.004  # along the rod: ~2.5 mm on a 64 cm table, 12 stations per foosman
BAND_OFFSETS_DW = (-0.008, 0.0, 0.008)  # across the rod (X), within a foosman's thickness
MIN_SHARE = 0.34  # a station is the colour's when this share of its band samples is
RUN_WIDTH_MEN = (0.4, 2.0)  # a man's run along the rod, in foosman widths (blur, a tilted man)
WALL_RUN_MEN = 0.2  # ... and at a side wall, where the wall hides part of him
GAP_STATIONS = 3  # a gap this short (between his legs, a highlight) does not split a man
MIN_SATURATION = 60  # a pixel with a hue (OpenCV 8-bit saturation)
PEAK_HALF_HUE = 10  # a candidate colour: hues within this of a peak of the rods' hue histogram


@dataclass(frozen=True)
class RodBand:
    """Where one opponent rod is sampled: table Y of the stations (n,), distorted pixels (n, m, 2)."""

    role: str
    x_dw: float
    y_dw: np.ndarray
    map_px: np.ndarray  # float32, for cv2.remap


def rod_bands(world: WorldModel, roles: Sequence[str] | None = None) -> list[RodBand]:
    """The sampling band of each opponent rod (all of them by default), from the world model."""
    r = world.ratios
    ys = np.arange(0.0, 1.0 + 1e-9, STATION_STEP_DW)  # wall to wall (a man at a wall shows half)
    out = []
    for rod in world.layout.opponent:
        if roles is not None and rod.role not in roles:
            continue
        x = rod.index * r.d_r
        pts = np.array([(x + dx, y, world.blob_z_dw) for y in ys for dx in BAND_OFFSETS_DW])
        uv = world.camera.project(pts).reshape(len(ys), len(BAND_OFFSETS_DW), 2)
        out.append(RodBand(rod.role, x, ys, uv.astype(np.float32)))
    return out


def _sample(image: np.ndarray, band: RodBand, roi_px: tuple[int, int, int, int]) -> np.ndarray:
    """BGR samples (n, m, 3) of ``band`` in ``image``, an ROI whose top-left is ``roi_px[:2]``."""
    m = band.map_px - np.array(roi_px[:2], np.float32)
    return cv2.remap(
        image, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0)
    )


def runs(flags: np.ndarray, max_gap: int = 0) -> list[tuple[int, int]]:
    """(start, stop) of every run of True in a 1-D bool array, in order; gaps ≤ ``max_gap`` closed."""
    f = np.concatenate([[False], flags.astype(bool), [False]])
    d = np.diff(f.astype(np.int8))
    out: list[tuple[int, int]] = []
    for a, b in zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True):
        if out and a - out[-1][1] <= max_gap:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def men_from_flags(flags: np.ndarray, band: RodBand, man_width_dw: float) -> list[float]:
    """Y (d_w) of the centre of every run of flagged stations about one foosman wide."""
    lo, hi = (k * man_width_dw / STATION_STEP_DW for k in RUN_WIDTH_MEN)
    lo_wall = WALL_RUN_MEN * man_width_dw / STATION_STEP_DW
    n = len(flags)
    out = []
    for a, b in runs(flags, GAP_STATIONS):
        # a man against a side wall is partly hidden by it in perspective: a shorter run
        at_wall = a <= GAP_STATIONS or b >= n - GAP_STATIONS
        if (lo_wall if at_wall else lo) <= b - a <= hi:  # longer: not a man (men are ≥ 3 widths apart)
            out.append(float(0.5 * (band.y_dw[a] + band.y_dw[b - 1])))
    return out


@dataclass(frozen=True)
class OpponentMen:
    """The opponent's men seen in one frame: Y (d_w, table frame) per rod role, and the frame's time."""

    y_dw: dict[str, tuple[float, ...]]
    timestamp_s: float


@dataclass
class OpponentView:
    """Measures the opponent's men's Y along its rods, in the colour learned by :meth:`learn`."""

    world: WorldModel
    colour: ColourModel
    man_width_dw: float

    @classmethod
    def learn(cls, image: np.ndarray, world: WorldModel, exclude: Sequence[ColourModel] = ()) -> OpponentView:
        """Learn the opponent's colour from a full frame by its layout along the rods (module doc).

        ``exclude``: colours already known (our team's) that cannot be the opponent's.
        Raises ValueError saying what was seen when no colour holds the layout on at least
        three of the four rods.
        """
        man_w = 2.0 * world.ball_radius_dw  # invariant 8: a foosman is about as wide as the ball
        bands = rod_bands(world)
        full = (0, 0, image.shape[1], image.shape[0])
        samples = [_sample(image, b, full) for b in bands]
        hsv = [cv2.cvtColor(s, cv2.COLOR_BGR2HSV) for s in samples]
        allh = np.concatenate([h.reshape(-1, 3) for h in hsv])
        sat = allh[:, 1] >= MIN_SATURATION
        hist = np.bincount(allh[sat, 0], minlength=180).astype(float)
        # hues seen on the rods (circularly smoothed); each peak is a candidate team colour
        smooth = np.convolve(np.concatenate([hist[-5:], hist, hist[:5]]), np.ones(5) / 5, "same")[5:-5]
        floor = 0.005 * sat.sum()
        peaks = [
            h
            for h in range(180)
            if smooth[h] >= smooth[h - 1] and smooth[h] > smooth[(h + 1) % 180] and smooth[h] >= floor
        ]
        n_men = {rod.role: rod.n_men for rod in world.layout.opponent}
        best = (0, -1)
        for h in sorted(peaks, key=lambda h: -smooth[h]):
            score = 0
            for band, hb in zip(bands, hsv, strict=True):
                on = (np.abs(hue_difference(hb[..., 0], h)) <= PEAK_HALF_HUE) & (hb[..., 1] >= MIN_SATURATION)
                score += len(men_from_flags(on.mean(axis=1) >= MIN_SHARE, band, man_w)) == n_men[band.role]
            best = max(best, (score, h))
            if score < 3:
                continue
            pix = []
            for hb, smp in zip(hsv, samples, strict=True):
                on = (np.abs(hue_difference(hb[..., 0], h)) <= PEAK_HALF_HUE) & (hb[..., 1] >= MIN_SATURATION)
                pix.append(smp[on])
            colour = ColourModel.from_pixels(np.concatenate(pix))
            if any(colour.distance(c) < 0.5 for c in exclude):
                continue  # our own team (seen on the opponent's rods in perspective)
            # the HSV model learned from those pixels must find the men by itself
            view = cls(world, colour, man_w)
            men = view.measure(image, full, [b.role for b in bands], 0.0)
            if sum(len(men.y_dw[role]) == n for role, n in n_men.items()) >= 3:
                return view
        raise ValueError(
            f"no colour along the opponent's rods holds its layout (best: {best[0]} of 4 rods "
            "with 3, 5, 2 and 1 runs a foosman wide); is the opponent's team on the table?"
        )

    def roi_px(self, roles: Sequence[str], image_size_px: tuple[int, int]) -> tuple[int, int, int, int]:
        """The image rectangle (x0, y0, w, h) holding the bands of ``roles``' rods."""
        pts = np.vstack([b.map_px.reshape(-1, 2) for b in self._bands(roles)])
        w, h = image_size_px
        x0, y0 = (max(0, int(np.floor(v)) - 2) for v in pts.min(axis=0))
        x1 = min(w, int(np.ceil(pts[:, 0].max())) + 3)
        y1 = min(h, int(np.ceil(pts[:, 1].max())) + 3)
        return x0, y0, max(1, x1 - x0), max(1, y1 - y0)

    def _bands(self, roles: Sequence[str]) -> list[RodBand]:
        cache = self.__dict__.setdefault("_band_cache", {})
        key = (id(self.world.camera), tuple(roles))
        if key not in cache:
            cache[key] = rod_bands(self.world, roles)
        return cache[key]

    def with_world(self, world: WorldModel) -> OpponentView:
        """The same colour on a new world model (the camera moved)."""
        return OpponentView(world, self.colour, self.man_width_dw)

    def measure(
        self, image: np.ndarray, roi_px: tuple[int, int, int, int], roles: Sequence[str], timestamp_s: float
    ) -> OpponentMen:
        """The Y of the opponent's men on ``roles``' rods seen in ``image`` (an ROI at ``roi_px``)."""
        out: dict[str, tuple[float, ...]] = {}
        for band in self._bands(roles):
            s = _sample(image, band, roi_px)
            mask = self.colour.mask(s.reshape(-1, 1, 3)).reshape(s.shape[:2]) > 0
            out[band.role] = tuple(men_from_flags(mask.mean(axis=1) >= MIN_SHARE, band, self.man_width_dw))
        return OpponentMen(out, timestamp_s)
