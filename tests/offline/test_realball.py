"""The pieces of the real-footage reading that need no footage: colour tables, the layout test, the ball."""

from __future__ import annotations

from itertools import combinations
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from foosworld.offline import realball
from foosworld.offline.realball import (
    ACQUIRE_SCORE,
    BALL_OVER_FIELD_WIDTH,
    MIN_OPACITY,
    BallCandidate,
    BallColour,
    BallTrack,
    FieldScale,
    SegmentBall,
)
from foosworld.offline.scene import (
    MEN_CLUSTER_SHARE,
    SegmentScene,
    _men_clusters,
    _read_men,
    _segment_ball,
    cluster_lut,
)
from foosworld.vision.rodlines import RodLines
from foosworld.vision.rodteams import (
    MAN_WIDTH_SPACINGS,
    FieldSpan,
    TeamColours,
    band_grid,
    bgr_lut,
    bgr_to_lab,
    colour_runs,
    lut_lookup,
    men_on_rod,
    nearest_cluster,
    sample_labels,
)


def test_colour_table_agrees_with_the_rule_it_tabulates() -> None:
    rng = np.random.default_rng(0)
    centres = rng.uniform([0, -60, -60], [100, 60, 60], (8, 3)).astype(np.float32)
    lut = bgr_lut(lambda lab: nearest_cluster(lab, centres))
    bgr = rng.integers(0, 256, (2000, 3), dtype=np.uint8)
    direct = nearest_cluster(bgr_to_lab(bgr), centres)
    # a bin is 8 levels wide: only colours near a boundary between two clusters may differ
    assert np.mean(lut_lookup(lut, bgr) == direct) > 0.97


def _men_on_rod_by_loops(
    runs: list[tuple[float, float]], n_men: int, lo: int, hi: int, spacing_st: float
) -> list[tuple[float, float]] | None:
    """The layout test as a plain scan over the subsets (the reference for the vectorised one)."""
    width = hi - lo
    if len(runs) > n_men + 4:
        keep = sorted(range(len(runs)), key=lambda j: -runs[j][1])[: n_men + 4]
        runs = [runs[j] for j in sorted(keep)]
    best, best_err = None, np.inf
    for sub in combinations(range(len(runs)), n_men):
        g = np.diff([runs[j][0] for j in sub])
        if g.min() < 0.3 * spacing_st or g.mean() > width / max(n_men - 1, 1):
            continue
        err = float(np.ptp(g) / g.mean()) if n_men >= 3 else 0.0
        if err < best_err:
            best, best_err = [runs[j] for j in sub], err
    return None if best is None or best_err > 0.25 else best


def test_men_on_rod_matches_the_plain_scan() -> None:
    rng = np.random.default_rng(1)
    for _ in range(300):
        n_men = int(rng.choice([2, 3, 5]))
        k = int(rng.integers(n_men, n_men + 7))
        centres = np.sort(rng.uniform(0, 400, k))
        if rng.random() < 0.5:  # an equally spaced set among the clutter
            centres[:n_men] = 40 + 70 * np.arange(n_men) + rng.normal(0, 3, n_men)
            centres = np.sort(centres)
        runs = [(float(c), float(rng.uniform(4, 20))) for c in centres]
        assert men_on_rod(runs, n_men, 0, 400, 50.0) == _men_on_rod_by_loops(runs, n_men, 0, 400, 50.0)


