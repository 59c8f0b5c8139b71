"""``foosworld track`` on the simulated clip file, and its errors."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from foosworld.cli import main
from foosworld.offline.teams import find_teams
from foosworld.offline.video import VideoError, VideoFrames
from foosworld.topology import TableLayoutError


def test_track_json_and_annotated_video(
    clip: SimpleNamespace, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "annotated.mp4"
    hex_ours = clip.info["colors"]["controlled"]
    assert main(["track", str(clip.path), "--team-color", hex_ours, "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["rods_found"] == 8
    assert res["controlled_side"] == "bottom"  # the given colour decides which team is ours
    assert res["lambda"] == pytest.approx(clip.info["camera"]["lambda"], rel=0.05)
    assert "encoders" in res["not_estimated"]
    assert len(res["frames"]) == len(clip.truth)
    errs = [
        np.hypot(*(np.array(f["ball_xy_dw"]) - t["ball_xy_dw"])) * clip.info["width_cm"]
        for f, t in zip(res["frames"], clip.truth, strict=True)
        if f["ball_xy_dw"] is not None
    ]
    assert len(errs) > 30 and np.percentile(errs, 95) < 1.0
    cap = cv2.VideoCapture(str(out))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == len(clip.truth)


def test_missing_and_unreadable_videos(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", str(tmp_path / "none.mp4")]) == 2
    assert "does not exist" in capsys.readouterr().err
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video" * 100)
    with pytest.raises(VideoError, match="could not decode"):
        VideoFrames(junk)
    with pytest.raises(VideoError, match="no frames"):
        VideoFrames([])


def test_wrong_colour_and_side_are_refused(clip: SimpleNamespace) -> None:
    images = clip.frames[::12]
    with pytest.raises(TableLayoutError, match="do not hold the 11-foosmen layout"):
        find_teams(images, team_colour="#ffff00")
    with pytest.raises(ValueError, match="defends the bottom goal"):
        find_teams(images, team_colour=clip.info["colors"]["controlled"], controlled_side="top")


def test_static_video_says_nothing_moves(clip: SimpleNamespace) -> None:
    with pytest.raises(TableLayoutError, match="no colour in the video moves"):
        find_teams([clip.frames[0]] * 6)


def test_an_out_that_cannot_be_a_video_is_refused_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grey_video: Callable[..., Path]
) -> None:
    """--out a folder, or a name without a video suffix: a clear message before any analysis."""
    video = tmp_path / "v.avi"
    grey_video(video, 5)
    assert main(["track", str(video), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a folder" in err and "annotated.mp4" in err and "Traceback" not in err
    assert main(["track", str(video), "--out", str(tmp_path / "annotated")]) == 2
    assert "give a video file name ending in .mp4" in capsys.readouterr().err
    assert not (tmp_path / "annotated").exists()
