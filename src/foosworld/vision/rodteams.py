"""Both teams' colours and foosmen read along the 8 rod lines (METHOD §2 invariants 1, 2, 8).

Once the rods are found without colour (:mod:`foosworld.vision.rodlines`), every foosman
sits on one of 8 known lines, so the search is one-dimensional: the image is sampled in a
thin band along each rod line and a team colour is a colour whose runs along the rods
count 1-2-0-5-0-3-0-0 (or, for the other team, 0-0-3-0-5-0-2-1) from one end. Candidate
colours are the clusters of the band's pixels (k-means in CIE Lab); each band pixel
belongs to the nearest cluster, so a team colour close to the field colour (a green team
on a green field) is separated by the local contrast of the band, not by a global hue
window. Only the band between the side walls counts (the field: the longest run of the
field's colour on the lines midway between rods), so hands, clothes and team-coloured
handles beyond the walls are never foosmen. A run's extent *along* the rod is a
foosman's width, the same whether it hangs or lies flat and a fixed fraction of the
local rod spacing near or far: the size band is in rod spacings.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from itertools import combinations

import cv2
import numpy as np

from foosworld.vision.rodlines import RodLines, RodSearch

PATTERN_TOP_KEEPER = (1, 2, 0, 5, 0, 3, 0, 0)
"""Men per rod (rods ordered from one end) of the team whose keeper is on the first rod."""

BAND_HALF_SPACINGS = 0.15
"""Half-width of the band sampled about each rod line, in local rod spacings."""

MAN_WIDTH_SPACINGS = (0.06, 0.6)
"""A foosman's width along its rod, in rod spacings (2–5 cm shoulders at 12–20 cm spacing, blurred)."""


@dataclass(frozen=True)
class RodBands:
    """Pixels sampled along the rod lines.

    ``lab``: (8, n, m, 3) float32 CIE Lab (L 0–100) of ``m`` samples across each of
    ``n`` stations along each rod; ``uv_px``: (8, n, 2) the stations (undistorted
    full-res px, on the rod lines); ``spacing_px``: (8,) local rod spacing at each rod's
    middle; ``step_px``: (8,) each rod's distance between its stations.
    """

    lab: np.ndarray
    uv_px: np.ndarray
    spacing_px: np.ndarray
    step_px: np.ndarray


def _along(rods: RodLines, i: int) -> tuple[np.ndarray, np.ndarray]:
    ln = rods.lines_h[i]
    d = np.array([ln[1], -ln[0]])
    e = rods.extent_px[i]
    if (e[1] - e[0]) @ d < 0:
        d = -d
    return e[0], d


def rod_spacing_px(rods: RodLines) -> np.ndarray:
    """(8,) distance from each rod's middle to its neighbours' lines (mean of both sides)."""
    out = []
    for i in range(rods.n_rods):
        mid = rods.extent_px[i].mean(axis=0)
        ds = [
            abs(rods.lines_h[j][:2] @ mid + rods.lines_h[j][2])
            for j in (i - 1, i + 1)
            if 0 <= j < rods.n_rods
        ]
        out.append(float(np.mean(ds)))
    return np.array(out)


