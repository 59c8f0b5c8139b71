"""``foosworld track`` on real footage (issue #12) and on videos that are not a table.

The real clips live in ``../shared/real`` beside the checkout (never in the repository);
the tests that need them skip with the reason when the folder is absent.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from foosworld.cli import main

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "real"
CLOSE_VIEW = REAL / "leonhart02_620-640.mp4"

needs_real = pytest.mark.skipif(not CLOSE_VIEW.exists(), reason=f"real footage not found at {REAL}")


@pytest.fixture(scope="module")
def close_view(tmp_path_factory: pytest.TempPathFactory) -> dict:  # type: ignore[type-arg]
    """The close-view clip through the CLI, as JSON (and its annotated video)."""
    out = tmp_path_factory.mktemp("real") / "annotated.mp4"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["track", str(CLOSE_VIEW), "--json", "--out", str(out), "--out-scale", "0.5"]) == 0
    res: dict = json.loads(buf.getvalue())  # type: ignore[type-arg]
    res["_annotated"] = str(out)
    return res


@needs_real
def test_close_view_rods_teams_and_keys(close_view: dict) -> None:  # type: ignore[type-arg]
    res = close_view
    for key in ("lambda", "rods_found", "controlled_color", "frames", "not_estimated", "notes", "segments"):
        assert key in res
    frames = res["frames"]
    assert len(frames) == 21
    # the invariants are the truth here: 8 rods and both teams' 1-2-3-5-5-3-2-1 layout
    good = sum(f["rods_found"] == 8 and f["teams_found"] == 2 for f in frames)
    assert good >= 0.9 * len(frames)
    assert all(f["in_view"] for f in frames)
    assert {f["segment"] for f in frames} == {0}
    seg = res["segments"][0]
    assert seg["self_check"]["rods_8"] and seg["self_check"]["side_walls_found"] == 2
    assert seg["lambda_std"] is not None
    # one green team: its colour is green, the other's dark
    greens = [c for c in seg["team_colors"] if int(c[3:5], 16) > int(c[1:3], 16) + 40]
    assert len(greens) == 1
    # what the clip cannot give is said, with a reason, never printed as a result
    assert res["ratios"] is None or "d_l" not in res["not_estimated"]
    if seg["d_l"] is None:
        assert seg["not_estimated"]["d_l"]
    cap = cv2.VideoCapture(res["_annotated"])
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 21


@needs_real
def test_close_view_segment_model_or_the_true_reason(close_view: dict) -> None:  # type: ignore[type-arg]
    """Teams come from the rods-first reading (no colour-by-motion search), and the segment's
    ratios, d_l and pose are given with their std where its rods reached their walls, else
    not estimated with the rod that did not."""
    res = close_view
    seg = res["segments"][0]
    assert "models" in res["timing_s"] and "teams" not in res["timing_s"]
    assert "moves as 11" not in json.dumps(seg)
    assert set(seg["walls"]) == {"defence", "midfield", "attack"}
    if seg["d_l"] is not None:
        assert seg["d_l_std"] is not None and seg["rvec_std"] is not None
    else:
        assert "never reached" in seg["not_estimated"]["d_l"] or "solver" in seg["not_estimated"]["d_l"]
        assert seg["rvec"] is None
    for key in seg["ratios"] or {}:
        assert seg["ratios_std"][key] is not None, key
    for role, wall in seg["walls"].items():
        if not (wall["reached_L"] and wall["reached_R"]):
            key = {"defence": "d", "midfield": "m", "attack": "a"}[role]
            assert f"the {role} rod never reached" in seg["not_estimated"][f"s_{key}"]


@needs_real
def test_close_view_annotated_video_has_a_top_view(close_view: dict) -> None:  # type: ignore[type-arg]
    cap = cv2.VideoCapture(close_view["_annotated"])
    ok, frame = cap.read()
    assert ok
    h, w = frame.shape[:2]
    inset = frame[: h // 2, int(0.6 * w) :].astype(int)
    # the inset is tinted field green over the picture: green dominates there
    assert np.median(inset[..., 1] - inset[..., 2]) > 15


@needs_real
def test_close_view_ball_near_its_labels(close_view: dict) -> None:  # type: ignore[type-arg]
    """The hand-made labels are the truth: the ball within 10 px of them in most frames."""
    labels = json.loads(CLOSE_VIEW.with_suffix(".labels.json").read_text())["frames"]
    by_index = {f["index"]: f for f in close_view["frames"]}
    near = [
        by_index[lab["index"]]["ball_px"] is not None
        and float(np.hypot(*np.subtract(by_index[lab["index"]]["ball_px"], lab["ball_px"]))) <= 10.0
        for lab in labels
        if lab["ball_px"] is not None
    ]
    assert np.mean(near) >= 0.7


@needs_real
def test_zoom_in_frames_are_not_in_view() -> None:
    """Clip 668-844 starts zoomed out with the near end cut off: those frames say so."""
    from foosworld.offline.scene import analyse_scene
    from foosworld.offline.video import VideoFrames

    video = VideoFrames(REAL / "leonhart02_668-844.mp4")
    scene = analyse_scene(video, len(video))
    first = scene.frames[:5]
    assert not any(f.in_view for f in first)
    # wherever the field is not wholly in the picture, nothing is identified: no men, no
    # team, no ball, and its segment says why
    out = [f for f in scene.frames if not f.in_view]
    assert out
    assert all(f.men_px is None and f.teams_found == 0 and f.ball_px is None for f in out)
    for s in {f.segment for f in out}:
        seg = scene.segments[s]
        assert not seg.in_view and seg.reason
    later = scene.frames[40:]
    assert np.mean([f.in_view and f.rods_found == 8 for f in later]) >= 0.9


def test_not_a_table_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A video of something else (moving blobs on a gradient) runs through and finds no table."""
    rng = np.random.default_rng(0)
    path = tmp_path / "not_a_table.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (320, 240))
    base = np.tile(np.linspace(0, 255, 320, dtype=np.uint8)[None, :, None], (240, 1, 3))
    for i in range(12):
        img = base.copy()
        for _ in range(5):
            c = rng.integers(20, 300), rng.integers(20, 220)
            cv2.circle(img, (int(c[0]), int(c[1])), 15, tuple(int(v) for v in rng.integers(0, 255, 3)), -1)
        cv2.putText(img, f"frame {i}", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 1, (0, 0, 255), 2)
        w.write(img)
    w.release()
    assert main(["track", str(path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert not any(f["in_view"] for f in res["frames"])
    assert res["ratios"] is None
    assert any("table" in n for n in res["notes"])


def test_truncated_file_is_a_clear_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grey_video: Callable[..., Path]
) -> None:
    """An .mp4 cut short (its index lost) is refused with what happened and what to try."""
    path = tmp_path / "cut.mp4"
    grey_video(path, 20, step=10, fourcc="mp4v")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    code = main(["track", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    assert "truncated" in err and "could not decode" in err


def test_a_file_that_ends_early_is_analysed_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grey_video: Callable[..., Path]
) -> None:
    """A file that decodes up to a cut (an .avi cut short) is analysed as far as it goes, with a note."""
    path = tmp_path / "cut.avi"
    grey_video(path, 40, step=5, numbered=True)
    cap = cv2.VideoCapture(str(path))
    declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert main(["track", str(path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    n = len(res["frames"])
    assert 3 <= n < declared == 40
    assert any(f"ends early: {n} of the 40 frames" in note for note in res["notes"])
    assert not any(f["in_view"] for f in res["frames"])


def test_a_whole_file_has_no_ends_early_note(tmp_path: Path, grey_video: Callable[..., Path]) -> None:
    from foosworld.offline.video import VideoFrames

    path = tmp_path / "whole.avi"
    grey_video(path, 12)
    video = VideoFrames(path)
    assert len(video) == 12
    assert video.ends_early is None
