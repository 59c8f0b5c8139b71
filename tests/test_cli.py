"""The command line: every command explains itself; bad input is a one-line error, exit 2."""

from __future__ import annotations

import json

import pytest

from foosworld.cli import COMMANDS, build_parser, main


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
    from foosworld.hardware import Recorder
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
