"""Rods first: segments, rods, field and both teams in every frame of a real video (issue #12).

1. Camera motion between frames splits the video into stable segments
   (:mod:`.shots`); a frame of a slow pan or zoom (followed from frame to frame,
   :func:`.shots.drifting`) is a segment of its own, searched with its own rods and field
   (the camera moved, the table did not), and read on a grid fine enough for its men.
2. Per segment, λ from curved straight edges (eq. 6) on a downscaled copy, then the rods
   as 8 equally spaced lines through one vanishing point on undistorted segment ends
   (:mod:`foosworld.vision.rodlines`), then the field between the side walls and both
   team colours by the layout along the rods (:mod:`foosworld.vision.rodteams`).
3. Per frame, each team's men read along the rod lines (colour by lookup table, on the
   segment's fixed sampling grid: nothing is searched again until the next shot); a rod
   whose men are hidden keeps their last positions in the segment, and before they are
   first seen their first ones (a resting rod is not scenery, and a hidden man is where
   he was last seen); and the ball (:mod:`.realball`).

``in_view`` is whether the whole field is in the picture: 8 rods, both side walls,
both teams' layout held and the field's corners inside the image. Where it is false,
nothing is identified.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial, wraps
from typing import ParamSpec, TypeVar

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from foosworld.calibration.distortion import estimate_distortion
from foosworld.camera import distort_px, undistort_px
from foosworld.errors import CalibrationError
from foosworld.offline.realball import BACKGROUND_FRAMES, BallColour, BallTrack, FieldScale, SegmentBall
from foosworld.offline.shots import FrameMotion, drifting, frame_motion, motion_grey, segments_from_motion
from foosworld.vision.rodlines import RodLines, RodSearch, find_rod_lines, working_scale
from foosworld.vision.rodteams import (
    PATTERN_TOP_KEEPER,
    BandGrid,
    FieldSpan,
    RodBands,
    TeamColours,
    band_grid,
    bgr_lut,
    field_span,
    find_team_colours,
    men_runs,
    nearest_cluster,
    rod_men,
    rods_between_walls,
    sample_bands,
    sample_labels,
    stray_runs,
)

FRAMES_PER_SEGMENT = 3
"""Frames of a segment on which rods and teams are searched (spread over it)."""

DISTORTION_SIZE_PX = 960
"""Long side of the copy λ is estimated on (eq. 6 is scale-free: λ_full = λ_small s²)."""

FIELD_END_SPACINGS = 0.6
"""The end walls lie beyond the keeper rods by about half a rod spacing (invariant 7)."""

MEN_CLUSTER_SHARE = 0.15
"""A colour cluster (not the field's) holding this share of the band pixels over a team's men is
one of that team's colours (its shades in light and shadow)."""

MIN_STILL_FRAMES = 3
"""A segment shorter than this is camera motion (a zoom or pan in progress), not a shot."""

TRACK_STATIONS_PER_PX = 0.5
"""Stations per working px along the rods when tracking: a man is still several stations wide
(at least 6 % of a rod spacing, tens of working px), at half the cost per frame."""

MIN_STATIONS_PER_MAN = 6.0
"""Stations across a foosman's width, at least, when tracking: enough to tell a man's run from a
gap between two when the field is small in the picture (a zoomed-out view)."""


def track_stations_per_px(man_width_px: float) -> float:
    """Stations per working px along the rods when tracking: :data:`TRACK_STATIONS_PER_PX`, or
    more (up to one a px) where the men are narrow, so a man is :data:`MIN_STATIONS_PER_MAN`
    stations wide (``man_width_px``: the segment's median, working px)."""
    if not np.isfinite(man_width_px) or man_width_px <= 0:
        return 1.0
    return float(min(1.0, max(TRACK_STATIONS_PER_PX, MIN_STATIONS_PER_MAN / man_width_px)))


LEARN_BALL_FRAMES = 15
"""Frames of a segment whose best ball blobs teach the ball's colour (:meth:`SegmentBall.learn_colour`)."""

LAYOUT_HELD_MIN = 0.75
"""Share of a team's rods that must hold the layout for the table to count as verified
(one rod may be hidden, e.g. a keeper under the goal's cover)."""


@dataclass(frozen=True)
class SegmentScene:
    """One stable segment: frames [start, stop) and what was found in it.

    ``rods``/``span``: in the working copy (full-res px × ``Scene.scale``); ``lam``,
    ``field_px``: full-resolution. ``team_hex``: colours of the team whose keeper is on
    the first / last rod line;
    ``man_width_px``: median foosman width along the rods (full-res px);
    ``men_clusters``: both teams' colour clusters (:data:`MEN_CLUSTER_SHARE`); ``layout_held``: per team, the
    share of its 4 rods whose men held the layout on the
    sampled frames; ``field_px``: (4, 2) distorted corners of the field, or None.
    """

    index: int
    start: int
    stop: int
    lam: float
    lam_std: float | None
    lam_note: str
    rods: RodLines | None
    rods_found: int
    reason: str
    span: FieldSpan | None
    teams: TeamColours | None
    team_hex: tuple[str, str] | None
    layout_held: tuple[float, float]
    in_view: bool
    field_px: np.ndarray | None
    man_width_px: float = float("nan")
    men_clusters: tuple[int, ...] = ()

    def self_check(self) -> dict[str, object]:
        """The invariants as they held: 8 rods, 11 + 11 men, straight rods after undistortion."""
        straight = None if self.rods is None else float(np.max(self.rods.straight_rms_px))
        return {
            "rods_8": self.rods_found == 8,
            "rods_found": self.rods_found,
            "rod_spacing_fit_rms_spacings": None if self.rods is None else round(float(self.rods.fit_rms), 4),
            "rod_straightness_rms_px": None if straight is None else round(straight, 2),
            "side_walls_found": 0 if self.span is None else int(self.span.walls_found),
            "layout_held_per_team": [round(x, 2) for x in self.layout_held],
            "in_view": self.in_view,
        }


@dataclass(frozen=True)
class FrameScene:
    """One frame: its segment, rods and teams found, and each team's men (distorted px).

    ``men_px``: per team (first-rod keeper team, then the other) (11, 2), NaN where not
    found; ``men_seen``: per team, how many of its 4 rods were read in this very frame
    (the others keep earlier positions).
    """

    index: int
    segment: int
    rods_found: int
    teams_found: int
    in_view: bool
    men_px: tuple[np.ndarray, np.ndarray] | None
    men_seen: tuple[int, int]
    ball_px: np.ndarray | None = None


@dataclass(frozen=True)
class Scene:
    frames: tuple[FrameScene, ...]
    segments: tuple[SegmentScene, ...]
    image_size_px: tuple[int, int]
    scale: float
    timing_s: dict[str, float] = field(default_factory=dict)


def layout_verified(held: tuple[float, float], n_frames: int) -> bool:
    """Whether the table is verified by the teams' layouts held on the rods (METHOD §2).

    ``held``: per team, the share of its 4 rods whose men held the layout over the
    ``n_frames`` frames searched. In a still shot one team's layout suffices (the other's
    men may spin or hide for a while, and the frames agree on the rods); a lone frame of a
    moving camera (fewer than :data:`MIN_STILL_FRAMES`) is weaker evidence, and must show
    both teams' layouts.
    """
    if n_frames >= MIN_STILL_FRAMES:
        return max(held) >= LAYOUT_HELD_MIN
    return min(held) >= LAYOUT_HELD_MIN


def _lab_to_hex(lab: np.ndarray) -> str:
    px = (
        np.array([[[lab[0] * 255 / 100, lab[1] + 128, lab[2] + 128]]], np.float32)
        .clip(0, 255)
        .astype(np.uint8)
    )
    b, g, r = cv2.cvtColor(px, cv2.COLOR_LAB2BGR)[0, 0]
    return f"#{r:02x}{g:02x}{b:02x}"


def _lens(images: list[np.ndarray]) -> tuple[float, float | None, str]:
    """λ (full-res px⁻²) and its std from a downscaled copy of a few frames (eq. 6)."""
    H, W = images[0].shape[:2]
    s = min(1.0, DISTORTION_SIZE_PX / max(H, W))
    small = [cv2.resize(im, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1 else im for im in images]
    try:
        d = estimate_distortion(small)
    except CalibrationError as exc:
        return 0.0, None, f"not estimated ({exc}); assuming none"
    return float(d.lam) * s * s, float(d.lam_std) * s * s, "curved straight edges (eq. 6)"


def _team_pattern(t: int) -> np.ndarray:
    p = np.array(PATTERN_TOP_KEEPER)
    return p if t == 0 else p[::-1]


def _read_men(
    bands: RodBands | BandGrid,
    span: FieldSpan,
    teams: TeamColours,
    labels: np.ndarray,
    widths: list[float] | None = None,
    men_labels: tuple[list[np.ndarray], list[np.ndarray]] | None = None,
    unexplained: list[int] | None = None,
    stations: bool = False,
) -> tuple[list[list[np.ndarray | None]], list[float]]:
    """Per team, per rod: its men's stations (undistorted px (n, 2)) or None; and the share held.

    ``stations``: the men's station indices (n,) along their rods instead of their pixels (the
    pixels are ``bands.uv_px[rod, indices]``).

    ``widths``: if given, the men's widths along their rods (px) are appended to it;
    ``men_labels``: per team, the clusters of the band pixels over its men (off the rod's axis);
    ``unexplained``: per team and rod, the team colour's runs there that are none of its men
    (:func:`foosworld.vision.rodteams.stray_runs`; on a rod without its men, all of them).
    """
    out: list[list[np.ndarray | None]] = []
    held = []
    for t, members in enumerate((teams.top_keeper, teams.bottom_keeper)):
        pat = _team_pattern(t)
        runs = men_runs(bands, span, labels, members)
        rods: list[np.ndarray | None] = []
        own = 0
        for i, n in enumerate(pat):
            sp = bands.spacing_px[i] / bands.step_px[i]
            lo, hi = int(span.lo[i]), int(span.hi[i])
            men = rod_men(runs[i], int(n), lo, hi, sp) if n else None
            if unexplained is not None:
                unexplained.append(stray_runs(runs[i], men or [], lo, hi, sp))
            if men is None:
                rods.append(None)
                continue
            own += 1
            if widths is not None:
                widths += [length * float(bands.step_px[i]) for _, length in men]
            if men_labels is not None:
                for c, length in men:
                    a, b = int(c - 0.5 * length), int(c + 0.5 * length) + 1
                    # off the rod's axis: the steel in front of a man is not his colour
                    across = labels[i, max(a, 0) : b]
                    men_labels[t].append(np.delete(across, across.shape[1] // 2, axis=1).ravel())
            last_st = bands.uv_px.shape[1] - 1
            # round half to even, as np.round; plain ints: np.clip costs more than the rest on 1-5 men
            st = [min(max(round(c), 0), last_st) for c, _ in men]
            rods.append(np.array(st) if stations else bands.uv_px[i, st])
        out.append(rods)
        held.append(own / int(np.sum(pat > 0)))
    return out, held


def cluster_lut(centres: np.ndarray) -> np.ndarray:
    """A :func:`bgr_lut` of the nearest of the Lab ``centres`` (K, 3): band labels by lookup."""

    def nearest(lab: np.ndarray) -> np.ndarray:
        return nearest_cluster(lab, centres).astype(np.uint8)

    return bgr_lut(nearest)


def _men_clusters(teams: TeamColours, on_men: tuple[list[np.ndarray], list[np.ndarray]]) -> tuple[int, ...]:
    """Both teams' body colours: the clusters (not the field's) common over each team's men.

    A cluster holding at least :data:`MEN_CLUSTER_SHARE` of the band pixels over a team's
    men is what its men are made of (in light and shade). One of the team's own clusters
    (found by the layout) that holds less is a highlight on some of them (a lit head, the
    light's reflection on a glossy back), which a light ball's colour may be close to
    (invariant 8 keeps the ball apart from the teams' colours, not from their highlights);
    it is no body colour. A team whose men were never read keeps its own clusters.
    """
    out: set[int] = set()
    k = len(teams.centres)
    for own, team_labels in zip((teams.top_keeper, teams.bottom_keeper), on_men, strict=True):
        if not team_labels:
            out |= set(own)
            continue
        x = np.concatenate(team_labels)
        share = np.bincount(x, minlength=k) / len(x)
        body = {int(c) for c in np.flatnonzero(share >= MEN_CLUSTER_SHARE)} - set(teams.field)
        out |= body or set(own)
    return tuple(sorted(out))


def _field_corners(rods: RodLines, span: FieldSpan, bands: RodBands) -> np.ndarray:
    """(4, 2) undistorted field corners: walls × rods 0 and 7, pushed out to the end walls."""
    n_st = bands.uv_px.shape[1]
    pts = []
    for i, out in ((0, -1.0), (rods.n_rods - 1, 1.0)):
        j = 1 if i == 0 else rods.n_rods - 2
        for st in (span.lo[i], min(span.hi[i], n_st) - 1):
            p = bands.uv_px[i, int(np.clip(st, 0, n_st - 1))]
            # away from the neighbouring rod: along its normal, by the sign of p's side
            toward = rods.lines_h[j][:2] @ p + rods.lines_h[j][2]
            nrm = rods.lines_h[j][:2] * (np.sign(toward) if toward != 0 else out)
            pts.append(p + FIELD_END_SPACINGS * bands.spacing_px[i] * nrm)
    return np.array([pts[0], pts[1], pts[3], pts[2]])


def _bands_and_span(
    img: np.ndarray, rods: RodLines, search: RodSearch, dis: Callable[[np.ndarray], np.ndarray]
) -> tuple[RodBands, FieldSpan]:
    bands = sample_bands(img, rods, dis, 1.0)
    return bands, field_span(bands, search)


@dataclass(frozen=True)
class _RodsJudged:
    """One reading of a segment's rod lines and what the field and the teams made of it."""

    rods: RodLines
    span: FieldSpan
    field_px: np.ndarray
    reason: str | None = None
    teams: TeamColours | None = None
    held: tuple[float, float] = (0.0, 0.0)
    in_view: bool = False
    man_width: float = float("nan")
    men_clusters: tuple[int, ...] = ()
    hexes: tuple[str, str] | None = None
    verified: bool = False
    unexplained: int = 0


def _judge_rods(
    rods: RodLines,
    search: RodSearch,
    imgs: list[np.ndarray],
    dis: Callable[[np.ndarray], np.ndarray],
    size_px: tuple[int, int],
    moving: bool,
    prior: TeamColours | None,
    judge_layout: bool = False,
) -> _RodsJudged:
    """The field, the teams and the layout held on ``rods`` in a segment's searched frames.

    ``judge_layout``: search the teams also where the field's corners fall outside the picture
    (to tell this reading of the lines from another: :func:`choose_reading`). A lone frame of a
    moving camera (fewer than :data:`MIN_STILL_FRAMES`: a slow zoom, the table small) has each
    rod sampled from one side wall to the other (:func:`foosworld.vision.rodteams.rods_between_walls`):
    its rods are 2-3 working px thick, their segments broken by hands and men or run on along
    an arm, and one view is all there is. A still shot keeps the extents seen on its best
    frame, which size its ball search (sampled between the walls too, 460-549's ball went
    51 → 43/58 within 10 px: docs/results/real.md, session 10)."""
    per = [_bands_and_span(img, rods, search, dis) for img in imgs]
    walled = rods_between_walls(rods, *per[0]) if len(imgs) < MIN_STILL_FRAMES else None
    if walled is not None:  # each rod sampled over its whole field, not over what is seen of it
        rods = walled
        per = [_bands_and_span(img, rods, search, dis) for img in imgs]
    span = per[0][1]
    corners = dis(_field_corners(rods, span, per[0][0]))
    w_s, h_s = size_px
    inside = bool(np.all((corners >= 0) & (corners <= np.array([w_s - 1, h_s - 1]))))
    outside = "the field's corners are outside the picture"
    if not inside and not judge_layout:
        return _RodsJudged(rods, span, corners, outside)
    if span.walls_found < 2:
        return _RodsJudged(rods, span, corners, "a side wall was not found" if inside else outside)
    if moving:
        return _RodsJudged(rods, span, corners, "the camera is moving (zoom, pan or cut): not identified")
    # the teams are searched also where the corners fall outside: which reading of the lines
    # carries the men is what tells the rods from a table edge (the corners only whether all
    # of the field is in the picture)
    teams = find_team_colours(per, prior=prior)
    widths: list[float] = []
    on_men: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
    unexplained: list[int] = []
    helds = [
        _read_men(bb, sp, teams, nearest_cluster(bb.lab, teams.centres), widths, on_men, unexplained)[1]
        for bb, sp in per
    ]
    held = (float(np.mean([h[0] for h in helds])), float(np.mean([h[1] for h in helds])))
    hexes = (
        _lab_to_hex(teams.centres[teams.top_keeper[0]]),
        _lab_to_hex(teams.centres[teams.bottom_keeper[0]]),
    )
    verified = layout_verified(held, len(imgs))
    if not inside:  # what the corners say is reported; the layout only judges the reading
        return _RodsJudged(rods, span, corners, outside, verified=verified, unexplained=sum(unexplained))
    in_view = verified
    reason = None
    if not in_view:
        reason = (
            "neither team's layout held on the rods"
            if len(imgs) >= MIN_STILL_FRAMES
            else "both teams' layouts must hold on a lone frame of a moving camera"
        )
    return _RodsJudged(
        rods,
        span,
        corners,
        reason,
        teams,
        held,
        in_view,
        float(np.median(widths)) if widths else float("nan"),
        _men_clusters(teams, on_men),
        hexes,
        verified,
        sum(unexplained),
    )


J = TypeVar("J", bound=_RodsJudged)


def choose_reading(
    judge: Callable[[RodLines], J], found: RodLines, shifted: tuple[RodLines, ...]
) -> tuple[J, bool]:
    """Which reading of the rod lines are the rods: the 8 lines as found, or shifted by one.

    The lines as found (the most equally spaced lines, then the most length: eq. 1) are the
    rods when the teams' layout verifies them (:func:`layout_verified`) with the whole field in
    the picture. Otherwise, where a 9th line continues their spacing
    (:func:`foosworld.vision.rodlines.shifted_by_one`), a table edge may have been taken for a
    keeper rod, and the layout may hold on either reading (a rod's count of equally spaced men
    also holds on a subset of a longer row). Then the rods are the verified reading whose teams'
    colours leave the fewest runs that are none of their men (``unexplained``: on the right
    rods every run of a team's colour is one of its men; shifted by one, a 3-man rod is read
    as the 2-man rod beside it with a man left over, and the other team's rods show the
    colour: invariants 2 and 4), the lines as found on a tie. Returns the judged reading and
    whether it is a shifted one.
    """
    first = judge(found)
    if first.in_view or not shifted:
        return first, False
    best, is_shifted = first, False
    for hyp in shifted:
        alt = judge(hyp)
        if alt.verified and (not best.verified or alt.unexplained < best.unexplained):
            best, is_shifted = alt, True
    return best, is_shifted


def analyse_scene(
    frames: Iterable[tuple[int, np.ndarray]],
    n_frames: int,
    progress: Callable[[str], None] | None = None,
    find_ball: bool = True,
) -> Scene:
    """Segments, rods, field, teams and per-frame men of a video (BGR frames in order).

    ``frames`` is read once; working copies are kept JPEG-compressed.
    ``find_ball``: also look for the ball (:mod:`.realball`).
    """
    say = progress or (lambda m: None)
    timing: dict[str, float] = {}
    t0, c0 = time.perf_counter(), time.process_time()
    motion: list[FrameMotion] = []
    prev = None
    size = (0, 0)
    # one decoding pass: the working copies are kept JPEG-compressed (~0.1 MB a frame)
    store: list[bytes] = []
    scale = 1.0
    for _, img in frames:
        size = (img.shape[1], img.shape[0])
        scale = working_scale(size)
        small = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else img
        g = motion_grey(small)  # from the working copy: a tenth of the cost of the full frame's
        store.append(cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 92])[1].tobytes())
        motion.append(frame_motion(prev, g) if prev is not None else FrameMotion(0.0, True))
        prev = g
    n_frames = len(store)
    segs = segments_from_motion(motion)
    drift = drifting(motion, MIN_STILL_FRAMES)
    timing["read_and_motion"] = time.perf_counter() - t0
    timing["read_and_motion_cpu"] = time.process_time() - c0
    say(f"scene: {len(segs)} segment(s) by camera motion")

    def work(i: int) -> np.ndarray:
        img = cv2.imdecode(np.frombuffer(store[i], np.uint8), cv2.IMREAD_COLOR)
        assert img is not None
        return np.asarray(img)

    W, H = size
    w_s, h_s = round(W * scale), round(H * scale)
    pp = np.array([w_s / 2.0, h_s / 2.0])  # working-copy px from here on
    want: dict[int, int] = {}
    for si, (a, b) in enumerate(segs):
        for i in np.unique(np.linspace(a, b - 1, min(FRAMES_PER_SEGMENT, b - a)).round().astype(int)):
            want[int(i)] = si
    kept = {i: work(i) for i in want}
    t1, c1 = time.perf_counter(), time.process_time()
    longest = max(range(len(segs)), key=lambda s: segs[s][1] - segs[s][0])
    lens_cache: dict[int, tuple[float, float | None, str]] = {}

    def lens_of(si: int) -> tuple[float, float | None, str]:
        if si not in lens_cache:
            imgs = [kept[i] for i in sorted(want) if want[i] == si]
            if len(imgs) >= 2 or si == longest:
                lens_cache[si] = _lens(imgs)
            else:
                lam, std, _ = lens_of(longest)
                lens_cache[si] = (lam, std, f"taken from segment {longest} (this one is too short)")
        return lens_cache[si]

    seg_out: list[SegmentScene] = []
    for si, (a, b) in enumerate(segs):
        lam, lam_std, lam_note = lens_of(si)

        def und(uv: np.ndarray, lam: float = lam) -> np.ndarray:
            return undistort_px(uv, lam, pp)

        def dis(uv: np.ndarray, lam: float = lam) -> np.ndarray:
            return distort_px(uv, lam, pp)

        # a frame taken while the camera cuts or zooms fast holds no calibration: not searched; a
        # frame of a slow pan or zoom (followed frame to frame) is its own geometry, searched
        moving = b - a < MIN_STILL_FRAMES and not drift[a]
        imgs = [] if moving else [kept[i] for i in sorted(want) if want[i] == si]
        best = None
        found = 0
        reason = "the camera is moving (zoom, pan or cut): not searched" if moving else "no frame searched"
        for img in imgs:
            r = find_rod_lines(img, und)
            found = max(found, r.n_found)
            reason = r.reason
            if r.rods is not None and (best is None or r.rods.fit_rms < best[1].fit_rms):
                best = (r, r.rods)
        if best is not None:  # the rods used, not the last frame searched ("7 of 8 rods found")
            reason = best[0].reason
        rods = span = teams = field_px = None
        man_width = float("nan")
        men_clusters: tuple[int, ...] = ()
        held = (0.0, 0.0)
        hexes = None
        in_view = False
        if best is not None:
            # the teams of the last still shot: a lone frame of a moving camera is weaker evidence
            # (layout_verified), and its colours, read on small men, are no prior for a shot
            prior = next(
                (
                    x.teams
                    for x in reversed(seg_out)
                    if x.teams is not None and x.in_view and x.stop - x.start >= MIN_STILL_FRAMES
                ),
                None,
            )
            judge = partial(
                _judge_rods,
                search=best[0],
                imgs=imgs,
                dis=dis,
                size_px=(w_s, h_s),
                moving=moving,
                prior=prior,
                judge_layout=bool(best[0].alternatives),
            )
            jr, shifted = choose_reading(judge, best[1], best[0].alternatives)
            rods, span, field_px, teams = jr.rods, jr.span, jr.field_px, jr.teams
            man_width, men_clusters, held, hexes, in_view = (
                jr.man_width,
                jr.men_clusters,
                jr.held,
                jr.hexes,
                jr.in_view,
            )
            reason = jr.reason or reason
            if shifted:
                reason += "; the lines shifted by one rod (a table edge beside a keeper rod carries no men)"
        s2 = scale * scale  # working → full-resolution px: λ r² is scale-free
        seg_out.append(
            SegmentScene(
                si,
                a,
                b,
                lam * s2,
                None if lam_std is None else lam_std * s2,
                lam_note,
                rods,
                found,
                reason,
                span,
                teams,
                hexes,
                held,
                in_view,
                None if field_px is None else field_px / scale,
                man_width / scale,
                men_clusters,
            )
        )
    timing["segments"] = time.perf_counter() - t1
    timing["segments_cpu"] = time.process_time() - c1
    n_in = sum(s.stop - s.start for s in seg_out if s.in_view)
    say(f"scene: whole field in view in {n_in}/{n_frames} frames")
    # per frame ---------------------------------------------------------------------------
    out = _track_frames(seg_out, work, n_frames, scale, pp, find_ball, timing)
    return Scene(out, tuple(seg_out), size, scale, timing)


P = ParamSpec("P")
R = TypeVar("R")


def _one_blas_thread(fn: Callable[P, R]) -> Callable[P, R]:
    """``fn`` run with BLAS on one thread (the same products, element for element)."""

    @wraps(fn)
    def wrapped(*args: P.args, **kwargs: P.kwargs) -> R:
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapped


@_one_blas_thread
def _track_frames(
    seg_out: list[SegmentScene],
    work: Callable[[int], np.ndarray],
    n_frames: int,
    scale: float,
    pp: np.ndarray,
    find_ball: bool,
    timing: dict[str, float],
) -> tuple[FrameScene, ...]:
    """The per-frame pass of :func:`analyse_scene`: each in-view frame's men and ball (``work``:
    frame index → working copy; ``timing`` gets its times).

    BLAS on one thread (the same products, element for element): the pass's products are
    small (a segment's colour tables: 32 768 colours by a few clusters), and OpenBLAS's
    helper thread, after each one it shares, spins some 50 ms waiting for the next (measured
    here): a core's time taken from everything else on the machine while the frames that
    follow are tracked, counted as the tracking's CPU time (a video of many short shots sets
    up many tables).
    """
    t2 = time.perf_counter()
    out: list[FrameScene] = []
    seg_of = np.zeros(n_frames, int)
    for s in seg_out:
        seg_of[s.start : s.stop] = s.index
    last: list[list[np.ndarray | None]] | None = None
    read: dict[int, tuple[list[list[np.ndarray | None]], np.ndarray | None]] = {}
    ball = BallTrack()
    ball_s = init_s = init_cpu_s = 0.0
    finders: dict[int, SegmentBall | None] = {}
    ball_colour: BallColour | None = None
    grids: dict[int, BandGrid] = {}
    stations_px: dict[int, np.ndarray] = {}  # (8, n, 2) each segment's stations, distorted, full-res px
    luts: dict[int, np.ndarray] = {}
    spans: dict[int, FieldSpan] = {}
    track_s = cpu_s = 0.0

    def prepare(s: SegmentScene) -> None:
        """The segment's sampling grid, colour table and ball search, once (initialisation)."""
        nonlocal ball_colour
        assert s.rods is not None and s.teams is not None and s.span is not None
        lam = s.lam / (scale * scale)

        def dis2(uv: np.ndarray) -> np.ndarray:
            return distort_px(uv, lam, pp)

        density = track_stations_per_px(s.man_width_px * scale)
        grids[s.index] = band_grid(s.rods, dis2, density)
        # where the men read at a station are in the video: once, not for every man of every frame
        stations_px[s.index] = dis2(grids[s.index].uv_px) / scale
        spans[s.index] = _coarser(s.span, density)
        luts[s.index] = cluster_lut(s.teams.centres)
        finder = (
            _segment_ball(s, grids[s.index], spans[s.index], work, scale, pp, ball_colour)
            if find_ball
            else None
        )
        if finder is not None:
            ball_colour = finder.colour or ball_colour
        finders[s.index] = finder

    tracked = [
        s for s in seg_out if s.rods is not None and s.teams is not None and s.span is not None and s.in_view
    ]
    if tracked:  # the ball's colour from the longest segment first: the most frames show it there
        ti, ci = time.perf_counter(), time.process_time()
        prepare(max(tracked, key=lambda x: x.stop - x.start))
        init_s += time.perf_counter() - ti
        init_cpu_s += time.process_time() - ci
    for i in range(n_frames):
        s = seg_out[seg_of[i]]
        if s.rods is None or s.teams is None or s.span is None or not s.in_view:
            continue
        image = work(i)
        if s.index not in grids:
            ti, ci = time.perf_counter(), time.process_time()
            prepare(s)
            init_s += time.perf_counter() - ti
            init_cpu_s += time.process_time() - ci
        tf, cf = time.perf_counter(), time.process_time()
        grid = grids[s.index]
        men, _ = _read_men(
            grid, spans[s.index], s.teams, sample_labels(image, grid, luts[s.index]), stations=True
        )
        tb = time.perf_counter()
        track_s += tb - tf
        finder = finders[s.index]
        uv_ball = ball.update(finder, image, s.index) if finder is not None else None
        if ball.confirmed is not None and i - 1 in read and read[i - 1][1] is None:
            read[i - 1] = (read[i - 1][0], ball.confirmed / scale)  # a start on trial, continued here
        ball_s += time.perf_counter() - tb
        cpu_s += time.process_time() - cf
        read[i] = (men, None if uv_ball is None else uv_ball / scale)
    tf = time.perf_counter()
    for i in range(n_frames):
        s = seg_out[seg_of[i]]
        if i not in read:
            out.append(FrameScene(i, s.index, s.rods_found, 0, False, None, (0, 0)))
            continue
        if i == s.start or last is None:
            last = _first_sightings(read, s)
        men, uv_ball = read[i]
        at_px = stations_px[s.index]
        found_teams = 0
        men_px = []
        seen = []
        for t in range(2):
            pat = _team_pattern(t)
            rows = []
            n_seen = 0
            ok = True
            for ri, n in enumerate(pat):
                if n == 0:
                    continue
                if men[t][ri] is not None:
                    last[t][ri] = men[t][ri]
                    n_seen += 1
                p = last[t][ri]
                if p is None:
                    ok = False
                    rows.append(np.full((int(n), 2), np.nan))
                else:
                    rows.append(at_px[ri, p])
            found_teams += ok
            seen.append(n_seen)
            men_px.append(_team_order(rows, pat))
        out.append(
            FrameScene(i, s.index, 8, found_teams, True, (men_px[0], men_px[1]), (seen[0], seen[1]), uv_ball)
        )
    track_s += time.perf_counter() - tf
    timing["frames"] = time.perf_counter() - t2
    timing["ball"] = ball_s
    timing["frames_init"] = init_s  # the segments' sampling grids, colour tables, ball backgrounds
    timing["frames_init_cpu"] = init_cpu_s
    # decoding the kept copy excluded: a live camera hands over decoded frames
    # per frame tracked: a frame whose field is not in view costs nothing and is no frame tracked
    timing["frames_tracked"] = float(len(read))
    timing["frames_per_frame_ms"] = 1000 * (track_s + ball_s) / max(1, len(read))
    timing["frames_cpu_per_frame_ms"] = 1000 * cpu_s / max(1, len(read))  # less sensitive to a loaded machine
    return tuple(out)


def _first_sightings(
    read: dict[int, tuple[list[list[np.ndarray | None]], np.ndarray | None]], s: SegmentScene
) -> list[list[np.ndarray | None]]:
    """Per team, per rod: its men where they are first seen in the segment (None: never).

    A rod rests for long stretches, and the video is at hand: before a rod's men are
    first seen in a segment, they are where they are first seen (after that, where
    they were last seen).
    """
    first: list[list[np.ndarray | None]] = [[None] * 8, [None] * 8]
    for i in range(s.start, s.stop):
        if i not in read:
            continue
        for t in range(2):
            for r, p in enumerate(read[i][0][t]):
                if first[t][r] is None and p is not None:
                    first[t][r] = p
    return first


def _coarser(span: FieldSpan, stations_per_px: float) -> FieldSpan:
    """A field span (stations 1 working px apart) on a grid of ``stations_per_px`` stations a px."""
    lo = np.floor(span.lo * stations_per_px).astype(int)
    hi = np.ceil(span.hi * stations_per_px).astype(int)
    return FieldSpan(lo, hi, span.walls_found)


def _segment_ball(
    s: SegmentScene,
    grid: BandGrid,
    span: FieldSpan,
    work: Callable[[int], np.ndarray],
    scale: float,
    pp: np.ndarray,
    colour: BallColour | None = None,
) -> SegmentBall | None:
    """The ball search of an in-view segment (working px), or None without the field's outline.

    ``colour``: the ball's colour learned in another segment. One ball plays through the
    whole video: its colour is learned once, in the longest segment (the most frames show
    it there), and carried to the others (a short segment after a cut shows the ball in a
    few frames only, and their most convincing blobs may be another thing: a lit foosman).
    """
    if s.field_px is None or s.teams is None or s.rods is None:
        return None
    hi = np.minimum(span.hi, grid.uv_px.shape[1])
    lo = np.minimum(span.lo, hi - 1)
    mid = ((lo + hi - 1) // 2).clip(0, grid.uv_px.shape[1] - 1)
    field_scale = FieldScale(
        grid.uv_px[np.arange(len(mid)), mid], (hi - lo) * grid.step_px, s.lam / (scale * scale), pp
    )
    pick = np.unique(np.linspace(s.start, s.stop - 1, min(BACKGROUND_FRAMES, s.stop - s.start)).round())
    finder = SegmentBall(
        [work(int(j)) for j in pick],
        s.field_px * scale,
        field_scale,
        s.rods,
        s.teams.centres,
        s.men_clusters,
        s.teams.field,
        tuple(sorted(set(s.teams.background) - set(s.teams.field))),
    )
    if colour is not None:
        finder.use_colour(colour)
        return finder
    learn = np.unique(np.linspace(s.start, s.stop - 1, min(LEARN_BALL_FRAMES, s.stop - s.start)).round())
    finder.learn_colour([work(int(j)) for j in learn])
    return finder


def _team_order(rows: list[np.ndarray], pat: np.ndarray) -> np.ndarray:
    """(11, 2): the team's rods from its keeper (METHOD §3 order: keeper, defence, midfield, attack)."""
    own = [int(n) for n in pat if n]
    if pat[0] == 0:  # this team's keeper is on the last rod: read its rods backwards
        rows = rows[::-1]
        own = own[::-1]
    return np.vstack(rows) if rows else np.zeros((0, 2))