def test_colour_runs_match_a_plain_scan() -> None:
    """All rods at once give the runs a rod-by-rod scan of the smoothed mask gives."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(20, 300))
        labels = np.repeat(rng.integers(0, 6, (8, n // 4 + 1, 5)), 4, axis=1)[:, :n]
        labels = np.where(rng.random(labels.shape) < 0.1, rng.integers(0, 6, labels.shape), labels)
        bands = SimpleNamespace(spacing_px=rng.uniform(20, 80, 8), step_px=np.full(8, 2.0))
        span = FieldSpan(rng.integers(0, n // 3, 8), rng.integers(2 * n // 3, n + 3, 8), 2)
        members = (1, 4)
        got = colour_runs(bands, span, labels, members)  # type: ignore[arg-type]
        for i in range(8):
            m = np.isin(labels[i], members).mean(axis=1) >= 0.4
            m[: span.lo[i]] = False
            m[span.hi[i] :] = False
            m = np.convolve(m.astype(float), np.ones(3), mode="same") >= 2
            sp = bands.spacing_px[i] / bands.step_px[i]
            want, start = [], None
            for j, v in enumerate(np.append(m, False)):
                if v and start is None:
                    start = j
                elif not v and start is not None:
                    if MAN_WIDTH_SPACINGS[0] * sp <= j - start <= MAN_WIDTH_SPACINGS[1] * sp:
                        want.append((0.5 * (start + j - 1), float(j - start)))
                    start = None
            assert got[i] == want


def _table(
    n_frames: int,
    ball_uv: list[tuple[float, float] | None],
    seed: int = 0,
    spot_uv: tuple[int, int] | None = None,
) -> list[np.ndarray]:
    """A green field with 8 grey rods and black men, a white ball at ``ball_uv`` (px) per frame.

    ``spot_uv``: a still white marking the size of the ball (a penalty spot).
    """
    rng = np.random.default_rng(seed)
    frames = []
    for k in range(n_frames):
        img = np.full((540, 960, 3), (70, 120, 40), np.uint8)  # BGR field green
        for i in range(8):
            v = 60 + 60 * i
            cv2.line(img, (200, v), (760, v), (170, 170, 170), 4)
            for j in range(3):  # resting men
                cv2.rectangle(img, (300 + 150 * j, v - 12), (316 + 150 * j, v + 14), (20, 20, 20), -1)
        if spot_uv is not None:
            cv2.circle(img, spot_uv, 12, (235, 240, 240), -1)
        uv = ball_uv[k]
        if uv is not None:
            cv2.circle(img, (round(uv[0]), round(uv[1])), 12, (235, 240, 240), -1)
        frames.append(np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8))
    return frames


def _finder(frames: list[np.ndarray]) -> SegmentBall:
    lines = np.array([[0.0, 1.0, -(60.0 + 60 * i)] for i in range(8)])
    extent = np.array([[[200.0, 60 + 60 * i], [760.0, 60 + 60 * i]] for i in range(8)])
    rods = RodLines(lines, np.array([1.0, 0, 0]), np.full(8, 560.0), extent, 0.0, np.zeros(8))
    width = np.full(8, 24.0 / BALL_OVER_FIELD_WIDTH)  # a ball 24 px across
    scale = FieldScale(extent.mean(axis=1), width, 0.0, np.array([480.0, 270.0]))
    corners = np.array([[200.0, 30.0], [760.0, 30.0], [760.0, 510.0], [200.0, 510.0]])
    field_bgr, grey, black = (70, 120, 40), (170, 170, 170), (20, 20, 20)
    centres = bgr_to_lab(np.array([field_bgr, grey, black], np.uint8))
    return SegmentBall(frames, corners, scale, rods, centres, men=(2,), field=(0,))


def test_a_moving_ball_is_found_and_none_is_invented() -> None:
    # between two rods (a ball under a rod or behind a man is partly hidden: another matter)
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0 + 2 * (k % 3)) for k in range(16)]
    path[8:11] = [None, None, None]  # in a goal
    frames = _table(16, path)
    finder = _finder(frames)
    track = BallTrack()
    for k, img in enumerate(frames):
        uv = track.update(finder, img, 0)
        truth = path[k]
        if truth is None:
            assert uv is None, k
        else:
            assert uv is not None and np.hypot(uv[0] - truth[0], uv[1] - truth[1]) < 4.0, k


def test_a_still_field_has_no_ball() -> None:
    frames = _table(10, [None] * 10, seed=2)
    finder = _finder(frames)
    track = BallTrack()
    assert all(track.update(finder, img, 0) is None for img in frames)


def test_a_marking_of_the_balls_colour_is_no_resting_ball() -> None:
    """A still white spot of the ball's size is in the still background: scenery, not a ball at rest."""
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0) for k in range(10)]
    frames = _table(len(path), path, spot_uv=(600, 330))
    finder = _finder(frames)
    track = BallTrack()
    for img in frames:
        track.update(finder, img, 0)
    still = finder.candidates(finder.small(frames[-1]), moving=False)
    assert all(np.hypot(*(c.uv_px - (600, 330))) > 12 for c in still)
    assert any(np.hypot(*(c.uv_px - path[-1])) < 4 for c in still)  # the ball itself is still found


class _Blobs:
    """A stand-in for :class:`SegmentBall` seeing given blobs per frame (the image is its index)."""

    def __init__(self, per_frame: dict[int, list[BallCandidate]]) -> None:
        self.per_frame = per_frame
        self.scale = SimpleNamespace(radius_px=lambda uv: np.full(len(np.atleast_2d(uv)), 10.0))

    def small(self, image: int) -> int:
        return image

    def candidates(self, small: int, moving: bool = True, **kw: object) -> list[BallCandidate]:
        return self.per_frame.get(small, []) if moving else []

    def radius_at(self, uv_px: np.ndarray) -> float:
        return 10.0

    def centre(self, small: int, uv_px: np.ndarray) -> np.ndarray:
        return uv_px

    def opacity(self, small: int, uv_px: np.ndarray) -> float:
        return 1.0  # solid balls


