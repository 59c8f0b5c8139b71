"""The command line: every command explains itself; bad input is a one-line error, exit 2."""

from __future__ import annotations

import json
import re

import pytest

from foosworld.cli import COMMANDS, build_parser, main
from foosworld.errors import CalibrationError


def test_top_level_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for name in ("demo", "calibrate", "render", "experiments"):
        assert name in out


_REGISTERED = build_parser()._subparsers._group_actions[0].choices  # noqa: SLF001


@pytest.mark.parametrize("name", [c for c in COMMANDS if c in _REGISTERED])
def test_every_command_has_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        main([name, "--help"])
    assert e.value.code == 0
    assert len(capsys.readouterr().out) > 200


@pytest.mark.parametrize(
    "argv, message",
    [
        (["calibrate"], "exactly one of --sim, --recording"),
        (["calibrate", "--recording", "/nonexistent-dir"], "no such folder"),
        (["calibrate", "--camera", "0"], "--camera needs --rods"),
        (["calibrate", "--sim", "--table", "no-such-table"], "eutaft, a, b, c"),
        (["calibrate", "--sim", "--resolution", "big"], "WIDTHxHEIGHT"),
        (["demo", "--shots", "-1"], "--shots must be 0 or more"),
    ],
)
def test_bad_input_is_a_clear_error(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_calibrate_from_a_recording_matches_live(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from foosworld.calibration.pipeline import calibrate
    from foosworld.recording import Recorder
    from foosworld.sim.poses import reference_pose
    from foosworld.sim.profiles import load_profile
    from foosworld.sim.table import SimTable

    p = load_profile("eutaft")
    sim = SimTable(p, reference_pose(2, p), seed=0)
    rec = Recorder(tmp_path / "rec", sim.frames, sim.rods, sim.clock, image_format="png")
    live = calibrate(rec.frames, rec.rods, rec.clock)
    rec.close()
    assert main(["calibrate", "--recording", str(tmp_path / "rec"), "--json"]) == 0
    est = json.loads(capsys.readouterr().out)["estimate"]
    assert est["focal_px"] == pytest.approx(live.world.camera.focal_px, rel=1e-3)
    for k, v in live.world.ratios.as_dict().items():
        assert est["ratios"][k] == pytest.approx(v, abs=1e-3)


# -- play: --camera SRC --rods serial:PORT|sim|none -------------------------------------------
def test_play_help_explains_the_sources(capsys):
    with pytest.raises(SystemExit):
        main(["play", "--help"])
    out = capsys.readouterr().out
    assert "--rods serial:PORT|sim|none" in out and "cannot move the foosmen a real camera sees" in out
    assert "--calibration DIR" in out and "vision only" in out


@pytest.mark.parametrize(
    "argv, sources",
    [
        (["--sim"], ("sim", "sim")),
        (["--rods", "sim"], ("sim", "sim")),
        (["--camera", "sim", "--rods", "SIM"], ("sim", "sim")),
        (["--camera", "0", "--rods", "serial:/dev/ttyUSB0"], ("0", "serial:/dev/ttyUSB0")),
    ],
)
def test_play_sources(argv, sources):
    from foosworld.cli.play import resolve_sources

    assert resolve_sources(build_parser().parse_args(["play", *argv])) == sources


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--camera", "0", "--rods", "sim"], "cannot move the foosmen camera '0' sees"),
        (["--camera", "0", "--rods", "sim"], "--rods none --calibration DIR to track without motors"),
        (["--camera", "sim", "--rods", "serial:/dev/ttyUSB0"], "sees only the simulator's rods"),
        (["--sim", "--camera", "0"], "--sim is the simulator as camera and rods"),
        (["--camera", "0"], "--camera 0 needs --rods"),
        ([], "say what to play on"),
        (["--camera", "0", "--rods", "none"], "--rods none cannot calibrate"),
        (["--camera", "0", "--rods", "none", "--calibration", "/nonexistent"], "no such folder"),
        (
            ["--camera", "0", "--rods", "serial:X", "--calibration", "."],
            "--calibration DIR is for --rods none",
        ),
        (["--camera", "/nonexistent.mp4", "--rods", "serial:X"], "no such file or folder"),
    ],
)
def test_play_refuses_what_cannot_be_one_table(argv, message, capsys):
    assert main(["play", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_play_on_the_simulator_then_vision_only_on_its_frames(tmp_path, capsys):
    """--rods sim plays and records; --rods none tracks in the recorded frames, calibrated from it."""
    pytest.importorskip("mujoco")
    import shutil

    rec = tmp_path / "rec"
    # table a: its orange ball stands out from the white centre spot (on EUTAFT's white ball
    # the two can score within the ambiguity margin when the spot is not masked)
    assert main(["play", "--rods", "sim", "--table", "a", "--seconds", "0.3", "--record", str(rec)]) == 0
    out = capsys.readouterr().out
    assert "ball found at" in out and "iterations: ball seen in" in out
    events = [json.loads(line) for line in (rec / "events.jsonl").read_text().splitlines()]
    assert {"frame", "roi", "encoders", "command"} <= {e["kind"] for e in events}
    last = [e for e in events if e["kind"] == "frame"][-1]  # a full frame with the ball in play
    shots = tmp_path / "shots"  # the camera: a folder of images
    shots.mkdir()
    for i in range(12):
        shutil.copy(rec / last["file"], shots / f"{i:03d}.png")
    argv = ["play", "--camera", str(shots), "--rods", "none", "--calibration", str(rec), "--seconds", "0.08"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "vision only: nothing moves" in out and "ball found at" in out
    assert re.search(r"iterations: ball seen in [1-9]", out) and "the motors are stopped" in out


@pytest.mark.parametrize("exc, code", [(KeyboardInterrupt, 0), (CalibrationError, 2)])
def test_play_stops_the_motors_on_ctrl_c_and_on_errors(tmp_path, monkeypatch, capsys, exc, code):
    """On real rods (the fake driver on a pty), whatever ends the session stops every motor."""
    import os

    import cv2
    import numpy as np

    if not hasattr(os, "openpty"):
        pytest.skip("pseudo-terminals need a POSIX system")
    import foosworld.calibration.pipeline as pipeline
    from foosworld.hardware.fake_driver import FakeMotorDriver

    def calibrate_then_fail(frames, rods, clock, *a, **kw):
        rods.drive("keeper", -0.25)  # the sweep has begun ...
        rods.drive("attack", 0.25)
        raise exc("stopped here")  # ... when Ctrl-C (or a calibration error) comes

    monkeypatch.setattr(pipeline, "calibrate", calibrate_then_fail)
    (tmp_path / "cam").mkdir()
    cv2.imwrite(str(tmp_path / "cam" / "0.png"), np.zeros((30, 40, 3), np.uint8))
    with FakeMotorDriver() as dev:
        argv = ["play", "--camera", str(tmp_path / "cam"), "--rods", f"serial:{dev.port}"]
        assert main([*argv, "--record", str(tmp_path / "rec")]) == code
        assert dev.received[-2:] == ["S", "S"]  # stop, and stop again when closing the port
        assert all(r.velocity == 0.0 and r.target is None for r in dev.rods)
    events = [json.loads(line) for line in (tmp_path / "rec" / "events.jsonl").read_text().splitlines()]
    assert [e["op"] for e in events if e["kind"] == "command"] == ["drive", "drive", "stop"]
