"""``foosworld play``: the player on a table — a real one, or the simulator."""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

NAME = "play"
HELP = "calibrate, find the ball and play: on a real camera and motor drivers, or on the simulator"
DESCRIPTION = """\
Run the whole player: calibrate from scratch (the rods sweep wall to wall), find the
ball by its shape, then track it and move the rods, checking the world model
in the background and re-estimating it when the camera is bumped. Stop with Ctrl-C:
the motors are stopped on any exit.

  foosworld play --camera 0 --rods serial:/dev/ttyUSB0 --view
  foosworld play --camera 0 --rods serial:/dev/ttyUSB0 --record session/
  foosworld play --camera 0 --rods none           # vision only: nothing moves
  foosworld play --sim --seconds 10 --view        # the simulator, writes out/play.mp4

--view shows the live overlay (rods, predicted foosmen, workspaces, ball and track, frame
rate) in a window where a display exists, else writes an annotated video.
See docs/hardware.md for connecting a camera and motor drivers.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--camera", metavar="SRC", help="device index, video file, folder, GStreamer pipeline or URL"
    )
    parser.add_argument(
        "--rods",
        metavar="SPEC",
        default=None,
        help="serial:PORT[@BAUD], none (vision only) or sim (with --sim)",
    )
    parser.add_argument("--sim", action="store_true", help="play on the built-in simulator")
    parser.add_argument("--table", default="eutaft", help="simulated table (with --sim)")
    parser.add_argument("--pose", type=int, default=2, choices=(1, 2, 3, 4), help="simulated camera pose")
    parser.add_argument("--seed", type=int, default=0, help="simulator seed")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="play loop rate (default 100)")
    parser.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="stop after this long (default: until Ctrl-C; 10 s on the simulator)",
    )
    parser.add_argument(
        "--record", type=Path, metavar="DIR", help="record frames, encoders and commands to DIR"
    )
    parser.add_argument(
        "--view", action="store_true", help="show (or, without a display, record) the live overlay"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out"), help="where --view writes its video without a display"
    )
    parser.add_argument(
        "--team-color", default="auto", metavar="auto|#RRGGBB", help="controlled team's colour"
    )
    parser.add_argument("--known-focal-px", type=float, default=None, help="assume this focal length")


class _Viewer:
    """A window where a display exists, else an annotated video."""

    def __init__(self, out: Path) -> None:
        import cv2

        self.window = bool(os.environ.get("DISPLAY")) and hasattr(cv2, "imshow")
        self.writer = None
        if not self.window:
            from foosworld.viz import VideoWriter

            out.mkdir(parents=True, exist_ok=True)
            self.writer = VideoWriter(out / "play.mp4", fps=30)
        self.track: list = []
        self.next_s = 0.0

    def show(self, image, world, tick, fps: float) -> None:  # type: ignore[no-untyped-def]
        import cv2

        from foosworld.viz import draw_overlay

        if tick.ball.visible and tick.ball.uv_px is not None:
            self.track = [*self.track[-40:], tick.ball.uv_px]
        import numpy as np

        over = draw_overlay(
            image,
            world,
            tick,
            track_px=np.array(self.track) if self.track else None,
            fps=fps,
            title="foosworld play",
            scale=0.5,
        )
        if self.window:
            cv2.imshow("foosworld", over)
            cv2.waitKey(1)
        elif self.writer is not None:
            self.writer.write(over)

    def close(self) -> str | None:
        if self.writer is not None:
            self.writer.close()
            return str(self.writer.path)
        return None


def run(args: argparse.Namespace) -> int:
    from foosworld.calibration.pipeline import CalibrationSettings, calibrate
    from foosworld.runtime.play import PlaySettings
    from foosworld.runtime.session import start_play

    if sum([bool(args.sim), args.camera is not None]) != 1:
        raise ValueError("say what to play on: --camera SRC --rods serial:PORT|none, or --sim")
    if not args.rate_hz > 0:
        raise ValueError("--rate-hz must be positive")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for noisy in ("OpenGL", "OpenGL.acceleratesupport"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    from foosworld.interfaces import Clock, FrameSource, Rods

    frames: FrameSource
    rods: Rods
    clock: Clock
    recorder = sim = safe = watchdog = None
    if args.sim:
        from foosworld.sim.poses import reference_pose
        from foosworld.sim.profiles import load_profile
        from foosworld.sim.table import SimTable

        profile = load_profile(args.table)
        sim = SimTable(profile, reference_pose(args.pose, profile), seed=args.seed)
        frames, rods, clock = sim.frames, sim.rods, sim.clock
        seconds = 10.0 if args.seconds is None else args.seconds
        threaded = False
    else:
        from foosworld.hardware import NoRods, SafeRods, open_camera, open_rods
        from foosworld.interfaces import WallClock

        if args.rods is None:
            raise ValueError(
                "--camera needs --rods serial:PORT (or none, for vision only); see docs/hardware.md"
            )
        clock = WallClock()
        frames = open_camera(args.camera, clock=clock)
        inner = open_rods(args.rods, clock=clock)
        if isinstance(inner, NoRods):
            raise ValueError(
                "--rods none cannot calibrate (the rods must sweep wall to wall); record a session "
                "on the table first and use `foosworld calibrate --recording DIR`"
            )
        rods = safe = SafeRods(inner, clock)
        seconds = args.seconds if args.seconds is not None else float("inf")
        threaded = True
    if args.record is not None:
        from foosworld.hardware import Recorder

        recorder = Recorder(args.record, frames, rods, clock)
        assert recorder.rods is not None  # given rods, it records them
        frames, rods, clock = recorder.frames, recorder.rods, recorder.clock
    viewer = _Viewer(args.out) if args.view else None
    try:
        colour = None if args.team_color == "auto" else args.team_color
        calib = calibrate(
            frames,
            rods,
            clock,
            CalibrationSettings(focal_px=args.known_focal_px, team_colour=colour),
            progress=lambda m: say(f"calibrate: {m}"),
        )
        if sim is not None:  # someone drops the ball in
            sim.place_ball((3.6 * calib.world.ratios.d_r, 0.4), (-0.8, 0.3))
        loop, ident = start_play(
            frames, rods, clock, calib, PlaySettings(rate_hz=args.rate_hz), threaded_update=threaded
        )
        say(
            f"ball found at ({ident.uv_px[0]:.0f}, {ident.uv_px[1]:.0f}) px; playing at {args.rate_hz:.0f} Hz"
            + ("" if seconds == float("inf") else f" for {seconds:g} s")
            + " (Ctrl-C stops)"
        )
        if safe is not None:  # the loop stalls → every rod stops (issue: safety)
            watchdog = safe.watchdog(0.25)
        t_end = clock.now() + seconds
        next_view, next_report = clock.now(), clock.now() + 2.0
        while clock.now() < t_end:
            tick = loop.tick()
            if watchdog is not None:
                watchdog.kick()
            if viewer is not None and tick.time_s >= next_view:
                next_view = tick.time_s + 1 / 30
                viewer.show(
                    frames.grab().image if sim is None else sim.render(noise=False)[0],
                    loop.model.current,
                    tick,
                    args.rate_hz,
                )
            if tick.time_s >= next_report:
                next_report = tick.time_s + 2.0
                xy = (
                    "lost"
                    if tick.ball_xy_dw is None
                    else f"({tick.ball_xy_dw[0]:.3f}, {tick.ball_xy_dw[1]:.3f}) d_w"
                )
                say(
                    f"t={tick.time_s:.1f} s ball {xy}; model v{tick.model_version}; "
                    f"{1000 * loop.compute_s / max(loop.ticks, 1):.2f} ms per iteration"
                )
    except KeyboardInterrupt:
        say("stopped by Ctrl-C")
    finally:
        if watchdog is not None:
            watchdog.close()
        stop = getattr(rods, "stop", None)
        if stop is not None:
            stop()
        if recorder is not None:
            recorder.close()
        video = viewer.close() if viewer is not None else None
        if sim is not None:
            sim.close()
    if video:
        say(f"wrote the annotated view to {video}")
    if args.record is not None:
        say(f"recorded the session to {args.record} (calibrate it again with --recording)")
    return 0