def test_a_lit_cap_starts_a_track_only_when_the_next_frame_continues_it() -> None:
    """A ball showing only its lit cap is reported once confirmed; a lone flash of that size never."""
    cap = [BallCandidate(np.array([100.0 + 30 * k, 50.0]), score=0.6, whole=0.2) for k in range(3)]
    flash = BallCandidate(np.array([400.0, 200.0]), score=0.6, whole=0.2)
    finder = _Blobs({3: [cap[0]], 4: [cap[1]], 5: [cap[2]], 9: [flash]})
    track = BallTrack()
    got, confirmed = [], []
    for k in range(12):
        got.append(track.update(finder, k, 0))  # type: ignore[arg-type]
        confirmed.append(track.confirmed)
    assert got[3] is None and confirmed[4] is not None  # frame 3 is filled in when frame 4 continues it
    assert np.allclose(confirmed[4], cap[0].uv_px)
    assert got[4] is not None and got[5] is not None
    assert got[9] is None and got[10] is None and all(c is None for c in confirmed[9:])


def test_a_ball_passing_in_front_of_a_resting_man_is_found() -> None:
    """Where the still background shows a man, a ball covering him is no man moving away.

    A lying man rests between two rods in every frame; the ball rolls over him. What moved
    there matches none of the background frames (each shows the man), so it is the ball.
    """
    path: list[tuple[float, float] | None] = [(260.0 + 40 * k, 90.0) for k in range(12)]
    frames = _table(len(path), [None] * len(path), seed=4)
    for k, img in enumerate(frames):
        cv2.rectangle(img, (488, 80), (512, 100), (20, 20, 20), -1)  # the lying man
        uv = path[k]
        assert uv is not None
        cv2.circle(img, (round(uv[0]), round(uv[1])), 12, (235, 240, 240), -1)
    finder = _finder(frames)
    on_man = [k for k, uv in enumerate(path) if uv is not None and abs(uv[0] - 500) < 6]
    assert on_man
    for k in on_man:
        cands = finder.candidates(finder.small(frames[k]))
        assert any(np.hypot(*(c.uv_px - path[k])) < 4 for c in cands), k


def test_a_man_moving_off_a_marking_is_no_ball() -> None:
    """A man resting on a white spot in most frames, then gone: the spot uncovered is no ball."""
    frames = _table(12, [None] * 12, seed=5, spot_uv=(500, 90))
    for img in frames[:8]:
        cv2.rectangle(img, (486, 76), (514, 104), (20, 20, 20), -1)  # the man over the spot
    finder = _finder(frames)
    for img in frames[8:]:
        cands = finder.candidates(finder.small(img))
        assert all(np.hypot(*(c.uv_px - (500, 90))) > 12 for c in cands)
    track = BallTrack()
    assert all(track.update(finder, img, 0) is None for img in frames)


def test_a_ball_over_a_marking_of_its_colour_is_found_whole() -> None:
    """A cream ball crossing a white line: darker than the line with its hue, as a shadow is.

    The part over the line completes the ball's blob (what truly moved is the rest of
    it), so the centre is the ball's, not that of the half beside the line.
    """
    path: list[tuple[float, float] | None] = [(300.0 + 25 * k, 90.0) for k in range(14)]
    frames = _table(len(path), [None] * len(path), seed=6)
    for k, img in enumerate(frames):
        cv2.rectangle(img, (496, 66), (503, 114), (250, 250, 250), -1)  # a white marking across
        uv = path[k]
        assert uv is not None
        cv2.circle(img, (round(uv[0]), round(uv[1])), 12, (200, 225, 235), -1)
    finder = _finder(frames)
    cream = bgr_to_lab(np.array([[200, 225, 235]], np.uint8))[0]
    finder.use_colour(BallColour(cream, np.eye(3) / 6.0**2))
    assert finder.background_ball[
        tuple(finder._to_small(np.array([[500.0, 90.0]]))[0, ::-1].round().astype(int))
    ]
    on_line = [k for k, uv in enumerate(path) if uv is not None and abs(uv[0] - 500) < 4]
    assert on_line
    for k in on_line:
        cands = finder.candidates(finder.small(frames[k]))
        assert any(np.hypot(*(c.uv_px - path[k])) < 4 for c in cands), (k, [c.uv_px for c in cands])
    # the marking alone, and a still frame, hold no ball
    still = _table(10, [None] * 10, seed=7)
    for img in still:
        cv2.rectangle(img, (496, 66), (503, 114), (250, 250, 250), -1)
    quiet = _finder(still)
    quiet.use_colour(BallColour(cream, np.eye(3) / 6.0**2))
    assert all(not quiet.candidates(quiet.small(img)) for img in still)