@dataclass(frozen=True)
class BandGrid:
    """Where :func:`sample_bands` samples: fixed for one still camera, so computed once.

    ``map_px``: (8·n, m, 2) float32 distorted pixel positions; ``uv_px``: (8, n, 2) the
    stations (undistorted); ``spacing_px``, ``step_px``: as in :class:`RodBands`.
    """

    map_px: np.ndarray
    uv_px: np.ndarray
    spacing_px: np.ndarray
    step_px: np.ndarray

    @cached_property
    def _row_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """``map_px``'s x and y as (1, 8·n·m) float32 rows: ``cv2.remap`` samples each pixel alike
        whatever the maps' shape, and runs about 3 × faster on one long row than on 8·n rows of m."""
        flat = self.map_px.reshape(1, -1, 2)
        return np.ascontiguousarray(flat[..., 0]), np.ascontiguousarray(flat[..., 1])

    def remap(self, image: np.ndarray) -> np.ndarray:
        """(1, 8·n·m, 3) ``image`` (H, W, 3) sampled at ``map_px`` (bilinear, edges replicated)."""
        map_x, map_y = self._row_maps
        return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def band_grid(
    rods: RodLines,
    distort: Callable[[np.ndarray], np.ndarray] | None,
    scale: float,
    offsets_spacings: np.ndarray | None = None,
) -> BandGrid:
    """The sampling positions of :func:`sample_bands`.

    Every rod gets the same number of stations (that of the longest rod at ``1 / scale``
    px apart) spread over its own visible extent, so a shorter rod's stations are closer:
    ``step_px`` is each rod's own station distance (its length over the stations' gaps),
    which turns a span in stations into pixels along that rod (a field's width, a man's).
    """
    offs = (
        np.linspace(-BAND_HALF_SPACINGS, BAND_HALF_SPACINGS, 5)
        if offsets_spacings is None
        else offsets_spacings
    )
    spacing = rod_spacing_px(rods)
    step = 1.0 / scale
    n = max(2, int(max(np.linalg.norm(e[1] - e[0]) for e in rods.extent_px) / step))
    n_r = rods.n_rods
    uv = np.zeros((n_r, n, 2))
    grid = np.zeros((n_r, n, len(offs), 2))
    steps = np.zeros(n_r)
    for i in range(n_r):
        e0, d = _along(rods, i)
        length = float(np.linalg.norm(rods.extent_px[i][1] - rods.extent_px[i][0]))
        pts = e0[None] + np.linspace(0.0, length, n)[:, None] * d[None]
        steps[i] = length / (n - 1)
        uv[i] = pts
        grid[i] = pts[:, None, :] + offs[None, :, None] * spacing[i] * rods.lines_h[i][None, None, :2]
    g = grid.reshape(-1, 2)
    if distort is not None:
        g = distort(g)
    return BandGrid(g.astype(np.float32).reshape(n_r * n, len(offs), 2), uv, spacing, steps)


def sample_grid(image: np.ndarray, grid: BandGrid) -> RodBands:
    """The band pixels of ``image`` at a precomputed :class:`BandGrid`, in Lab."""
    n_r, n = grid.uv_px.shape[:2]
    m = grid.map_px.shape[1]
    lab = cv2.cvtColor(grid.remap(image), cv2.COLOR_BGR2LAB).astype(np.float32).reshape(n_r, n, m, 3)
    lab[..., 0] *= 100.0 / 255.0
    lab[..., 1:] -= 128.0
    return RodBands(lab, grid.uv_px, grid.spacing_px, grid.step_px)


def sample_bands(
    image: np.ndarray,
    rods: RodLines,
    distort: Callable[[np.ndarray], np.ndarray] | None,
    scale: float,
    offsets_spacings: np.ndarray | None = None,
) -> RodBands:
    """Sample ``image`` (BGR, full resolution) along every rod line.

    Stations are ``1 / scale`` full-res px apart (the working resolution), ``m`` samples
    across the band at ``offsets_spacings`` (default: 5 over ±:data:`BAND_HALF_SPACINGS`);
    only the sampled pixels are converted to Lab, so this costs about a millisecond.
    """
    return sample_grid(image, band_grid(rods, distort, scale, offsets_spacings))


@dataclass(frozen=True)
class FieldSpan:
    """Where the playing field is along each rod: stations [lo, hi) of :class:`RodBands`.

    ``lo``/``hi``: (8,) station indices; ``walls_found``: side walls found (0–2; the
    rods' visible ends stand in for a missing one); ``wall_st``: (8, 2) where each found wall
    crosses each rod, in stations, not clipped to the rod's visible extent (NaN for a wall
    not found), or None.
    """

    lo: np.ndarray
    hi: np.ndarray
    walls_found: int
    wall_st: np.ndarray | None = None


