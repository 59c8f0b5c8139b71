"""Camera options as users type them: negative numbers are values; a blind camera is refused first."""

from __future__ import annotations

import pytest

from foosworld.cli import build_parser, main


@pytest.mark.parametrize(
    "argv, attr, value",
    [
        (["render", "--lambda", "-3e-7", "--out", "x.png"], "lam", -3e-7),
        (["render", "--up", "-1,0,0", "--out", "x.png"], "up", "-1,0,0"),
        (
            ["render", "--eye", "-0.45,0.35,-1", "--look-at", "0.5,0.3,0", "--out", "x.png"],
            "eye",
            "-0.45,0.35,-1",
        ),
        (["calibrate", "--sim", "--lambda", "-1.5E-7"], "lam", -1.5e-7),
        (["calibrate", "--sim", "--eye", "-.4,0.3,-1.2", "--look-at", "0.5,0.3,0"], "eye", "-.4,0.3,-1.2"),
        (["demo", "--rate-hz", "-1e2"], "rate_hz", -100.0),
        (["track", "v.mp4", "--focal-px", "-1.2e3"], "focal_px", -1200.0),
    ],
)
def test_negative_numbers_are_option_values(argv, attr, value):
    args = build_parser().parse_args(argv)
    assert getattr(args, attr) == value


def test_an_unknown_option_is_still_an_error(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["render", "--out", "x.png", "-q"])
    assert "unrecognized arguments" in capsys.readouterr().err


def test_render_with_a_negative_eye_writes_the_frame(tmp_path):
    out = tmp_path / "f.png"
    argv = ["render", "--eye", "-0.45,0.35,-2.2", "--look-at", "0.52,0.32,0", "--up", "-1,0,0"]
    assert (
        main([*argv, "--lambda", "-1e-7", "--focal-px", "600", "--resolution", "540x720", "--out", str(out)])
        == 0
    )
    assert out.is_file()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--eye", "0.5,0.3,0.6", "--look-at", "0.5,0.3,0"], "not above the table"),
        (["--eye", "0.5,0.3,-0.2", "--look-at", "0.5,0.3,0"], "does not see the whole table"),
        (["--eye", "-3,0.3,-0.5", "--look-at", "-4,0.3,0"], "does not see the whole table"),
    ],
)
def test_calibrate_sim_refuses_a_camera_that_cannot_see_the_table_before_it_starts(argv, message, capsys):
    assert main(["calibrate", "--sim", *argv]) == 2
    out = capsys.readouterr()
    assert message in out.err and "Traceback" not in out.err
    assert "no motion" not in out.err and "[" not in out.out  # refused before any progress line


def test_lens_effects_and_people_options_reach_the_simulator(tmp_path):
    import json

    out, truth = tmp_path / "f.png", tmp_path / "t.json"
    argv = ["render", "--pose", "2", "--lens", "brown", "--brown", "-0.2,0.04,0,0.001,-0.001"]
    argv += [
        "--principal-point",
        "560,700",
        "--people",
        "reach",
        "--exposure-s",
        "0.004",
        "--vignetting",
        "0.3",
    ]
    argv += [
        "--white-balance",
        "1.1,1,0.9",
        "--jpeg-quality",
        "70",
        "--light",
        "warm",
        "--resolution",
        "1080x1440",
    ]
    assert main([*argv, "--out", str(out), "--truth", str(truth)]) == 0
    cam = json.loads(truth.read_text())["camera"]
    assert cam["lens"]["model"] == "brown" and cam["lens"]["p1"] == 0.001
    assert cam["principal_point_px"] == [560.0, 700.0]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--lens", "brown", "--lambda", "-1e-7"], "--lambda is the division model's"),
        (["--lens", "brown", "--brown", "-1,0,0,0,0"], "folds the image over itself"),
        (["--lens", "fisheye", "--fisheye-max-theta", "95"], "--fisheye-max-theta"),
        (["--principal-point", "5"], "two numbers U,V"),
        (["--white-balance", "1,1"], "three gains"),
        (["--vignetting", "1.5"], "vignetting"),
    ],
)
def test_bad_camera_options_are_clear_errors(tmp_path, argv, message, capsys):
    assert main(["render", *argv, "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