def test_a_lit_cap_that_stays_put_is_never_reported() -> None:
    """A bright speck at one place frame after frame (a glint on a resting man) starts no track."""
    glint = BallCandidate(np.array([300.0, 120.0]), score=0.6, whole=0.2)
    finder = _Blobs({k: [glint] for k in range(2, 9)})
    track = BallTrack()
    got, confirmed = [], []
    for k in range(10):
        got.append(track.update(finder, k, 0))  # type: ignore[arg-type]
        confirmed.append(track.confirmed)
    assert all(g is None for g in got) and all(c is None for c in confirmed)


def test_a_lit_cap_is_confirmed_by_the_whole_ball_where_it_was() -> None:
    """A ball first showing its lit cap, then its whole disc at the same place (rolling slowly)."""
    cap = BallCandidate(np.array([300.0, 120.0]), score=0.6, whole=0.2)
    whole = BallCandidate(np.array([302.0, 121.0]), score=0.8, whole=0.6)
    finder = _Blobs({3: [cap], 4: [whole], 5: [whole]})
    track = BallTrack()
    got, confirmed = [], []
    for k in range(7):
        got.append(track.update(finder, k, 0))  # type: ignore[arg-type]
        confirmed.append(track.confirmed)
    assert got[3] is None and confirmed[4] is not None and np.allclose(confirmed[4], cap.uv_px)
    assert got[4] is not None and got[5] is not None


def test_every_rods_station_step_is_its_own() -> None:
    """Rods seen shorter (farther) get as many stations, closer together: each reports its own step."""
    lines = np.array([[0.0, 1.0, -(60.0 + 60 * i)] for i in range(8)])
    half = np.array([280.0 - 10 * i for i in range(8)])  # near rods longer, as in an oblique view
    extent = np.array([[[480.0 - h, 60 + 60 * i], [480.0 + h, 60 + 60 * i]] for i, h in enumerate(half)])
    rods = RodLines(lines, np.array([1.0, 0, 0]), 2 * half, extent, 0.0, np.zeros(8))
    grid = band_grid(rods, None, 0.5)
    n = grid.uv_px.shape[1]
    assert n == int(2 * half.max() / 2.0)
    gaps = np.linalg.norm(np.diff(grid.uv_px, axis=1), axis=2)  # (8, n - 1)
    assert np.allclose(gaps, grid.step_px[:, None])
    assert np.allclose(grid.step_px, 2 * half / (n - 1))
    # a span of stations in px along each rod: the rod's own length, not the longest rod's
    assert np.allclose((n - 1) * grid.step_px, 2 * half)


def test_a_searchs_selection_leaves_out_only_the_blobs_it_rules_out() -> None:
    """``candidates(select=...)``: the candidates of the plain search that the selection keeps,
    the same ones (centre, scores, colour), in the same order; the costlier per-blob tests are
    not run on the others."""
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0) for k in range(8)]
    frames = _table(len(path), path, seed=13)
    last = frames[-1].copy()
    for uv in [(620, 150), (400, 330), (700, 450)]:  # more balls: more blobs to choose from
        cv2.circle(last, uv, 12, (235, 240, 240), -1)
    finder = _finder(frames)
    small = finder.small(last)
    plain = finder.candidates(small)
    assert len(plain) >= 3
    far = np.array([600.0, 300.0])

    def beyond(uv: np.ndarray, score: np.ndarray, whole: np.ndarray) -> np.ndarray:
        return np.asarray(np.hypot(*(uv - far).T) > 200.0)

    for select in [beyond, lambda uv, s, w: s >= ACQUIRE_SCORE, lambda uv, s, w: np.zeros(len(uv), bool)]:
        got = finder.candidates(small, select=select)
        want = [c for c in plain if select(c.uv_px[None], np.array([c.score]), np.array([c.whole]))[0]]
        assert [(tuple(c.uv_px), c.score, c.whole, tuple(c.lab)) for c in got] == [
            (tuple(c.uv_px), c.score, c.whole, tuple(c.lab)) for c in want
        ]
    assert 0 < len(finder.candidates(small, select=beyond)) < len(plain)


