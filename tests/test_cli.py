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


# `calibrate --recording` against the live calibration it recorded: tests/recording/test_recording.py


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


@pytest.fixture(scope="module")
def sim_play(tmp_path_factory):  # type: ignore[no-untyped-def]
    """``play --rods sim`` for 2 s with --record: (what it printed, the recording, a still camera).

    The camera is a folder of 12 copies of the full frame the player found the ball in (the
    last before the loop's first ROI; later the rods it aligns may hide the ball).
    """
    pytest.importorskip("mujoco")
    import contextlib
    import io
    import shutil

    tmp = tmp_path_factory.mktemp("play")
    rec = tmp / "rec"
    out = io.StringIO()
    # table a: its orange ball stands out from the white centre spot (on EUTAFT's white ball
    # the two can score within the ambiguity margin when the spot is not masked)
    with contextlib.redirect_stdout(out):
        rc = main(["play", "--rods", "sim", "--table", "a", "--seconds", "2.05", "--record", str(rec)])
    assert rc == 0
    events = [json.loads(line) for line in (rec / "events.jsonl").read_text().splitlines()]
    first_roi = next(i for i, e in enumerate(events) if e["kind"] == "roi")
    last = [e for e in events[:first_roi] if e["kind"] == "frame"][-1]
    shots = tmp / "shots"
    shots.mkdir()
    for i in range(12):
        shutil.copy(rec / last["file"], shots / f"{i:03d}.png")
    return out.getvalue(), rec, shots, events


def test_play_on_the_simulator_then_vision_only_on_its_frames_until_they_run_out(sim_play):
    """--rods sim plays and records; --rods none tracks in the recorded frames, calibrated from it.

    Run as a user runs it, with no --seconds: the folder runs out, and the loop skips 100
    frames before it gives up; one line says so, not 200.
    """
    import subprocess
    import sys

    out, rec, shots, events = sim_play
    assert "ball found at" in out and "iterations: ball seen in" in out
    # progress every 2 s, in time into play (the simulator's clock has run through calibration);
    # at that moment the ball may be under a rod, where a piece of it is not taken (efab1b9)
    assert re.search(r"\] 2\.0 s into play: ball (\(|lost;)", out), out
    assert {"frame", "roi", "encoders", "command"} <= {e["kind"] for e in events}
    argv = ["play", "--camera", str(shots), "--rods", "none", "--calibration", str(rec)]
    run = subprocess.run(
        [sys.executable, "-m", "foosworld.cli", *argv], capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 2, run.stderr
    assert "vision only: nothing moves" in run.stdout and "ball found at" in run.stdout
    assert re.search(r"iterations: ball seen in [1-9]", run.stdout) and "the motors are stopped" in run.stdout
    lines = (run.stdout + run.stderr).splitlines()
    skipped = [ln for ln in lines if ln.startswith("frame skipped")]
    assert len(skipped) == 1 and re.search(r"frame skipped \d+\.\d{3} s into play: image folder", skipped[0])
    assert any(re.search(r"and 9\d more warning\(s\) like 'frame skipped", ln) for ln in lines), lines
    assert lines[-1] == f"foosworld play: error: image folder {shots}: all 12 images used"
    assert len(lines) < 40, "\n".join(lines)  # calibration's progress, a few lines of play, the end


def test_calibration_from_a_folder_that_is_no_recording_says_how_to_make_one(tmp_path, capsys):
    argv = ["play", "--camera", "0", "--rods", "none", "--calibration", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path} is not a foosworld recording" in err
    assert "record one with --record DIR of `foosworld calibrate` or `foosworld play`" in err


@pytest.mark.parametrize("value", ["-0.02", "0.5", "nan"])
def test_a_principal_point_std_out_of_range_says_what_it_should_be(value, capsys):
    assert main(["calibrate", "--sim", f"--principal-point-std={value}"]) == 2
    err = capsys.readouterr().err
    assert "--principal-point-std must be a fraction of the image size in [0, 0.5)" in err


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


def test_a_driver_that_dies_mid_sweep_is_named_live_and_in_the_replay(tmp_path, capsys):
    """The driver answers every command with an error from its 30th encoder reading on.

    The sweep's clean-up (zero velocities) and the stop on the way out fail too; the error
    the user reads names the first failure, live and when the recording is replayed.
    """
    import os
    import threading

    import cv2
    import numpy as np

    if not hasattr(os, "openpty"):
        pytest.skip("pseudo-terminals need a POSIX system")
    from foosworld.hardware.fake_driver import FakeMotorDriver

    (tmp_path / "cam").mkdir()
    for i in range(100):
        cv2.imwrite(str(tmp_path / "cam" / f"{i:03d}.png"), np.zeros((48, 64, 3), np.uint8))
    with FakeMotorDriver() as dev:

        def die() -> None:
            while sum(line == "E?" for line in dev.received) < 30:
                threading.Event().wait(0.001)
            dev.garbage = "ERR power stage dead"

        threading.Thread(target=die, daemon=True).start()
        argv = ["calibrate", "--camera", str(tmp_path / "cam"), "--rods", f"serial:{dev.port}"]
        assert main([*argv, "--record", str(tmp_path / "rec")]) == 2
    first = f"motor driver on {dev.port} could not read the encoders: power stage dead"
    err = capsys.readouterr().err
    assert f"foosworld calibrate: error: {first} (and " in err, err
    events = [json.loads(line) for line in (tmp_path / "rec" / "events.jsonl").read_text().splitlines()]
    errors = [e for e in events if e["kind"] == "error"]
    assert errors[0]["op"] == "read_encoders" and errors[0]["message"] == first
    assert main(["calibrate", "--recording", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err
    assert f"foosworld calibrate: error: {first}" in err and "s into the session)" in err, err
    assert "did not change between the walls" not in err
