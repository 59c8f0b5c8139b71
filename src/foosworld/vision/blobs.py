"""Candidate blobs from a colour mask (METHOD §5: "dilate/erode, take blobs as candidates").

A blob is a connected region of a cleaned binary mask, described by its sub-pixel
centroid (image pixels, OpenCV convention: pixel centres at integer coordinates),
area, bounding box and mean HSV colour. Nothing here decides *which* blob is a
foosman; that is the invariants' job (:mod:`foosworld.vision.foosmen`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Blobs:
    """A set of N blobs, as arrays.

    Attributes
    ----------
    uv_px : (N, 2) float centroids (u, v) in pixels of the full image.
    area_px : (N,) float pixel counts.
    bbox_px : (N, 4) int (x0, y0, w, h).
    mean_hsv : (N, 3) float mean OpenCV HSV (hue averaged circularly); NaN without an image.
    """

    uv_px: np.ndarray
    area_px: np.ndarray
    bbox_px: np.ndarray
    mean_hsv: np.ndarray

    def __len__(self) -> int:
        return len(self.uv_px)

    def subset(self, keep: np.ndarray) -> Blobs:
        """The blobs selected by a boolean mask or index array."""
        return Blobs(self.uv_px[keep], self.area_px[keep], self.bbox_px[keep], self.mean_hsv[keep])

    @staticmethod
    def empty() -> Blobs:
        return Blobs(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 4), int), np.zeros((0, 3)))


def clean_mask(mask: np.ndarray, open_px: int = 3, close_px: int = 5) -> np.ndarray:
    """Morphological open (drop specks) then close (fill holes) with elliptic kernels.

    ``open_px``/``close_px`` are kernel diameters in pixels; 0 or 1 skips the step.
    """
    out = mask
    if open_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (open_px, open_px))
        out = cv2.morphologyEx(out, cv2.MORPH_OPEN, k)
    if close_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_px, close_px))
        out = cv2.morphologyEx(out, cv2.MORPH_CLOSE, k)
    return out


def label_components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """``cv2.connectedComponentsWithStats(mask, connectivity=8)`` of a (h, w) uint8 mask:
    (n, labels (h, w), stats (n, 5), centroids (n, 2)), the same numbers.

    The labels are uint16 whenever fewer than 65535 components are possible (fewer pixels
    set, or fewer 2×2 blocks: 8-connected components never share one): OpenCV labels
    uint16 in one pass, where int32 labels take its multi-threaded labelling, whose
    stripes and merging cost about three times the CPU on small masks (same labels).
    """
    h, w = mask.shape[:2]
    small = ((h + 1) // 2) * ((w + 1) // 2) < 65535 or cv2.countNonZero(mask) < 65535
    ltype = cv2.CV_16U if small else cv2.CV_32S
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8, ltype=ltype)
    return n, labels, stats, centroids


def find_blobs(
    mask: np.ndarray,
    image_bgr: np.ndarray | None = None,
    *,
    open_px: int = 3,
    close_px: int = 5,
    min_area_px: float = 12.0,
    hsv: np.ndarray | None = None,
    merge_gap_px: float = 0.0,
) -> Blobs:
    """Connected components of a cleaned mask (8-connectivity) as :class:`Blobs`.

    Parameters
    ----------
    mask : (h, w) uint8, non-zero = candidate pixel.
    image_bgr : (h, w, 3) uint8, optional; gives each blob's mean HSV.
    hsv : (h, w, 3) uint8, optional; the image already in HSV (saves a conversion).
    min_area_px : blobs smaller than this are dropped (noise).
    merge_gap_px : fragments closer than this (pixel distance) form one blob, whose
        centroid and area are those of the fragments' own pixels. A rod in front of a
        foosman (oblique views) cuts its blob in two; foosmen of one team are several
        body widths apart (spacing δ, rod step d_r), so whole foosmen stay apart.
    """
    # Only the bounding box of the mask's pixels (with a margin wider than every kernel
    # below) is worked on: the same blobs, in a fraction of the time when they are few.
    if mask.dtype == np.uint8 and mask.ndim == 2:
        x0, y0, bw, bh = cv2.boundingRect(np.ascontiguousarray(mask))
        if bw == 0 or bh == 0:
            return Blobs.empty()
    else:  # cv2.boundingRect takes another array type for a point set: the whole image
        x0, y0, bw, bh = 0, 0, mask.shape[1], mask.shape[0]
    pad = max(open_px, close_px, int(np.ceil(merge_gap_px)) | 1) + 2
    H, W = mask.shape[:2]
    # even offsets: OpenCV labels components by 2×2 blocks, so the blobs keep their order
    x0, y0, x1, y1 = (
        max(0, x0 - pad) & ~1,
        max(0, y0 - pad) & ~1,
        min(W, x0 + bw + pad),
        min(H, y0 + bh + pad),
    )
    if (x1 - x0) * (y1 - y0) < 0.8 * W * H:
        blobs = find_blobs(
            mask[y0:y1, x0:x1],
            None if image_bgr is None else image_bgr[y0:y1, x0:x1],
            open_px=open_px,
            close_px=close_px,
            min_area_px=min_area_px,
            hsv=None if hsv is None else hsv[y0:y1, x0:x1],
            merge_gap_px=merge_gap_px,
        )
        return Blobs(blobs.uv_px + [x0, y0], blobs.area_px, blobs.bbox_px + [x0, y0, 0, 0], blobs.mean_hsv)
    m = clean_mask(mask, open_px, close_px)
    if merge_gap_px >= 1.0:
        k = int(np.ceil(merge_gap_px)) | 1
        grouped = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
        n, labels, stats, _ = label_components(grouped)
        labels = cv2.bitwise_and(labels, labels, dst=np.zeros_like(labels), mask=m)  # the fragments alone
        centroids: np.ndarray = np.zeros((n, 2))
        tight = np.zeros((n, 4), int)
        for g in range(1, n):
            x0, y0, w, h = stats[g, :4]
            ys, xs = np.nonzero(labels[y0 : y0 + h, x0 : x0 + w] == g)
            stats[g, cv2.CC_STAT_AREA] = len(xs)
            if len(xs):
                centroids[g] = xs.mean() + x0, ys.mean() + y0
                tight[g] = xs.min() + x0, ys.min() + y0, np.ptp(xs) + 1, np.ptp(ys) + 1
        stats[:, :4] = tight
    else:
        n, labels, stats, centroids = label_components(m)
    if n <= 1:
        return Blobs.empty()
    area = stats[1:, cv2.CC_STAT_AREA].astype(float)
    keep = np.nonzero(area >= min_area_px)[0]
    uv = centroids[1:][keep].astype(float)
    bbox = stats[1:, :4][keep].astype(int)
    mean_hsv = np.full((len(keep), 3), np.nan)
    if (image_bgr is not None or hsv is not None) and len(keep):
        if hsv is None:
            assert image_bgr is not None
            hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
        for row, lab in enumerate(keep):
            x0, y0, w, h = (int(v) for v in bbox[row])
            sel = labels[y0 : y0 + h, x0 : x0 + w] == lab + 1
            mean_hsv[row] = mean_hsv_of(hsv[y0 : y0 + h, x0 : x0 + w][sel])
    return Blobs(uv, area[keep], bbox, mean_hsv)


def mean_hsv_of(pixels_hsv: np.ndarray) -> np.ndarray:
    """Mean (3,) of HSV pixels (N, 3); hue averaged on the circle (period 180)."""
    px = np.asarray(pixels_hsv, dtype=float).reshape(-1, 3)
    ang = px[:, 0] * (2 * np.pi / 180.0)
    hue = (np.arctan2(np.sin(ang).sum(), np.cos(ang).sum()) * 180.0 / (2 * np.pi)) % 180.0
    return np.array([hue, px[:, 1].mean(), px[:, 2].mean()])


def filter_by_size(
    blobs: Blobs, rel_min: float = 0.3, rel_max: float = 3.0, reference_area_px: float | None = None
) -> Blobs:
    """Keep blobs whose area lies within ``[rel_min, rel_max] ×`` a reference area.

    The reference is the median blob area unless given: with the 11 foosmen the
    majority of a team-colour mask's blobs, the median is a foosman's size.
    """
    if len(blobs) == 0:
        return blobs
    ref = float(np.median(blobs.area_px)) if reference_area_px is None else float(reference_area_px)
    keep = (blobs.area_px >= rel_min * ref) & (blobs.area_px <= rel_max * ref)
    return blobs.subset(keep)


def detect_colour_blobs(
    image_bgr: np.ndarray,
    colour: object,
    *,
    open_px: int = 3,
    close_px: int = 5,
    min_area_px: float = 12.0,
    merge_gap_rel: float | None = 0.5,
    size_filter: tuple[float, float] | None = (0.3, 3.0),
) -> Blobs:
    """Candidate foosmen of one :class:`~foosworld.vision.colour.ColourModel` in a BGR image.

    Mask (one HSV conversion) → open/close → components, fragments closer than
    ``merge_gap_rel × sqrt(foosman area)`` merged (None skips) → :func:`filter_by_size` relative to the median
    (``size_filter``; None skips).
    """
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    mask = colour.mask_hsv(hsv)  # type: ignore[attr-defined]
    # with fragments to merge, the first blobs give only the gap: their colour is not needed
    merging = merge_gap_rel is not None
    blobs = find_blobs(
        mask, hsv=None if merging else hsv, open_px=open_px, close_px=close_px, min_area_px=min_area_px
    )
    if merging and len(blobs) <= 1:
        blobs = find_blobs(mask, hsv=hsv, open_px=open_px, close_px=close_px, min_area_px=min_area_px)
    if merge_gap_rel is not None and len(blobs) > 1:
        # Gap relative to a foosman's size: the median of the larger half of the blobs
        # (specks must not shrink it).
        big = np.sort(blobs.area_px)[len(blobs) // 2 :]
        gap = merge_gap_rel * float(np.sqrt(np.median(big)))
        blobs = find_blobs(
            mask, hsv=hsv, open_px=open_px, close_px=close_px, min_area_px=min_area_px, merge_gap_px=gap
        )
    if size_filter is not None:
        blobs = filter_by_size(blobs, *size_filter)
    return blobs


def polygon_mask(shape_hw: tuple[int, int], polygon_px: np.ndarray) -> np.ndarray:
    """Mask (h, w) uint8 ∈ {0, 255} of a polygon (N, 2) px, vertices rounded to whole pixels."""
    m = np.zeros(shape_hw, np.uint8)
    pts = np.round(np.asarray(polygon_px, float)).astype(np.int32)
    cv2.fillPoly(m, [pts], 255)
    return m