def test_the_men_read_as_stations_are_the_men_read_as_pixels() -> None:
    """``_read_men(stations=True)``: each rod's men as station indices along it, the very
    stations whose pixels the plain reading gives."""
    frames = _table(1, [None], seed=14)
    lines = np.array([[0.0, 1.0, -(60.0 + 60 * i)] for i in range(8)])
    extent = np.array([[[200.0, 60 + 60 * i], [760.0, 60 + 60 * i]] for i in range(8)])
    rods = RodLines(lines, np.array([1.0, 0, 0]), np.full(8, 560.0), extent, 0.0, np.zeros(8))
    grid = band_grid(rods, None, 0.5)
    centres = bgr_to_lab(np.array([(70, 120, 40), (170, 170, 170), (20, 20, 20)], np.uint8))
    teams = TeamColours(centres, np.zeros((1,), int), (2,), (2,), 1.0, (0, 1), (0,))
    n = grid.uv_px.shape[1]
    span = FieldSpan(np.zeros(8, int), np.full(8, n), 2)
    labels = sample_labels(frames[0], grid, cluster_lut(centres))
    px, held = _read_men(grid, span, teams, labels)
    st, held_st = _read_men(grid, span, teams, labels, stations=True)
    assert held == held_st and any(p is not None for team in px for p in team)
    for t in range(2):
        for i in range(8):
            p, s = px[t][i], st[t][i]
            assert (p is None) == (s is None)
            if p is not None and s is not None:
                assert np.array_equal(grid.uv_px[i, s], p)


def _coloured_finder(ball_bgr: tuple[int, int, int], frames: list[np.ndarray] | None = None) -> SegmentBall:
    """A finder whose scene holds a white cluster of the rods' steel and has learned ``ball_bgr``."""
    frames = _table(6, [None] * 6, seed=8) if frames is None else frames
    lines = np.array([[0.0, 1.0, -(60.0 + 60 * i)] for i in range(8)])
    extent = np.array([[[200.0, 60 + 60 * i], [760.0, 60 + 60 * i]] for i in range(8)])
    rods = RodLines(lines, np.array([1.0, 0, 0]), np.full(8, 560.0), extent, 0.0, np.zeros(8))
    scale = FieldScale(
        extent.mean(axis=1), np.full(8, 24.0 / BALL_OVER_FIELD_WIDTH), 0.0, np.array([480.0, 270.0])
    )
    corners = np.array([[200.0, 30.0], [760.0, 30.0], [760.0, 510.0], [200.0, 510.0]])
    field_bgr, black, steel = (70, 120, 40), (20, 20, 20), (245, 245, 245)
    centres = bgr_to_lab(np.array([field_bgr, black, steel], np.uint8))
    finder = SegmentBall(frames, corners, scale, rods, centres, men=(1,), field=(0,), steel=(2,))
    finder.use_colour(BallColour(bgr_to_lab(np.array([ball_bgr], np.uint8))[0], np.eye(3) / 12.0**2))
    return finder


def test_a_blob_of_the_lights_colour_is_no_candidate_for_a_coloured_ball() -> None:
    """A cream ball: a grey-white blob (steel, a marking, a lit man) has the light's hue, not the ball's."""
    finder = _coloured_finder((170, 215, 235))  # cream (BGR)
    lab = bgr_to_lab(np.array([[200, 200, 200], [235, 235, 235], [160, 205, 225]], np.uint8))
    grey, white, cream = (BallCandidate(np.zeros(2), 0.8, 0.8, x) for x in lab)
    assert not finder.looks_like_ball(grey) and not finder.looks_like_ball(white)
    assert finder.looks_like_ball(cream)
    # a white ball is the light's colour: the test says nothing then
    plain = _coloured_finder((240, 240, 240))
    assert plain.looks_like_ball(grey) and plain.looks_like_ball(white)


def test_a_whole_ball_elsewhere_takes_over_from_a_speck_held_by_the_track() -> None:
    """The track slid onto a speck (a cap's size, staying put); the whole ball seen far off is the ball."""
    ball = [BallCandidate(np.array([100.0 + 30 * k, 50.0]), score=0.8, whole=0.7) for k in range(8)]
    speck = BallCandidate(np.array([150.0, 58.0]), score=0.5, whole=0.2)
    frames = {0: [ball[0]], 1: [ball[1]], 2: [speck], 3: [speck], 4: [speck, ball[6]], 5: [speck, ball[7]]}
    finder = _Blobs(frames)
    track = BallTrack()
    got = [track.update(finder, k, 0) for k in range(6)]  # type: ignore[arg-type]
    assert got[2] is not None and np.allclose(got[2], speck.uv_px)  # the gate holds the speck at first
    assert np.allclose(got[4], ball[6].uv_px) and np.allclose(got[5], ball[7].uv_px)
    assert ball[6].whole >= ACQUIRE_SCORE > speck.whole


