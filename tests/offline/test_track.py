"""``track_video`` and ``foosworld track`` on a simulated game clip, against the simulator's ground truth.

One file, so that one test worker renders the clip (a session fixture) for both.
"""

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
from foosworld.offline.track import TrackResult
from foosworld.offline.video import VideoError, VideoFrames
from foosworld.topology import TableLayoutError, TopologyRatios
from foosworld.vision.colour import hue_difference

ROLES = ("keeper", "defence", "midfield", "attack")


def _hue(hex_colour: str) -> float:
    r, g, b = (int(hex_colour[i : i + 2], 16) for i in (1, 3, 5))
    return float(cv2.cvtColor(np.array([[[b, g, r]]], np.uint8), cv2.COLOR_BGR2HSV)[0, 0, 0])


def test_rods_and_foosmen_found_in_every_frame(clip: SimpleNamespace, tracked: TrackResult) -> None:
    assert len(tracked.frames) == len(clip.truth)
    assert tracked.rods_found == 8
    assert all(f.rods_found == 8 for f in tracked.frames)
    assert all(f.identified for f in tracked.frames)  # by the invariants, not just tracked
    err = []
    for f, t in zip(tracked.frames, clip.truth, strict=True):
        truth = np.array([np.nan * np.ones(2) if p is None else p for p in t["foosmen_px"]], float)
        err.append(np.linalg.norm(f.controlled_px - truth, axis=1))
    err_a = np.array(err)
    seen = np.isfinite(err_a)
    assert seen.mean() > 0.95
    assert np.median(err_a[seen]) < 1.0  # px; blob centroid vs the simulator's label centroid
    assert np.percentile(err_a[seen], 99) < 3.0


def test_alphas_follow_the_rods(clip: SimpleNamespace, tracked: TrackResult) -> None:
    est = np.array([[f.alphas[r] for r in ROLES] for f in tracked.frames], float)
    true = np.array([[t["alpha"][r] for r in ROLES] for t in clip.truth])
    assert np.nanmax(np.abs(est - true)) < 0.02


def test_ratios_lambda_and_what_is_not_estimated(clip: SimpleNamespace, tracked: TrackResult) -> None:
    truth = TopologyRatios(**clip.info["ratios"])
    est = tracked.world.ratios
    for key in TopologyRatios.KEYS:
        if key == "d_l":
            assert est.d_l == pytest.approx(truth.d_l, rel=0.02)
        else:
            assert getattr(est, key) == pytest.approx(getattr(truth, key), abs=0.005), key
    lam_true = clip.info["camera"]["lambda"]
    assert tracked.lam == pytest.approx(lam_true, rel=0.05)
    assert "encoders" in tracked.not_estimated
    f_true = clip.info["camera"]["focal_px"]
    if "focal_px" in tracked.not_estimated:
        assert tracked.focal_used.startswith("unobservable")
        assert any("focal length not estimated" in n for n in tracked.notes)
    else:
        assert tracked.world.camera.focal_px == pytest.approx(f_true, rel=0.03)
    # every rod reached both walls in this clip: the wall-line check agrees
    assert not any(k.startswith(("s_", "delta_")) for k in tracked.not_estimated)


def test_ball_within_1_cm_of_the_truth(clip: SimpleNamespace, tracked: TrackResult) -> None:
    width_cm = clip.info["width_cm"]
    err, mostly_visible, seen_then = [], 0, 0
    for f, t in zip(tracked.frames, clip.truth, strict=True):
        # at least half of the ball in view: a white ball half under a grey rod is not
        # followed (the known limitation), and where the ball ends up is chaotic (the
        # same seed rolls it elsewhere on another CPU's floating point)
        mostly = t["ball_visible_frac"] >= 0.5
        mostly_visible += mostly
        if f.ball_xy_dw is None:
            continue
        seen_then += mostly
        err.append(float(np.hypot(*(f.ball_xy_dw - np.array(t["ball_xy_dw"])))) * width_cm)
    e = np.array(err)
    assert seen_then >= 0.45 * mostly_visible
    assert np.median(e) < 0.5
    assert np.percentile(e, 95) < 1.0
    assert e.max() < 1.5


def _attack_direction_px(clip: SimpleNamespace) -> np.ndarray:
    """The image direction from our keeper to our attack (+X of METHOD §3), from the truth."""
    t = next(t for t in clip.truth if all(p is not None for p in t["foosmen_px"]))
    men = np.array(t["foosmen_px"], float)  # METHOD §3 order: keeper, defence ×2, …, attack ×3
    d = men[-3:].mean(axis=0) - men[0]
    return d / np.linalg.norm(d)


def test_teams_found_by_motion_and_invariants(clip: SimpleNamespace, tracked: TrackResult) -> None:
    teams = tracked.teams
    assert teams.opponent is not None
    for team, key in ((teams.controlled, "controlled"), (teams.opponent, "opponent")):
        assert abs(float(hue_difference(_hue(team.hex), _hue(clip.info["colors"][key])))) < 8
    # each team's attack direction, as found in the image, is the truth's (ours) and its reverse
    truth = _attack_direction_px(clip)
    assert float(teams.controlled.x_direction_px @ truth) > 0.95
    assert float(teams.opponent.x_direction_px @ truth) < -0.95
    out = tracked.to_json()
    assert out["controlled_color"] == teams.controlled.hex
    assert len(out["frames"]) == len(clip.truth)
    f0 = out["frames"][0]
    assert set(f0) >= {"index", "ball_px", "ball_xy_dw"}
    assert f0["ball_px"] is not None and len(f0["ball_xy_dw"]) == 2


def test_the_side_given_decides_which_team_is_ours(clip: SimpleNamespace, tracked: TrackResult) -> None:
    """The clip's controlled team defends the bottom goal; told "top", the other team is ours."""
    from foosworld.offline.teams import find_teams

    samples = list(clip.frames[:: max(1, len(clip.frames) // 12)])
    teams = find_teams(samples, controlled_side="top")
    assert teams.controlled_side == "top"
    assert abs(float(hue_difference(_hue(teams.controlled.hex), _hue(clip.info["colors"]["opponent"])))) < 8
    assert float(teams.controlled.x_direction_px @ _attack_direction_px(clip)) < -0.95


def test_segments_show_the_model_and_where_it_came_from(clip: SimpleNamespace, tracked: TrackResult) -> None:
    """The simulator's rods-first reading does not verify the field here, so the model of the
    colour-by-motion pass (the fallback) is what the segment shows, and says so."""
    seg = tracked.to_json()["segments"][0]
    truth = TopologyRatios(**clip.info["ratios"])
    assert seg["ratios"] is not None and "colour-by-motion" in seg["model_source"]
    if "d_l" not in tracked.not_estimated:
        assert seg["d_l"] == pytest.approx(truth.d_l, rel=0.02)
    else:
        assert seg["d_l"] is None


# -- foosworld track: the command line, and its errors --------------------------------------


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
