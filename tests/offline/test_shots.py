"""Camera motion: still segments, and the frames of a slow pan or zoom that are searched anyway."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from foosworld.offline.scene import (
    LAYOUT_HELD_MIN,
    MIN_STILL_FRAMES,
    TRACK_STATIONS_PER_PX,
    layout_verified,
    track_stations_per_px,
)
from foosworld.offline.shots import (
    DRIFT_SHIFT_FRAC,
    STILL_SHIFT_FRAC,
    FrameMotion,
    drifting,
    segments_from_motion,
)

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "real"
ZOOMS = REAL / "leonhart02_460-549.mp4"

STILL = FrameMotion(0.1 * STILL_SHIFT_FRAC, True)
SLOW = FrameMotion(0.5 * DRIFT_SHIFT_FRAC, True)  # a slow zoom: moved, but followed
FAST = FrameMotion(3.0 * DRIFT_SHIFT_FRAC, True)
CUT = FrameMotion(np.inf, False)


def test_a_slow_zoom_of_three_frames_drifts_a_cut_or_fast_zoom_does_not() -> None:
    # frames: 0-2 still | 3 cut, 4-5 slow (a run 3-5) | 6 fast | 7 slow (a run 6-7: too short) | 8 cut
    motion = [STILL, STILL, STILL, CUT, SLOW, SLOW, FAST, SLOW, CUT]
    drift = drifting(motion, min_frames=3)
    # the still frames are linked too: a drifting run is any followed run, long enough
    assert drift.tolist() == [True, True, True, True, True, True, False, False, False]
    # each slow frame is still a segment of its own (its geometry moved)
    segs = segments_from_motion(motion)
    assert (3, 4) in segs and (4, 5) in segs and (5, 6) in segs
    short_searched = [a for a, b in segs if b - a < MIN_STILL_FRAMES and drift[a]]
    assert short_searched == [3, 4, 5]


def test_no_frame_drifts_in_a_run_of_cuts() -> None:
    assert not drifting([CUT, CUT, SLOW, CUT, SLOW], min_frames=3).any()


def test_tracking_grid_resolves_narrow_men() -> None:
    """Wide men keep the coarse grid; a zoomed-out view's narrow men get a denser one (≤ 1 a px)."""
    assert track_stations_per_px(30.0) == TRACK_STATIONS_PER_PX
    narrow = track_stations_per_px(8.0)
    assert TRACK_STATIONS_PER_PX < narrow < 1.0
    assert narrow * 8.0 == pytest.approx(6.0)  # a man six stations wide
    assert track_stations_per_px(3.0) == 1.0
    assert track_stations_per_px(float("nan")) == 1.0


def test_a_lone_frame_needs_both_teams_layouts_a_still_shot_one() -> None:
    one = (1.0, 0.5)
    assert layout_verified(one, MIN_STILL_FRAMES)
    assert not layout_verified(one, 1)
    assert layout_verified((LAYOUT_HELD_MIN, 1.0), 1)
    assert not layout_verified((0.5, 0.5), MIN_STILL_FRAMES)


@pytest.mark.skipif(not ZOOMS.exists(), reason=f"real footage not found at {REAL}")
def test_slow_zoom_frames_are_searched_a_fast_one_is_not() -> None:
    """460-549 zooms out twice. Frames 48 and 83-86 of the slow zooms show the whole field, small:
    they are searched with their own rods and field; 48, 83, 85 and 86 are in view. Frame 51
    (between two cuts, the near end cut off) is not searched and not in view."""
    from foosworld.offline.scene import analyse_scene
    from foosworld.offline.video import VideoFrames

    video = VideoFrames(ZOOMS)
    scene = analyse_scene(video, len(video), find_ball=False)
    for i in (48, 83, 85, 86):
        f = scene.frames[i]
        seg = scene.segments[f.segment]
        assert seg.stop - seg.start < MIN_STILL_FRAMES
        assert f.in_view and f.rods_found == 8 and f.teams_found >= 1, (i, seg.reason)
        # each rod sampled between the side walls, dark men read apart from their shadows, a
        # rod's men most of its colour's runs: both teams in 83, 85 and 86, read in that very frame
        if i != 48:
            assert f.teams_found == 2 and f.men_seen == (4, 4), (i, seg.reason)
    f51 = scene.frames[51]
    assert not f51.in_view and f51.men_px is None
    assert "moving" in scene.segments[f51.segment].reason
    # 48 and 83: the 8 most equally spaced lines are the front panel's edge and rods 0-6 (the far
    # keeper rod left out); the layout holds on both readings, the field is in the picture and
    # fewer team runs are left unexplained on the reading shifted by one
    for i in (48, 83):
        seg = scene.segments[scene.frames[i].segment]
        assert "shifted by one" in seg.reason, (i, seg.reason)
        assert seg.rods is not None
        front = max(float(np.mean(e[:, 1])) for e in seg.rods.extent_px) / scene.scale  # full-res px
        assert front < 1040, i  # the near keeper rod (≈ 980), not the panel's lower edge (≈ 1070)
    # 47: the lines as found hold the layout (only the corners fall outside): not shifted
    seg47 = scene.segments[scene.frames[47].segment]
    assert "shifted" not in seg47.reason and not scene.frames[47].in_view
    # the still shots keep their readings and both teams
    assert sum(f.teams_found == 2 for f in scene.frames[:47]) >= 45
    assert sum(f.teams_found == 2 for f in scene.frames[52:83]) >= 29


def test_the_lines_as_found_are_the_rods_unless_out_of_view_and_a_shift_explains_more() -> None:
    from types import SimpleNamespace

    from foosworld.offline.scene import choose_reading

    def judged(verified: bool, unexplained: int, in_view: bool = False) -> SimpleNamespace:
        return SimpleNamespace(verified=verified, unexplained=unexplained, in_view=in_view)

    found, alt_a, alt_b = object(), object(), object()

    def judge_with(table: dict) -> object:  # type: ignore[type-arg]
        return lambda hyp: table[id(hyp)]

    # verified with the whole field in view as found: kept, the shifted readings not even judged
    j = judge_with({id(found): judged(True, 9, in_view=True)})
    assert choose_reading(j, found, (alt_a,)) == (judged(True, 9, True), False)  # type: ignore[arg-type]
    # not verified as found: the verified shifted reading
    j = judge_with({id(found): judged(False, 1), id(alt_a): judged(False, 0), id(alt_b): judged(True, 5)})
    assert choose_reading(j, found, (alt_a, alt_b)) == (judged(True, 5), True)  # type: ignore[arg-type]
    # verified as found but its corners outside (a table edge taken for the keeper rod): the
    # verified shifted reading that leaves fewer of the teams' runs unexplained
    j = judge_with({id(found): judged(True, 28), id(alt_a): judged(True, 11, in_view=True)})
    assert choose_reading(j, found, (alt_a,)) == (judged(True, 11, True), True)  # type: ignore[arg-type]
    # ... and not one that explains no more of them, nor an unverified one
    j = judge_with(
        {id(found): judged(True, 11), id(alt_a): judged(True, 11, True), id(alt_b): judged(False, 0)}
    )
    assert choose_reading(j, found, (alt_a, alt_b)) == (judged(True, 11), False)  # type: ignore[arg-type]
    assert choose_reading(j, found, ()) == (judged(True, 11), False)  # type: ignore[arg-type]