def test_a_teams_highlight_is_no_body_colour_for_the_ball() -> None:
    """A cluster the layout gave a team but holding few of its men's pixels (a lit head) is left out."""
    centres = np.zeros((5, 3))
    teams = TeamColours(centres, np.zeros((1,), int), (1,), (2, 3), 1.0, (0,), (0,))
    top = [np.array([1] * 80 + [0] * 20)]
    share_3 = MEN_CLUSTER_SHARE / 2
    n3 = int(100 * share_3)
    bottom = [np.array([2] * (100 - n3) + [3] * n3)]
    assert _men_clusters(teams, (top, bottom)) == (1, 2)
    # a team whose men were never read keeps the clusters the layout gave it
    assert _men_clusters(teams, (top, [])) == (1, 2, 3)


def test_a_moving_white_blob_is_no_candidate_when_the_ball_is_cream() -> None:
    """A white thing crossing the field (a glossy man's lit back) moves as a ball does; not its hue."""
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0) for k in range(10)]
    white = _table(len(path), path, seed=9)  # _table's ball is white
    finder = _coloured_finder((170, 215, 235), white)
    for k in range(2, 8):
        assert not finder.candidates(finder.small(white[k])), k
    cream = _table(len(path), [None] * len(path), seed=9)
    for k, img in enumerate(cream):
        uv = path[k]
        assert uv is not None
        cv2.circle(img, (round(uv[0]), round(uv[1])), 12, (170, 215, 235), -1)
    finder = _coloured_finder((170, 215, 235), cream)
    for k in range(2, 8):
        assert any(np.hypot(*(c.uv_px - path[k])) < 4 for c in finder.candidates(finder.small(cream[k]))), k


def test_a_segment_takes_the_balls_colour_learned_elsewhere() -> None:
    """One ball plays through the video: a segment given its colour uses it and learns none of its own."""
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0) for k in range(12)]
    frames = _table(len(path), path, seed=10)
    lines = np.array([[0.0, 1.0, -(60.0 + 60 * i)] for i in range(8)])
    extent = np.array([[[200.0, 60 + 60 * i], [760.0, 60 + 60 * i]] for i in range(8)])
    rods = RodLines(lines, np.array([1.0, 0, 0]), np.full(8, 560.0), extent, 0.0, np.zeros(8))
    grid = band_grid(rods, None, 0.5)
    n = grid.uv_px.shape[1]
    span = FieldSpan(np.zeros(8, int), np.full(8, n), 2)
    centres = bgr_to_lab(np.array([(70, 120, 40), (170, 170, 170), (20, 20, 20)], np.uint8))
    teams = TeamColours(centres, np.zeros((1,), int), (2,), (2,), 1.0, (0, 1), (0,))
    corners = np.array([[200.0, 30.0], [760.0, 30.0], [760.0, 510.0], [200.0, 510.0]])
    seg = SegmentScene(
        0,
        0,
        len(frames),
        0.0,
        None,
        "",
        rods,
        8,
        "",
        span,
        teams,
        None,
        (1.0, 1.0),
        True,
        corners,
        16.0,
        (2,),
    )
    given = BallColour(bgr_to_lab(np.array([[170, 215, 235]], np.uint8))[0], np.eye(3) / 12.0**2)
    pp = np.array([480.0, 270.0])
    taken = _segment_ball(seg, grid, span, lambda j: frames[j], 1.0, pp, given)
    assert taken is not None and taken.colour is given
    learned = _segment_ball(seg, grid, span, lambda j: frames[j], 1.0, pp)
    assert learned is not None and learned.colour is not None and learned.colour is not given


def test_a_ball_in_its_own_shade_is_placed_at_its_middle_not_its_lit_cap() -> None:
    """The lower half of the ball is in its own shade, darker with the field's hue (as a shadow).

    The blob of the ball's colour is its lit upper half, centred about 0.3 radius above the
    ball's middle; the centre reported is the middle of what differs from the background within
    a radius of it, which takes in the shaded half's upper part too.
    """
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0) for k in range(12)]
    frames = _table(len(path), [None] * len(path), seed=11)
    shade = tuple(int(0.55 * v) for v in (70, 120, 40))  # the field's colour, darker
    for k, img in enumerate(frames):
        uv = path[k]
        assert uv is not None
        c = (round(uv[0]), round(uv[1]))
        cv2.circle(img, c, 12, (235, 240, 240), -1)
        cv2.ellipse(img, c, (12, 12), 0, 0, 180, shade, -1)  # the lower half (image y down)
    finder = _finder(frames)
    track = BallTrack()
    cap_err, got_err = [], []
    for k, img in enumerate(frames):
        got = track.update(finder, img, 0)
        truth = np.asarray(path[k])
        cap = [c for c in finder.candidates(finder.small(img)) if np.hypot(*(c.uv_px - truth)) < 12]
        assert len(cap) == 1 and got is not None, k
        cap_err.append(float(truth[1] - cap[0].uv_px[1]))  # toward the light: up in the image
        got_err.append(float(truth[1] - got[1]))
    # the cap lies 0.3 radius up; one step of the disc about it moves the centre toward the middle
    assert min(cap_err) > 3.0
    assert all(abs(g) < c for g, c in zip(got_err, cap_err, strict=True))
    assert np.mean(cap_err) - np.mean(got_err) > 0.4


