"""First identification of the team by motion (METHOD §5, "Foosmen, first time: motion").

During encoder calibration (METHOD §4, §7.1) every controlled rod slides wall to wall,
so all 11 controlled foosmen move while the opponents stand still. Against a per-pixel
median background of the sweep, the moving pixels are found; their colours are
clustered (k-means on HSV chroma), and the colour whose moving blobs number 11 in the
most frames is the team colour. Other moving things (a hand, a rolling ball) are
rejected because no cluster of *their* colour moves as 11 blobs. The team's
:class:`~foosworld.vision.colour.ColourModel` is then learned from the pixels of
those 11 blobs, and the blobs of one frame are handed on as candidates for
:func:`foosworld.vision.foosmen.identify_foosmen` (static team-coloured clutter never
enters them).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.errors import CalibrationError
from foosworld.interfaces import Frame
from foosworld.vision.blobs import (
    Blobs,
    clean_mask,
    detect_colour_blobs,
    filter_by_size,
    find_blobs,
    label_components,
)
from foosworld.vision.colour import ColourModel

STILL_TEAM_AREA_FACTOR = 2.0
"""Still background of the team's colour tolerated, in units of the moving men's own area: the
men resting at a wall long enough to show in the median background, team-coloured bumpers and
handles. The field or a wall takes far more (eleven men cover about 1 % of a field)."""

Ranked = tuple[tuple[float, float, int], int, np.ndarray]
"""A colour's rank: (fraction of frames with the team's count, −mean miss, −index), its index, counts."""

NO_MOTION = "no motion seen during identification: are the rods moving, is the camera seeing the table?"


@dataclass(frozen=True)
class MotionIdentification:
    """The team colour learned from a calibration sweep.

    Attributes
    ----------
    colour : the team's colour model.
    blobs : moving team-colour blobs of frame ``frame_index`` at full resolution; their
        ``uv_px`` (M, 2) are the candidates for :func:`identify_foosmen` (M ≥ 11 rarely).
    frame_index : index (into the given frames) of the frame ``blobs`` come from.
    counts : (F,) number of moving team-colour blobs per frame.
    moving_fraction : mean fraction of pixels that moved.
    alternatives : models to try, in turn, where ``colour``'s blobs do not give one table
        (the team colour parted from the still background, :meth:`ColourModel.apart_from`).
    """

    colour: ColourModel
    blobs: Blobs
    frame_index: int
    counts: np.ndarray
    moving_fraction: float
    alternatives: tuple[ColourModel, ...] = ()


def _as_image(f: Frame | np.ndarray) -> np.ndarray:
    return f.image if isinstance(f, Frame) else np.asarray(f)


def median_background(images: Sequence[np.ndarray], max_frames: int = 25) -> np.ndarray:
    """Per-pixel median (h, w, 3) uint8 of up to ``max_frames`` evenly chosen images."""
    sel = np.linspace(0, len(images) - 1, min(len(images), max_frames)).round().astype(int)
    stack = np.stack([images[i] for i in np.unique(sel)])
    n = len(stack)
    if n % 2:
        return _kth_smallest_u8(stack, (n // 2,))[0]
    # as np.median, then truncated to uint8: the mean of the two middle values, rounded down
    low, high = _kth_smallest_u8(stack, (n // 2 - 1, n // 2))
    return ((low.astype(np.uint16) + high) // 2).astype(np.uint8)


@functools.cache
def _sorting_network(n: int) -> tuple[tuple[int, int], ...]:
    """Batcher's odd–even merge sort of n values: compare-exchanges (i, j), i < j, in order.

    After them, value i is the i-th smallest whatever the input (tested by the 0-1 principle).
    """
    pairs = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return tuple(pairs)


@functools.cache
def _selection_network(n: int, ranks: tuple[int, ...]) -> tuple[tuple[int, int, bool, bool], ...]:
    """The part of :func:`_sorting_network` that the values of the given ranks depend on:
    (i, j, keep the minimum at i, keep the maximum at j), in order."""
    need = set(ranks)
    out = []
    for i, j in reversed(_sorting_network(n)):
        lo, hi = i in need, j in need
        if lo or hi:
            out.append((i, j, lo, hi))
            need |= {i, j}
    return tuple(reversed(out))


def _kth_smallest_u8(stack: np.ndarray, ranks: tuple[int, ...], rows: int = 45) -> list[np.ndarray]:
    """Per-pixel k-th smallest (0-based) of a uint8 stack (n, h, ...) for each k of ``ranks``
    → one (h, ...) uint8 array each.

    A selection network of per-pixel minima and maxima (:func:`_selection_network`), run on
    bands of ``rows`` rows so that the band of every image stays in the cache: some 5× faster
    than counting bit by bit, which is in turn 4× faster than sorting along the stack. The
    stack is overwritten.
    """
    n, h = stack.shape[:2]
    ops = _selection_network(n, ranks)
    out = [np.empty_like(stack[0]) for _ in ranks]
    spare = np.empty_like(stack[0, :rows])
    for r0 in range(0, h, rows):
        band = [stack[i, r0 : r0 + rows] for i in range(n)]
        tmp = spare[: len(band[0])]
        for i, j, lo, hi in ops:
            a, b = band[i], band[j]
            if lo and hi:
                cv2.min(a, b, dst=tmp)
                cv2.max(a, b, dst=b)
                band[i], tmp = tmp, a
            elif lo:
                cv2.min(a, b, dst=a)
            else:
                cv2.max(a, b, dst=b)
        for o, k in zip(out, ranks, strict=True):
            o[r0 : r0 + rows] = band[k]
    return out


def channel_max(image: np.ndarray) -> np.ndarray:
    """Largest channel (h, w) of an image (h, w, c): ``image.max(axis=2)``, ~20× faster."""
    if image.ndim == 2:
        return image
    out = image[..., 0]
    for c in range(1, image.shape[2]):
        out = cv2.max(out, image[..., c])
    return np.asarray(out)


def moving_mask(
    image: np.ndarray, background: np.ndarray, threshold: int = 30, open_px: int = 3
) -> np.ndarray:
    """Pixels (h, w) uint8 ∈ {0, 255} differing from the background by more than ``threshold``."""
    diff = channel_max(cv2.absdiff(image, background))
    # cv2.threshold: 255 where diff > threshold (for uint8 it compares with ⌊threshold⌋, the same)
    return clean_mask(cv2.threshold(diff, threshold, 255, cv2.THRESH_BINARY)[1], open_px, 0)


def identify_team_by_motion(
    frames: Sequence[Frame | np.ndarray],
    *,
    expected_count: int = 11,
    work_width_px: int = 540,
    diff_threshold: int = 30,
    min_moving_fraction: float = 2e-4,
    max_clusters: int = 6,
    seed: int = 0,
    need_candidates: bool = True,
    max_background_fraction: float = 0.5,
    layout_test: Callable[[ColourModel], bool] | None = None,
) -> MotionIdentification:
    """Learn the team colour from frames of the encoder-calibration sweep (METHOD §5).

    Parameters
    ----------
    frames : F ≥ 3 full frames (BGR, same size), spanning the sweep.
    expected_count : number of controlled foosmen (``layout.n_controlled_men``).
    work_width_px : images are reduced to this width for background and clustering.
    diff_threshold : colour difference (0–255) that counts as motion.
    seed : seeds OpenCV's k-means, so the same frames give the same model.
    need_candidates : look for the candidates (full-resolution blobs of one frame) and raise
        when no frame shows all the team's blobs whole; with False only the colour is
        learned (empty ``blobs``, ``frame_index`` −1).
    max_background_fraction : a colour covering more of the still background than this is
        the field or the room, not a team: eleven foosmen never fill half the picture. Each
        foosman that moves uncovers a patch of it, so it moves as eleven blobs too.
    layout_test : e.g. "its blobs in a still frame hold the layout". The colour that moved
        as ``expected_count`` blobs must pass it; when it fails, or no colour moved so, the
        colours that moved are tried in turn, and the first that passes is returned (with
        empty ``blobs``); when none passes, the motion's colour stands.

    Where nothing moved or no colour moved as the team at ``work_width_px``, the search runs
    again at twice the width, up to the full resolution: a foosman a few pixels across in the
    working copy (a small table far off, a wide lens) is erased by the motion mask's opening.

    Raises
    ------
    CalibrationError
        when nothing moved, or no colour moved as ``expected_count`` blobs, at any width.
    """
    full = [_as_image(f) for f in frames]
    if len(full) < 3:
        raise CalibrationError(f"motion identification needs at least 3 frames of the sweep, got {len(full)}")
    at = functools.partial(
        _identify_at,
        full,
        expected_count=expected_count,
        diff_threshold=diff_threshold,
        min_moving_fraction=min_moving_fraction,
        max_clusters=max_clusters,
        seed=seed,
        need_candidates=need_candidates,
        max_background_fraction=max_background_fraction,
        layout_test=layout_test,
    )
    W = full[0].shape[1]
    width = min(W, work_width_px)
    while width < W:
        try:
            return at(work_width_px=width)
        except _NotFoundAtThisWidth:
            width = min(W, 2 * width)
    return at(work_width_px=width)


class _NotFoundAtThisWidth(CalibrationError):
    """Nothing moved, or no colour moved as the team, in the working copy: the men may be too
    small there (:func:`identify_team_by_motion` looks again at a higher resolution)."""


def _identify_at(
    full: list[np.ndarray],
    *,
    expected_count: int,
    work_width_px: int,
    diff_threshold: int,
    min_moving_fraction: float,
    max_clusters: int,
    seed: int,
    need_candidates: bool,
    max_background_fraction: float,
    layout_test: Callable[[ColourModel], bool] | None,
) -> MotionIdentification:
    """:func:`identify_team_by_motion` at one working width."""
    H, W = full[0].shape[:2]
    scale = min(1.0, work_width_px / W)
    size = (max(1, round(W * scale)), max(1, round(H * scale)))
    small = [cv2.resize(im, size, interpolation=cv2.INTER_AREA) if scale < 1 else im for im in full]
    bg = median_background(small)
    moving = [moving_mask(im, bg, diff_threshold) for im in small]
    fraction = float(np.mean([np.count_nonzero(m) / m.size for m in moving]))
    if fraction < min_moving_fraction:
        raise _NotFoundAtThisWidth(NO_MOTION)
    hsv = [cv2.cvtColor(im, cv2.COLOR_BGR2HSV) for im in small]
    bg_hsv = cv2.cvtColor(bg, cv2.COLOR_BGR2HSV)
    min_area = max(4.0, 12.0 * scale * scale)

    def search(masks: Sequence[np.ndarray]) -> tuple[list[ColourModel], list[Ranked], Ranked | None]:
        models, ranked = _rank_colours(
            hsv, masks, bg_hsv, min_area, expected_count, max_clusters, seed, max_background_fraction
        )
        return models, ranked, max(ranked, key=lambda r: r[0], default=None)

    models, ranked, top = search(moving)
    if top is None or top[0][0] == 0.0:
        # A hand or an arm reaching over the table moves the most; skin shares a red, orange
        # or yellow team's hue, so its pixels take the team's colour cluster and its pieces
        # add to the team's count. Try once more without the moving blobs far bigger than
        # a foosman's (not always: in a low view a rod's moving men can merge into one).
        arm_free = _without_arms(moving, min_area)
        again = search(arm_free)
        if again[2] is not None and again[2][0][0] > 0.0:
            moving = arm_free
            models, ranked, top = again
    best, best_i, best_counts = (None, -1, np.zeros(len(full), int)) if top is None else top
    if best is None or best[0] == 0.0:
        # No colour moved as the team's blobs (hands and arms moving too, men merging with
        # their shadows): test the colours that moved against the layout itself (METHOD §5).
        tested = 0
        for _key, mi, counts in sorted(ranked, key=lambda r: r[0], reverse=True):
            if layout_test is None:
                break
            tested += 1
            if layout_test(models[mi]):
                return MotionIdentification(models[mi], Blobs.empty(), -1, counts, fraction)
        found = "" if best is None else f" (closest: {sorted(set(best_counts.tolist()))} blobs per frame)"
        also = f"; none of the {tested} colours that moved holds the layout either" if tested else ""
        raise _NotFoundAtThisWidth(
            f"things moved during identification, but no colour moved as {expected_count} blobs"
            f"{found}{also}: is every controlled rod moving and every foosman in view?"
        )
    model = models[best_i]

    # Learn the final model from the team blobs' own pixels, then take the candidates of the
    # frame where the most of them moved, at full resolution.
    # Core pixels only: at a blob's edge the reduced image blends the foosman with what
    # is behind it, whose hue and low saturation would widen the model to the scenery.
    good = np.nonzero(best_counts == expected_count)[0]
    core = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    team_px = []
    for i in good:
        sel = cv2.erode(cv2.bitwise_and(model.mask_hsv(hsv[i]), moving[i]), core) > 0
        if not sel.any():
            sel = (model.mask_hsv(hsv[i]) > 0) & (moving[i] > 0)
        team_px.append(hsv[i][sel])
    own = np.concatenate(team_px)
    colour = ColourModel.from_pixels(own, space="hsv")
    # A team sharing the field's hue (blue on blue): the model's shadow slack takes in the
    # field, and the men merge with it. Still scenery of the team's colour beyond a few times
    # the men's own area is not theirs: the model parted from it by brightness or saturation,
    # where that keeps the men, is the one to try when this one does not give one table. Not
    # in its place: parted from a wooden wall of the team's hue, it leaves the grain as specks.
    parted = colour.apart_from(
        own, bg_hsv.reshape(-1, 3), max_other=STILL_TEAM_AREA_FACTOR * len(own) / max(len(team_px), 1)
    )
    others = () if parted == colour else (parted,)
    if layout_test is not None and not layout_test(colour):
        # Moving as eleven blobs is not enough: sleeves, hands and arms at the handles move
        # the most and can break into eleven pieces in a frame. The team is the colour whose
        # blobs also hold the layout; try the others that moved, best first (METHOD §5).
        for _key, mi, counts in sorted(ranked, key=lambda r: r[0], reverse=True):
            if mi != best_i and layout_test(models[mi]):
                return MotionIdentification(models[mi], Blobs.empty(), -1, counts, fraction, others)
        # none holds it (a lens too strong for a straight-line test, a man hidden): keep it
    if not need_candidates:
        return MotionIdentification(colour, Blobs.empty(), -1, best_counts, fraction, others)
    # Candidates: whole team-colour blobs of one frame (at full resolution) that overlap the
    # moving pixels; whole, because a blob cut by the motion mask has a biased centroid.
    ref, blobs = -1, Blobs.empty()
    best_uniformity = -1.0
    for i in good:
        cand = detect_colour_blobs(full[i], colour)
        if len(cand) == 0:
            continue
        uv_small = np.clip(np.round(cand.uv_px * scale).astype(int), 0, [size[0] - 1, size[1] - 1])
        mov = cv2.dilate(moving[i], cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
        cand = cand.subset(mov[uv_small[:, 1], uv_small[:, 0]] > 0)
        if len(cand) < expected_count:
            continue
        # Prefer the frame whose moving blobs are most alike in size (none half hidden).
        a = np.sort(cand.area_px)[-expected_count:]
        uniformity = float(a.min() / a.max())
        if uniformity > best_uniformity:
            ref, blobs, best_uniformity = int(i), cand, uniformity
    if ref < 0 and need_candidates:
        raise CalibrationError(
            f"the team colour moved as {expected_count} blobs, but no frame shows them whole; "
            "is something covering the foosmen?"
        )
    return MotionIdentification(colour, blobs, ref, best_counts, fraction, others)


def _rank_colours(
    hsv: Sequence[np.ndarray],
    moving: Sequence[np.ndarray],
    bg_hsv: np.ndarray,
    min_area: float,
    expected_count: int,
    max_clusters: int,
    seed: int,
    max_background_fraction: float,
) -> tuple[list[ColourModel], list[Ranked]]:
    """The colours of the moving pixels, and how often each moved as the team's blobs:
    (models, ranked), ``ranked`` holding (key, model index, blob counts per frame) with
    ``key`` = (fraction of frames with ``expected_count`` blobs, −mean miss, −index)."""
    # The moving pixels of every frame, once: their (u, v) (N, 2) and HSV values (N, 3), in
    # raster order; a colour's moving blobs are made of them alone.
    where = [_nonzero_uv(m) for m in moving]
    values = [h[uv[:, 1], uv[:, 0]] for h, uv in zip(hsv, where, strict=True)]
    # Colours of moving pixels, k-means on the chroma disc (+ value, so white ≠ black).
    px = np.concatenate(values)
    step = max(1, len(px) // 12000)
    px = px[::step].astype(np.float32)
    ang = px[:, 0] * (2 * np.pi / 180.0)
    sat = px[:, 1] / 255.0
    feat = np.column_stack([sat * np.cos(ang), sat * np.sin(ang), 0.5 * px[:, 2] / 255.0]).astype(np.float32)
    cv2.setRNGSeed(seed)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    models: list[ColourModel] = []
    for k in range(2, max_clusters + 1):
        if len(feat) < 4 * k:
            break
        _, labels, _ = cv2.kmeans(feat, k, None, crit, 1, cv2.KMEANS_PP_CENTERS)
        labels = labels.ravel()
        for c in range(k):
            sel = px[labels == c]
            if len(sel) < 20:
                continue
            m = ColourModel.from_pixels(sel.astype(np.uint8), space="hsv")
            if all(m.distance(o) > 0.25 or m.achromatic != o.achromatic for o in models):
                models.append(m)
    ranked: list[Ranked] = []
    for mi, model in enumerate(models):
        if np.count_nonzero(model.mask_hsv(bg_hsv)) > max_background_fraction * bg_hsv[..., 0].size:
            continue  # the field or the room: a moving man uncovers it as a blob of its own
        counts = np.array(
            [
                len(_moving_blobs(model, m.shape, uv, hv, min_area))
                for m, uv, hv in zip(moving, where, values, strict=True)
            ]
        )
        hit = float(np.mean(counts == expected_count))
        miss = float(np.mean(np.abs(counts - expected_count)))
        ranked.append(((hit, -miss, -mi), mi, counts))
    return models, ranked


ARM_AREA_FACTOR = 10.0
"""A moving blob this many times the median moving blob is an arm or a body, not a foosman."""


def _without_arms(moving: Sequence[np.ndarray], min_area_px: float) -> list[np.ndarray]:
    """The motion masks less the blobs far bigger than a foosman's.

    A moving foosman is a small blob (the man and the field he uncovered); a hand, an arm
    or a player leaning over the table moves as one blob tens of times bigger. Their colours
    (skin, sleeves) would enter the team's colour clusters and their pieces its counts. The
    reference is the median area of the blobs of at least ``min_area_px`` over all frames:
    the foosmen's, as there are eleven of them moving in every frame of the sweep.
    """
    stats = [label_components(m) for m in moving]
    areas = np.concatenate([st[2][1:, cv2.CC_STAT_AREA] for st in stats])
    areas = areas[areas >= min_area_px]
    if len(areas) == 0:
        return list(moving)
    limit = ARM_AREA_FACTOR * float(np.median(areas))
    out = []
    for m, (n, labels, st, _) in zip(moving, stats, strict=True):
        big = np.flatnonzero(st[1:, cv2.CC_STAT_AREA] > limit) + 1
        if len(big) == 0:
            out.append(m)
            continue
        keep = np.ones(n, bool)
        keep[big] = False
        out.append(np.where(keep[labels], m, 0).astype(np.uint8))
    return out


def _nonzero_uv(mask: np.ndarray) -> np.ndarray:
    """The (u, v) (N, 2) int of a mask's set pixels (h, w), in raster order."""
    uv = cv2.findNonZero(mask)  # several times faster than np.nonzero; None when there are none
    return np.zeros((0, 2), np.int32) if uv is None else uv.reshape(-1, 2)


def _moving_blobs(
    model: ColourModel, shape: tuple[int, ...], uv: np.ndarray, hsv_values: np.ndarray, min_area_px: float
) -> Blobs:
    """The blobs of ``model``'s colour among the moving pixels ``uv`` (N, 2) of a frame of
    ``shape`` (h, w), whose HSV values are ``hsv_values`` (N, 3): the colour's mask is tested
    on those pixels only (every other pixel is out of the motion mask anyway)."""
    mask = np.zeros(shape[:2], np.uint8)
    if len(uv):
        mask[uv[:, 1], uv[:, 0]] = model.mask_hsv(hsv_values.reshape(1, -1, 3)).ravel()
    return filter_by_size(find_blobs(mask, open_px=0, close_px=3, min_area_px=min_area_px))