def _kmeans(x: np.ndarray, k: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    cv2.setRNGSeed(seed)
    _, labels, centres = cv2.kmeans(x.astype(np.float32), k, None, crit, 2, cv2.KMEANS_PP_CENTERS)
    return centres, labels.ravel()


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    best, start, b0, b1 = 0, None, 0, 0
    for i, v in enumerate(np.append(mask, False)):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start > best:
                best, b0, b1 = i - start, start, i
            start = None
    return b0, b1


def _station(bands: RodBands, i: int, uv: np.ndarray) -> float:
    d = bands.uv_px[i, -1] - bands.uv_px[i, 0]
    t = (uv - bands.uv_px[i, 0]) @ d / float(d @ d)
    return float(t * (bands.uv_px.shape[1] - 1))


def field_span(bands: RodBands, search: RodSearch) -> FieldSpan:
    """The field along each rod: between the side walls (METHOD §2).

    The side walls are straight lines that cross the rod lines (the rods pass through
    them); a line seen over more than half of the rods and extended to all of them is
    a wall candidate; of those, the innermost on each side of the table's middle
    bound the field. The table's middle along each rod is the middle of the rod's
    visible length (rods stick out on both sides, handles on one).
    """
    rods = search.rods
    assert rods is not None
    n_st = bands.uv_px.shape[1]
    lo, hi = np.zeros(rods.n_rods, int), np.full(rods.n_rods, n_st)
    walls_found = 0
    wall_st = np.full((rods.n_rods, 2), np.nan)
    if search.other_lines_h is not None and search.other_ends_px is not None and len(search.other_lines_h):
        cross = np.full((len(search.other_lines_h), rods.n_rods), np.nan)
        for j, (ln, ends) in enumerate(zip(search.other_lines_h, search.other_ends_px, strict=True)):
            d = np.array([ln[1], -ln[0]])
            p0, p1 = sorted([float(ends[0] @ d), float(ends[1] @ d)])
            within = np.zeros(rods.n_rods, bool)
            for i in range(rods.n_rods):
                x = np.cross(ln, rods.lines_h[i])
                if abs(x[2]) < 1e-12:
                    continue
                x = x[:2] / x[2]
                tol = bands.spacing_px[i]
                within[i] = p0 - tol <= x @ d <= p1 + tol
                cross[j, i] = _station(bands, i, x)
            if within.sum() <= rods.n_rods // 2:
                cross[j] = np.nan
        # a wall runs the table's whole length; a field marking parallel to it (goal and
        # penalty areas) covers less than half of it
        full = np.sum(np.isfinite(cross), axis=1) >= rods.n_rods - 1
        mid = 0.5 * (n_st - 1)
        for side in (-1, 1):
            c = cross[full]
            # mean signed station offset from the middle, over the rods it crosses
            off = np.nanmean(c - mid, axis=1) if len(c) else np.zeros(0)
            ok = np.flatnonzero(np.sign(off) == side)
            if not len(ok):
                continue
            j = ok[np.argmin(np.abs(off[ok]))]
            row = c[j]
            fill = np.where(np.isfinite(row), row, mid + off[j])
            wall_st[:, 0 if side < 0 else 1] = fill
            if side < 0:
                lo = np.clip(np.round(fill), 0, n_st).astype(int)
            else:
                hi = np.clip(np.round(fill) + 1, 0, n_st).astype(int)
            walls_found += 1
    return FieldSpan(lo, hi, walls_found, wall_st)


WALL_MARGIN_SPACINGS = 0.5
"""How far beyond each side wall :func:`rods_between_walls` samples a rod, in rod spacings (the
walls' own width and the bumpers, so the walls are found again inside the samples)."""


def rods_between_walls(rods: RodLines, bands: RodBands, span: FieldSpan) -> RodLines | None:
    """The rods with each one's extent from one side wall to the other (METHOD §2), or None.

    Every rod crosses the whole field and passes through both side walls; what is *seen* of it
    (its line segments) stops where a player's hand or a man hides it, or runs on along an arm
    that continues its line. The field between the walls is the same for all 8 rods: sampled
    over it (and :data:`WALL_MARGIN_SPACINGS` beyond), every rod has its stations over its
    whole field and its local spacing at the field's middle. None where a wall was not found.
    """
    if span.walls_found < 2 or span.wall_st is None or not np.all(np.isfinite(span.wall_st)):
        return None
    n_st = bands.uv_px.shape[1]
    walls = np.zeros((rods.n_rods, 2, 2))
    for i in range(rods.n_rods):
        lo_st, hi_st = sorted(span.wall_st[i])
        if hi_st - lo_st < 1.0:
            return None
        per_st = (bands.uv_px[i, -1] - bands.uv_px[i, 0]) / (n_st - 1)
        walls[i] = [bands.uv_px[i, 0] + lo_st * per_st, bands.uv_px[i, 0] + hi_st * per_st]
    spacing = rod_spacing_px(replace(rods, extent_px=walls))  # at the field's middle
    d = walls[:, 1] - walls[:, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    grow = (WALL_MARGIN_SPACINGS * spacing)[:, None] * d
    return replace(rods, extent_px=np.stack([walls[:, 0] - grow, walls[:, 1] + grow], axis=1))


@dataclass(frozen=True)
class TeamColours:
    """The two teams as Lab cluster sets, found by the layout along the rods.

    ``top_keeper`` / ``bottom_keeper``: the Lab centres (k, 3) of the clusters making up
    the team whose keeper is on the first / last rod line; ``centres``: all cluster
    centres (K, 3); ``score``: how well the layout held (:func:`layout_score`, summed
    over both teams, per frame); ``background``: the field's and the rods' clusters;
    ``field``: the field's alone (its shades in light and shadow: the band's edges).
    """

    centres: np.ndarray
    labels: np.ndarray
    top_keeper: tuple[int, ...]
    bottom_keeper: tuple[int, ...]
    score: float
    background: tuple[int, ...] = ()
    field: tuple[int, ...] = ()


def nearest_cluster(lab: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Index of the nearest Lab centre (K, 3) for every pixel of ``lab`` (..., 3)."""
    x = lab.reshape(-1, 3).astype(np.float32)
    c = np.asarray(centres, np.float32)
    d = (c * c).sum(axis=1)[None, :] - 2.0 * (x @ c.T)  # |x − c|² up to |x|², the same for every c
    return np.argmin(d, axis=1).reshape(lab.shape[:-1])


LUT_BITS = 5
"""Bits per BGR channel of :func:`bgr_lut` (8 levels per bin: below a Lab unit of error)."""


def bgr_lut(fn: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """A per-colour table: ``fn`` (Lab (N, 3) → (N,)) at the centre of every BGR bin.

    Evaluated once for a still shot, a table makes any per-pixel colour rule (nearest
    cluster, distance from the teams) one lookup per pixel (:func:`lut_lookup`).
    """
    q = 1 << LUT_BITS
    step = 256 // q
    v = np.arange(q, dtype=np.uint8) * step + step // 2
    b, g, r = np.meshgrid(v, v, v, indexing="ij")
    return np.asarray(fn(bgr_to_lab(np.stack([b, g, r], axis=-1).reshape(-1, 3))))


def bgr_to_lab(bgr: np.ndarray) -> np.ndarray:
    """BGR colours (N, 3) uint8 → CIE Lab (N, 3) float32, L 0–100 (as the bands are)."""
    lab = cv2.cvtColor(np.ascontiguousarray(bgr, np.uint8).reshape(-1, 1, 3), cv2.COLOR_BGR2LAB)
    out = lab.reshape(-1, 3).astype(np.float32)
    out[:, 0] *= 100.0 / 255.0
    out[:, 1:] -= 128.0
    return out


def lut_lookup(lut: np.ndarray, bgr: np.ndarray) -> np.ndarray:
    """``lut`` (:func:`bgr_lut`) at every pixel of a BGR image (..., 3) uint8."""
    x = np.right_shift(bgr, 8 - LUT_BITS)
    idx = np.left_shift(x[..., 0], 2 * LUT_BITS, dtype=np.int32)
    idx |= np.left_shift(x[..., 1], LUT_BITS, dtype=np.int32)
    idx |= x[..., 2]
    return np.asarray(lut[idx])


def sample_labels(image: np.ndarray, grid: BandGrid, lut: np.ndarray) -> np.ndarray:
    """(8, n, m) cluster of every band pixel at ``grid``, by a :func:`bgr_lut` of the clusters."""
    n_r, n = grid.uv_px.shape[:2]
    return lut_lookup(lut, grid.remap(image)).reshape(n_r, n, grid.map_px.shape[1])


def _smoothed_runs(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rod, start, stop) of the runs of a (8, n) mask after a 3-station majority filter: a gap
    of a station (a highlight on a man's head) does not split a man, a lone station is no run."""
    n_r, n = m.shape
    mi = m.astype(np.int8)
    near = mi.copy()
    near[:, 1:] += mi[:, :-1]
    near[:, :-1] += mi[:, 1:]
    on = np.zeros((n_r, n + 2), bool)
    on[:, 1:-1] = near >= 2
    rod, starts = np.nonzero(on[:, 1:] & ~on[:, :-1])  # row-major: each start is followed by its stop
    stops = np.nonzero(~on[:, 1:] & on[:, :-1])[1]
    return rod, starts, stops


def _member_share(
    span: FieldSpan, labels: np.ndarray, members: tuple[int, ...], counts: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(8, n) share of each band column in the given clusters, and whether it is inside the field.

    ``counts``: :func:`cluster_counts` of ``labels``, when many members' sets are tried on them.
    """
    n_r, n, m_px = labels.shape
    st = np.arange(n)[None, :]
    inside = (st >= span.lo[:, None]) & (st < span.hi[:, None])
    if counts is not None:
        return counts[list(members)].sum(axis=0) / m_px, inside
    member = np.zeros(max(int(labels.max(initial=0)), *members) + 1, np.uint8)
    member[list(members)] = 1
    flags = np.take(member, labels)
    count = flags[..., 0].astype(np.int16)
    for j in range(1, m_px):  # a sum over the band's few columns: no reduction over a short axis
        count += flags[..., j]
    return count / m_px, inside


def cluster_counts(labels: np.ndarray, k: int) -> np.ndarray:
    """(k, 8, n) band pixels of each of ``k`` clusters per band column of ``labels`` (8, n, m)."""
    return np.stack([(labels == c).sum(axis=2) for c in range(k)])


def colour_runs(
    bands: RodBands | BandGrid,
    span: FieldSpan,
    labels: np.ndarray,
    members: tuple[int, ...],
    min_share: float = 0.4,
) -> list[list[tuple[float, float]]]:
    """Per rod, the runs (station, length) of band columns mostly in the given clusters.

    ``labels``: (8, n, m) nearest cluster of every band pixel. Only runs of a foosman's width
    (:data:`MAN_WIDTH_SPACINGS`) are kept.
    """
    return _runs(bands, span, labels, members, min_share, split_wide=False)


def men_runs(
    bands: RodBands | BandGrid,
    span: FieldSpan,
    labels: np.ndarray,
    members: tuple[int, ...],
    min_share: float = 0.4,
    counts: np.ndarray | None = None,
) -> list[list[tuple[float, float]]]:
    """:func:`colour_runs`, and the men inside runs too wide to be one man.

    A dark team's men cast shadows of their own colour's cluster on the field and the rod
    beside them (lit from above), so a man and his shadow make one run wider than a man can
    be. The shadow covers part of the band across the rod; the man covers most of it: inside
    such a run, the man is where the band is more his colour (the next share the band's
    samples give, up to all of them), as wide as a man. ``counts``: :func:`cluster_counts` of
    ``labels`` (the same runs, faster when many members' sets are tried).
    """
    return _runs(bands, span, labels, members, min_share, split_wide=True, counts=counts)


def _runs(
    bands: RodBands | BandGrid,
    span: FieldSpan,
    labels: np.ndarray,
    members: tuple[int, ...],
    min_share: float,
    split_wide: bool,
    counts: np.ndarray | None = None,
) -> list[list[tuple[float, float]]]:
    share, inside = _member_share(span, labels, members, counts)
    rod, starts, stops = _smoothed_runs((share >= min_share) & inside)
    length = stops - starts
    sp = bands.spacing_px / bands.step_px
    lo_len, hi_len = MAN_WIDTH_SPACINGS[0] * sp[rod], MAN_WIDTH_SPACINGS[1] * sp[rod]
    keep = (length >= lo_len) & (length <= hi_len)
    out: list[list[tuple[float, float]]] = [[] for _ in range(labels.shape[0])]
    for r, a, b in zip(rod[keep].tolist(), starts[keep].tolist(), stops[keep].tolist(), strict=True):
        out[r].append((0.5 * (a + b - 1), float(b - a)))
    if not split_wide:
        return out
    m_px = labels.shape[2]
    levels = np.array([k / m_px for k in range(1, m_px + 1) if k / m_px > min_share]) - 1e-9
    wide = np.flatnonzero(length > hi_len)
    if not len(wide) or not len(levels):
        return out
    # every wide run at every share level at once: one row each, zero beyond the run's end (the
    # majority filter sees nothing there, as beyond the run in the whole rod's row)
    n_l = len(levels)
    sub = np.zeros((len(wide), n_l, int(length[wide].max())), bool)
    spans = zip(rod[wide].tolist(), starts[wide].tolist(), stops[wide].tolist(), strict=True)
    for wi, (r, a, b) in enumerate(spans):
        sub[wi, :, : b - a] = share[r, a:b][None, :] >= levels[:, None]
    row, s0, s1 = _smoothed_runs(sub.reshape(len(wide) * n_l, -1))
    wi_of, level_of = row // n_l, row % n_l
    w = s1 - s0
    ok = (w >= lo_len[wide][wi_of]) & (w <= hi_len[wide][wi_of])
    for wi in np.unique(wi_of[ok]).tolist():
        at = ok & (wi_of == wi)
        at &= level_of == level_of[at].min()  # the first level that yields runs of a man's width
        r, a = int(rod[wide[wi]]), int(starts[wide[wi]])
        core = zip((s0[at] + a).tolist(), (s1[at] + a).tolist(), strict=True)
        out[r] = sorted(out[r] + [(0.5 * (x + y - 1), float(y - x)) for x, y in core])
    return out


BACKGROUND_SHARE = 0.15
"""A cluster holding this share of the band's edge (or axis) pixels is field (or rod steel)."""


def find_team_colours(
    frames: list[tuple[RodBands, FieldSpan]], k: int = 10, prior: TeamColours | None = None
) -> TeamColours:
    """Candidate colours tested against the 1-2-3-5-5-3-2-1 layout on the rods (METHOD §2).

    ``frames``: the bands and field spans of a few frames of one stable shot. The
    clusters of the in-field band pixels (and unions of two or three, for a team in light
    and shade) are candidates. The field (several shades under uneven light) and the
    rods' steel are the clusters that fill the band's edges and its axis; they are not
    candidates. Each candidate is scored, summed over the frames, by the rods whose runs
    hold the pattern of the team with its keeper on the first rod, and of the other.
    ``prior``: the teams found in an earlier shot of the same video; kept when they hold
    the layout here at least as well (the same teams play on).
    """
    rng = np.random.default_rng(0)
    sel = []
    for bands, span in frames:
        pix = np.vstack(
            [bands.lab[i, span.lo[i] : span.hi[i]].reshape(-1, 3) for i in range(bands.lab.shape[0])]
        )
        if len(pix) > 8000:
            pix = pix[rng.choice(len(pix), 8000, replace=False)]
        sel.append(pix)
    centres, _ = _kmeans(np.vstack(sel), k)
    labels_all = [nearest_cluster(b.lab, centres) for b, _ in frames]
    edge = np.zeros(k)
    axis = np.zeros(k)
    for labels, (_, span) in zip(labels_all, frames, strict=True):
        near = np.concatenate([labels[i, span.lo[i] : span.hi[i]] for i in range(labels.shape[0])], axis=0)
        m = near.shape[1]
        edge += np.bincount(near[:, [0, -1]].ravel(), minlength=k)
        axis += np.bincount(near[:, m // 2], minlength=k)
    field = {int(np.argmax(edge))} | set(np.flatnonzero(edge / edge.sum() >= BACKGROUND_SHARE).tolist())
    background = field | {int(np.argmax(axis))}
    fg = [c for c in range(k) if c not in background]
    cands: list[tuple[int, ...]] = [(c,) for c in fg]
    cands += list(combinations(fg, 2)) + list(combinations(fg, 3))
    pat_top = np.array(PATTERN_TOP_KEEPER)
    pat_bot = pat_top[::-1]
    scores_top, scores_bot = np.zeros(len(cands)), np.zeros(len(cands))
    for labels, (bands, span) in zip(labels_all, frames, strict=True):
        counts = cluster_counts(labels, k)
        for ci, cand in enumerate(cands):
            runs = men_runs(bands, span, labels, cand, counts=counts)
            scores_top[ci] += layout_score(runs, pat_top, bands, span)
            scores_bot[ci] += layout_score(runs, pat_bot, bands, span)
    best = (-1.0, 0, 0)
    for a in range(len(cands)):
        for b in range(len(cands)):
            if set(cands[a]) & set(cands[b]):
                continue
            sc = float(scores_top[a] + scores_bot[b])
            if sc > best[0]:
                best = (sc, a, b)
    found = TeamColours(
        centres,
        labels_all[0],
        cands[best[1]],
        cands[best[2]],
        best[0] / len(frames),
        tuple(sorted(background)),
        tuple(sorted(field)),
    )
    if prior is not None:
        pattern = np.array(PATTERN_TOP_KEEPER)
        sc = 0.0
        lab0 = None
        for bands, span in frames:
            labels = nearest_cluster(bands.lab, prior.centres)
            lab0 = labels if lab0 is None else lab0
            sc += layout_score(men_runs(bands, span, labels, prior.top_keeper), pattern, bands, span)
            sc += layout_score(men_runs(bands, span, labels, prior.bottom_keeper), pattern[::-1], bands, span)
        if sc / len(frames) >= found.score and lab0 is not None:
            return replace(prior, labels=lab0, score=sc / len(frames))
    return found


MIN_MEN_GAP_SPACINGS = 0.3
"""Two men of one rod are farther apart than this, in local rod spacings in the image (on the table
the 5-man rod's men, the closest, are about 0.8 rod spacings apart: 5 men across a field about 4.5
wide; a view along the rods foreshortens that, one from a goal end the spacing across them)."""

KEEPER_REACH = 0.3
"""Half the keeper's reach, over the field width (goal ≈ a third of it, plus his width)."""

WALL_ZONE_SPACINGS = 0.4
"""Runs this close (in rod spacings) to a side wall may be bumpers, not men."""


def men_on_rod(
    runs: list[tuple[float, float]], n_men: int, lo: int, hi: int, spacing_st: float
) -> list[tuple[float, float]] | None:
    """The ``n_men`` runs of one rod that are its men, or None (METHOD §5, eq. 1).

    Men are equally spaced along the rod: for 3 or more the subset whose gaps differ least
    (a projective image of equal spacing stays close to it across one rod), within 25 %
    of their mean; the spacing of men is more than a man's width and less than the
    field's width over (n − 1). Runs in the wall zones (bumpers) are used only when
    needed to make up the count.
    """
    if n_men == 0:
        inner = [
            r
            for r in runs
            if lo + WALL_ZONE_SPACINGS * spacing_st <= r[0] <= hi - WALL_ZONE_SPACINGS * spacing_st
        ]
        return [] if not inner else None
    if len(runs) < n_men:
        return None
    if n_men == 1:
        # the keeper's stroke is centred between its stoppers (invariant 6) and shorter
        # than half the field: his run is the widest in the field's middle
        mid, half = 0.5 * (lo + hi), KEEPER_REACH * (hi - lo)
        pool = [r for r in runs if abs(r[0] - mid) <= half]
        return [max(pool, key=lambda r: r[1])] if pool else None
    cands = _men_candidates(runs, n_men, lo, hi, spacing_st)
    if cands is None:
        return None
    kept, sub, err = cands
    k = int(np.argmin(err))  # the first of equal errors, as a scan in order would keep
    return [kept[j] for j in sub[k]]


def _men_candidates(
    runs: list[tuple[float, float]], n_men: int, lo: int, hi: int, spacing_st: float
) -> tuple[list[tuple[float, float]], np.ndarray, np.ndarray] | None:
    """:func:`men_on_rod`'s candidates for n ≥ 2 men: the runs tried, the subsets (S, n) that pass
    its tests and their spacing errors (S,), or None."""
    width = hi - lo
    if len(runs) > n_men + 4:  # the widest runs are the men; slivers are noise
        keep = sorted(range(len(runs)), key=lambda j: -runs[j][1])[: n_men + 4]
        runs = [runs[j] for j in sorted(keep)]
    if len(runs) < n_men:
        return None
    sub = _subsets(len(runs), n_men)  # (S, n_men) index sets, in order along the rod
    c = np.array([r[0] for r in runs])[sub]
    g = np.diff(c, axis=1)
    mean = g.mean(axis=1)
    ok = (g.min(axis=1) >= MIN_MEN_GAP_SPACINGS * spacing_st) & (mean <= width / max(n_men - 1, 1))
    err = np.ptp(g, axis=1) / mean if n_men >= 3 else np.zeros(len(sub))
    ok &= err <= 0.25
    if not ok.any():
        return None
    return runs, sub[ok], err[ok]


def stray_runs(
    runs: list[tuple[float, float]], men: list[tuple[float, float]], lo: int, hi: int, spacing_st: float
) -> int:
    """Runs of a rod's colour in the field, out of the wall zones, not part of one of its ``men``
    (:func:`men_on_rod`): what of the colour on the rod is not its men. A run nearer a man than
    the least gap between two men (:data:`MIN_MEN_GAP_SPACINGS`) is a part of him (split by a
    highlight, or his shadow)."""
    return int(_strays(runs, np.array([[m for m, _ in men]]), lo, hi, spacing_st)[0])


def _strays(
    runs: list[tuple[float, float]], men_c: np.ndarray, lo: int, hi: int, spacing_st: float
) -> np.ndarray:
    """:func:`stray_runs` for each of S sets of men's stations ``men_c`` (S, n) at once: (S,)."""
    zone = WALL_ZONE_SPACINGS * spacing_st
    c = np.array([r[0] for r in runs])
    c = c[(c >= lo + zone) & (c <= hi - zone)]
    if men_c.shape[1] == 0:
        return np.full(len(men_c), len(c))
    near = np.abs(c[None, :, None] - men_c[:, None, :]).min(axis=2) <= MIN_MEN_GAP_SPACINGS * spacing_st
    return np.sum(~near, axis=1)


def rod_men(
    runs: list[tuple[float, float]], n_men: int, lo: int, hi: int, spacing_st: float
) -> list[tuple[float, float]] | None:
    """The ``n_men`` men of one rod (:func:`men_on_rod`), where they are most of its colour's runs.

    A team's colour shows on its rods as its men (a man split by a highlight or his shadow is
    still one place); a colour that also makes more runs than the rod has men elsewhere in the
    field (the rods' steel, the field's lines, a player's sleeve along the rod) holds any
    count of equally spaced runs among them and is not a team's (invariant 2: a rod carries
    exactly its men). For n ≥ 2: of the subsets :func:`men_on_rod` accepts, the one that leaves
    the fewest of the colour's runs unexplained (:func:`stray_runs`), and at most n of them.
    """
    if n_men < 2:
        return men_on_rod(runs, n_men, lo, hi, spacing_st)
    men = _rod_men(tuple(runs), n_men, lo, hi, float(spacing_st))
    return None if men is None else list(men)


@lru_cache(maxsize=1 << 16)
def _rod_men(
    runs: tuple[tuple[float, float], ...], n_men: int, lo: int, hi: int, spacing_st: float
) -> tuple[tuple[float, float], ...] | None:
    """:func:`rod_men` for n ≥ 2, remembered: a resting rod shows the same runs frame after
    frame, and the team search tries many colours whose runs on a rod are the same."""
    cands = _men_candidates(list(runs), n_men, lo, hi, spacing_st)
    if cands is None:
        return None
    kept, sub, err = cands
    strays = _strays(list(runs), np.array([r[0] for r in kept])[sub], lo, hi, spacing_st)
    k = int(np.lexsort((err, strays))[0])  # the fewest strays, then the most equal spacing
    return tuple(kept[j] for j in sub[k]) if strays[k] <= n_men else None


_SUBSETS: dict[tuple[int, int], np.ndarray] = {}


def _subsets(n: int, k: int) -> np.ndarray:
    """All k-subsets of range(n) as an (S, k) index array, in lexicographic order (cached)."""
    if (n, k) not in _SUBSETS:
        _SUBSETS[n, k] = np.array(list(combinations(range(n), k)), int).reshape(-1, k)
    return _SUBSETS[n, k]


def layout_score(
    runs: list[list[tuple[float, float]]], pattern: np.ndarray, bands: RodBands, span: FieldSpan
) -> float:
    """How well the runs hold ``pattern`` (men per rod): 2 per own rod, 1 per clean other rod.

    A team's own rods weigh more: the other team's rods may show a few of its colour's
    runs (a rod sleeve, a shadow), while a man missing from an own rod is the stronger
    evidence against the colour.
    """
    ok = 0.0
    for i, n in enumerate(pattern):
        sp = bands.spacing_px[i] / bands.step_px[i]
        hit = rod_men(runs[i], int(n), int(span.lo[i]), int(span.hi[i]), sp) is not None
        ok += (2.0 if n else 1.0) * hit
    return ok