def test_a_ball_in_a_hand_is_not_in_play() -> None:
    """A hand over the field (none of the table's colours) holding the ball: the ball is out of play.

    The same ball rolling on without the hand is reported in every frame. (Once the ball's
    colour is known: before, anything far from the teams' and the field's colours, skin too,
    may be the ball's.)
    """
    white = BallColour(bgr_to_lab(np.array([[235, 240, 240]], np.uint8))[0], np.eye(3) / 12.0**2)
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0) for k in range(12)]
    plain = _table(len(path), path, seed=11)
    held = [img.copy() for img in plain]
    for k, img in enumerate(held):
        uv = path[k]
        assert uv is not None
        # fingers and palm beside the ball (skin, BGR), the ball seen between them
        cv2.ellipse(img, (round(uv[0]) + 24, round(uv[1]) - 4), (30, 20), 20, 0, 360, (120, 150, 210), -1)
        cv2.circle(img, (round(uv[0]), round(uv[1])), 12, (235, 240, 240), -1)
    finder = _finder(plain)
    finder.use_colour(white)
    track = BallTrack()
    for k, img in enumerate(plain):
        uv = track.update(finder, img, 0)
        assert uv is not None and np.hypot(*(uv - np.asarray(path[k]))) < 4.0, k
    finder = _finder(held)
    finder.use_colour(white)
    track = BallTrack()
    for k, img in enumerate(held):
        assert track.update(finder, img, 0) is None, k
        assert finder.held(finder.small(img), np.asarray(path[k])), k


def test_a_frames_searches_share_one_colour_lookup(monkeypatch: pytest.MonkeyPatch) -> None:
    """The gate's and the field's searches of one frame look its colours up once; a newly given
    ball colour is looked up afresh."""
    path: list[tuple[float, float] | None] = [(230.0 + 32 * k, 90.0) for k in range(8)]
    frames = _table(len(path), path, seed=12)
    finder = _finder(frames)
    calls = []
    real = realball.lut_lookup

    def counted(lut: np.ndarray, bgr: np.ndarray) -> np.ndarray:
        calls.append(lut is finder.distinct_lut)
        return real(lut, bgr)

    monkeypatch.setattr(realball, "lut_lookup", counted)
    small = finder.small(frames[4])
    truth = np.asarray(path[4])
    near = finder.candidates(small, near_uv=(truth, 30.0))
    whole = finder.candidates(small)
    assert sum(calls) == 1
    assert any(np.hypot(*(c.uv_px - truth)) < 4 for c in near)
    assert any(np.hypot(*(c.uv_px - truth)) < 4 for c in whole)
    finder.use_colour(BallColour(bgr_to_lab(np.array([[40, 40, 200]], np.uint8))[0], np.eye(3) / 8.0**2))
    assert not finder.candidates(small)  # a red ball: the white one is no longer the ball


def _white_ball_finder(frames: list[np.ndarray]) -> SegmentBall:
    """:func:`_finder` with the white ball's colour as learned over its light and shade: broad
    enough for a streak's mix of ball and field."""
    finder = _finder(frames)
    finder.use_colour(BallColour(bgr_to_lab(np.array([[235, 240, 240]], np.uint8))[0], np.eye(3) / 25.0**2))
    return finder


