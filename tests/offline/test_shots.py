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
    """460-549 zooms out twice. Frames 85-86 of the slow zoom show the whole field, small: they are
    searched with their own rods and field and are in view. Frame 51 (between two cuts, the near end
    cut off) is not searched and not in view."""
    from foosworld.offline.scene import analyse_scene
    from foosworld.offline.video import VideoFrames

    video = VideoFrames(ZOOMS)
    scene = analyse_scene(video, len(video), find_ball=False)
    for i in (85, 86):
        f = scene.frames[i]
        seg = scene.segments[f.segment]
        assert seg.stop - seg.start < MIN_STILL_FRAMES
        assert f.in_view and f.rods_found == 8 and f.teams_found >= 1, (i, seg.reason)
    f51 = scene.frames[51]
    assert not f51.in_view and f51.men_px is None
    assert "moving" in scene.segments[f51.segment].reason
