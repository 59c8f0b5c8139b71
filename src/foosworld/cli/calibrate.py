"""``foosworld calibrate``: from a cold start to a complete world model (METHOD §7, part 1)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from foosworld.progress import stamped

NAME = "calibrate"
HELP = "work out camera and table geometry from the invariants (no checkerboard)"
DESCRIPTION = """\
Calibrate a table from scratch: drive every rod wall to wall (encoders, eq. 2), find the
foosmen by their motion and the projective invariants, then estimate the lens distortion
(eq. 6), focal length (eq. 7-9), topology ratios (eq. 10-14), table length (eq. 16) and the
camera pose (SQPnP). Nothing is measured by hand.

On the simulator (--sim) the estimate is compared with the ground truth afterwards;
the calibration itself never sees it. Examples:

  foosworld calibrate --sim --table eutaft --pose 2
  foosworld calibrate --sim --table b --pose 4 --light dim --seed 3 --json
  foosworld calibrate --sim --pose 3 --known-focal-px 1152
  foosworld calibrate --recording session/          # offline, from a recorded session
  foosworld calibrate --camera 0 --rods serial:/dev/ttyUSB0 --record session/

Note: --focal-px sets the *simulated* camera's focal length; --known-focal-px tells
the calibration a focal length it may assume (as from a lens data sheet).
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from foosworld.camera import PRINCIPAL_POINT_STD_FRAC
    from foosworld.sim.options import add_scene_arguments

    src = parser.add_argument_group("source (one of)")
    src.add_argument("--sim", action="store_true", help="calibrate the built-in simulator")
    src.add_argument(
        "--recording",
        type=Path,
        metavar="DIR",
        help="calibrate offline from a recorded session (docs/hardware.md)",
    )
    src.add_argument(
        "--camera",
        metavar="SRC",
        help="a real camera: device index, video file, folder, GStreamer pipeline or URL",
    )
    src.add_argument(
        "--rods",
        metavar="SPEC",
        default=None,
        help="motor drivers for --camera: serial:PORT[@BAUD] (see docs/hardware.md)",
    )
    src.add_argument(
        "--record",
        type=Path,
        metavar="DIR",
        help="with --camera: record the session to DIR, to calibrate it again offline",
    )
    src.add_argument("--save", type=Path, metavar="FILE", help="write the estimate as JSON to FILE")
    add_scene_arguments(parser)
    cal = parser.add_argument_group("calibration")
    cal.add_argument(
        "--known-focal-px", type=float, default=None, help="assume this focal length instead of estimating it"
    )
    cal.add_argument(
        "--team-color",
        default="auto",
        metavar="auto|#RRGGBB",
        help="colour of the controlled team (default: learn it from the rods' motion)",
    )
    cal.add_argument(
        "--refine", action="store_true", help="add a joint least-squares refinement over every rod position"
    )
    cal.add_argument(
        "--principal-point-std",
        type=float,
        default=PRINCIPAL_POINT_STD_FRAC,
        metavar="FRAC",
        help="how far the camera's principal point may lie from the image centre (1 sigma, a fraction "
        f"of the image size) in the focal length's error bars (default {PRINCIPAL_POINT_STD_FRAC:g}; 0: "
        "exactly at the centre, as the original work and the simulator's reference cameras assume)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _row(name: str, est: float | None, true: float | None, fmt: str) -> str:
    e = "—" if est is None else format(est, fmt)
    t = "—" if true is None else format(true, fmt)
    d = "" if est is None or true is None else format(est - true, "+" + fmt)
    return f"  {name:<18} {e:>12} {t:>12} {d:>12}"


def print_table(r: dict) -> None:
    est, tru, err = r["estimate"], r["truth"], r["error"]
    print(f"\n{'':<20} {'estimate':>12} {'truth':>12} {'difference':>12}")
    print(_row("focal length (px)", est["focal_px"], tru["focal_px"], ".1f"))
    if not est["focal_observable"]:
        print(f"  (!) focal length not observable: {est['focal_reason']}")
    print(_row("lambda (1e-9/px²)", est["lambda"] * 1e9, tru["lambda"] * 1e9, ".1f"))
    for k, v in est["ratios"].items():
        print(_row(f"{k} / d_w", v, tru["ratios"][k], ".4f"))
    print(
        f"\n  focal {err['focal_rel']:+.2%}, λ {err['lambda_rel']:+.2%}, worst ratio "
        f"{err['ratios_max_abs']:.4f} d_w, d_l {err['d_l_rel']:+.2%}, reprojection "
        f"{err['reprojection_px']:.2f} px, camera position {err['camera_position_cm']:.1f} cm"
    )
    print(
        f"  compute {r['timing_s']['compute']:.2f} s (total {r['timing_s']['total']:.2f} s, "
        "including the simulator's rendering)"
    )
    for note in r["notes"]:
        print(f"  note: {note}")


def run(args: argparse.Namespace) -> int:
    from foosworld.calibration.pipeline import CalibrationSettings
    from foosworld.camera import PRINCIPAL_POINT_STD_FRAC
    from foosworld.experiments.sim_calibration import run as run_sim
    from foosworld.sim.options import camera_from_args, scene_options
    from foosworld.sim.profiles import load_profile

    sources = [bool(args.sim), args.recording is not None, args.camera is not None]
    if sum(sources) != 1:
        raise ValueError(
            "say where the frames come from: exactly one of --sim, --recording DIR, "
            "--camera SRC --rods serial:PORT"
        )
    if not 0.0 <= args.principal_point_std < 0.5:
        raise ValueError(
            f"--principal-point-std must be a fraction of the image size in [0, 0.5), got "
            f"{args.principal_point_std} ({PRINCIPAL_POINT_STD_FRAC:g} for a usual camera, 0 if the "
            "principal point is at the centre)"
        )
    if not args.sim:
        return _run_real(args)
    if args.known_focal_px is not None and not args.known_focal_px > 0:
        raise ValueError(f"--known-focal-px must be positive, got {args.known_focal_px}")
    colour = None if args.team_color == "auto" else args.team_color
    profile = load_profile(args.table)
    camera = camera_from_args(args, profile)
    settings = CalibrationSettings(
        layout=profile.layout, refine=args.refine, principal_point_std_frac=args.principal_point_std
    )
    progress = stamped(quiet=args.json)

    result = run_sim(
        profile,
        camera,
        pose=args.pose,
        light=args.light,
        seed=args.seed,
        focal_px=args.known_focal_px,
        team_colour=colour,
        settings=settings,
        progress=progress,
        sim_options=scene_options(args),
    )
    _report(args, result)
    return 0


def _report(args: argparse.Namespace, result: dict) -> None:
    if args.save is not None:
        args.save.write_text(json.dumps(result, indent=1))
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        print()
    elif "truth" in result:
        print_table(result)
    else:
        est = result["estimate"]
        print(
            f"\n  focal length   {est['focal_px']:.1f} px"
            + ("" if est["focal_observable"] else f"  (not observable: {est['focal_reason']})")
        )
        print(f"  lambda         {est['lambda'] * 1e9:.1f} e-9 px^-2")
        for k, v in est["ratios"].items():
            print(f"  {k:<14} {v:.4f} d_w")
        print(
            f"  reprojection   {est['reprojection_px']:.2f} px;  "
            f"compute {result['timing_s']['compute']:.2f} s"
        )
        for note in result["notes"]:
            print(f"  note: {note}")


def _run_real(args: argparse.Namespace) -> int:
    """Calibrate from a recording or from a real camera and motor drivers (no truth to compare)."""
    from foosworld.calibration.pipeline import CalibrationSettings, calibrate
    from foosworld.hardware.safety import shut_down
    from foosworld.interfaces import WallClock
    from foosworld.jsonio import json_safe
    from foosworld.recording import RecordingError

    colour = None if args.team_color == "auto" else args.team_color
    settings = CalibrationSettings(
        focal_px=args.known_focal_px,
        team_colour=colour,
        refine=args.refine,
        principal_point_std_frac=args.principal_point_std,
    )
    progress = stamped(quiet=args.json)

    from foosworld.interfaces import Clock, FrameSource, Rods

    frames: FrameSource
    rods: Rods
    clock: Clock
    if args.recording is not None:
        from foosworld.recording import Replay

        if not args.recording.is_dir():
            raise FileNotFoundError(f"--recording {args.recording}: no such folder")
        rep = Replay(args.recording)
        frames, rods, clock = rep.frames, rep.rods, rep.clock
        recorder = safe = watchdog = None
    else:
        from foosworld.hardware import SafeRods, open_camera, open_rods
        from foosworld.hardware.safety import QUIET_STOP_S
        from foosworld.recording import Recorder

        if args.rods is None:
            raise ValueError(
                "--camera needs --rods serial:PORT to move the rods (calibration drives them "
                "wall to wall); see docs/hardware.md"
            )
        clock = WallClock()
        frames = open_camera(args.camera, clock=clock)
        rods = safe = SafeRods(open_rods(args.rods, clock=clock), clock)
        # the rods stop whenever the host goes quiet (a camera hanging mid-sweep)
        watchdog = safe.watchdog(QUIET_STOP_S, kick_on_calls=True)
        recorder = None
        if args.record is not None:
            recorder = Recorder(args.record, frames, rods, clock)
            assert recorder.rods is not None  # given rods, it records them
            frames, rods, clock = recorder.frames, recorder.rods, recorder.clock
    try:
        result = calibrate(frames, rods, clock, settings, progress=progress)
    finally:
        # motors first, whatever else fails; a recording's error must not hide the one
        # that ended the calibration
        failed = None if args.recording is not None else shut_down(watchdog, rods, safe, recorder, None)
    if failed:
        raise RecordingError(failed)
    out = json_safe(
        {
            "source": str(args.recording or args.camera),
            "estimate": result.estimate_dict(),
            "timing_s": {
                "total": result.total_s,
                "compute": result.compute_s,
                "compute_cpu": result.compute_cpu_s,
            },
            "notes": list(result.notes),
        }
    )
    _report(args, out)
    return 0