def test_a_ball_smeared_by_its_speed_is_followed_but_not_placed() -> None:
    """A streak (the ball covering each pixel of its path for about half the exposure) has no
    position to report; the solid ball before and after it is reported."""
    r, s = 12, 40  # radius and travel during the exposure (px): 2r/s = 0.6 of the exposure
    path: list[tuple[float, float] | None] = [(230.0 + 40 * k, 90.0) for k in range(12)]
    smeared = {5, 6}
    frames = _table(len(path), [None if k in smeared else uv for k, uv in enumerate(path)], seed=13)
    for k in smeared:
        uv = path[k]
        assert uv is not None
        acc = np.zeros(frames[k].shape, float)
        steps = np.linspace(-s / 2, s / 2, 23)
        for dx in steps:
            img = frames[k].copy()
            cv2.circle(img, (round(uv[0] + dx), round(uv[1])), r, (235, 240, 240), -1)
            acc += img
        frames[k] = (acc / len(steps)).round().astype(np.uint8)
    finder = _white_ball_finder(frames)
    track = BallTrack()
    for k, img in enumerate(frames):
        uv = track.update(finder, img, 0)
        truth = np.asarray(path[k])
        if k in smeared:
            assert uv is None, k
            assert track.last_uv is not None and np.hypot(*(track.last_uv - truth)) < 8.0, k  # followed
            assert finder.opacity(finder.small(img), truth) < MIN_OPACITY, k
        else:
            assert uv is not None and np.hypot(*(uv - truth)) < 4.0, k
            assert finder.opacity(finder.small(img), uv) > 0.9, k


def test_a_solid_ball_in_less_light_is_no_streak() -> None:
    """A part of the field in 40 % less light (a table's far corner, a wide lens's vignetting):
    the ball there is darker than its learned colour, as the field under it is, and is reported."""
    path: list[tuple[float, float] | None] = [(230.0 + 40 * k, 90.0) for k in range(12)]
    frames = _table(len(path), path, seed=14)
    light = np.ones((540, 960, 1))
    light[:, 600:] = 0.6
    frames = [(img * light).round().astype(np.uint8) for img in frames]
    finder = _white_ball_finder(frames)
    track = BallTrack()
    for k, img in enumerate(frames):
        uv = track.update(finder, img, 0)
        truth = np.asarray(path[k])
        assert uv is not None and np.hypot(*(uv - truth)) < 4.0, k
        assert finder.opacity(finder.small(img), uv) > 0.9, k


def _transposed_finder(frames: list[np.ndarray]) -> SegmentBall:
    """:func:`_finder`'s table turned a quarter (rods down the picture), for transposed frames."""
    lines = np.array([[1.0, 0.0, -(60.0 + 60 * i)] for i in range(8)])
    extent = np.array([[[60 + 60 * i, 200.0], [60 + 60 * i, 760.0]] for i in range(8)])
    rods = RodLines(lines, np.array([0.0, 1.0, 0.0]), np.full(8, 560.0), extent, 0.0, np.zeros(8))
    scale = FieldScale(
        extent.mean(axis=1), np.full(8, 24.0 / BALL_OVER_FIELD_WIDTH), 0.0, np.array([270.0, 480.0])
    )
    corners = np.array([[30.0, 200.0], [510.0, 200.0], [510.0, 760.0], [30.0, 760.0]])
    centres = bgr_to_lab(np.array([(70, 120, 40), (170, 170, 170), (20, 20, 20)], np.uint8))
    return SegmentBall(frames, corners, scale, rods, centres, men=(2,), field=(0,))


@pytest.mark.parametrize("turned", [False, True])
def test_a_lit_piece_of_a_resting_man_is_no_ball_and_the_ball_in_front_of_him_is(
    turned: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A man about a ball wide rests between two rods; in one frame his back shows a white
    stripe half a ball wide (a glossy back in the light, a printed number), in another the ball
    covers him. The stripe has the man on both sides along the rod: a piece of him; the ball
    hides his width. Rods across the picture and down it."""
    frames = _table(9, [None] * 9, seed=15)
    for img in frames:
        cv2.rectangle(img, (489, 70), (511, 110), (20, 20, 20), -1)  # the resting man, 23 px wide
    stripe, ball = frames[0].copy(), frames[1].copy()
    cv2.rectangle(stripe, (495, 81), (505, 99), (235, 240, 240), -1)
    cv2.circle(ball, (500, 90), 12, (235, 240, 240), -1)
    if turned:
        frames, stripe, ball = (
            [f.transpose(1, 0, 2).copy() for f in frames],
            stripe.transpose(1, 0, 2),
            ball.transpose(1, 0, 2),
        )
    finder = (_transposed_finder if turned else _finder)(frames)
    at = np.array([90.0, 500.0] if turned else [500.0, 90.0])

    def found(img: np.ndarray) -> bool:
        finder._diff_of = None
        return any(np.hypot(*(c.uv_px - at)) < 6 for c in finder.candidates(finder.small(img)))

    assert found(ball) and not found(stripe)
    monkeypatch.setattr(realball, "MAN_PIECE_GAP", 0.0)  # without the rule the stripe is a candidate
    assert found(stripe)
