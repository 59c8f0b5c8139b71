"""``foosworld play``: the player on a table — a real one, or the simulator."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from foosworld.progress import stamped

if TYPE_CHECKING:
    from typing import Any

    import numpy as np

    from foosworld.calibration.pipeline import CalibrationResult
    from foosworld.runtime.play import Tick
    from foosworld.sim.table import SimTable
    from foosworld.world import WorldModel

NAME = "play"
HELP = "calibrate, find the ball and play: on a real camera and motor drivers, or on the simulator"
DESCRIPTION = """\
Run the whole player: calibrate from scratch (the rods sweep wall to wall), find the
ball by its shape, then track it and move the rods, checking the world model
in the background and re-estimating it when the camera is bumped. Stop with Ctrl-C:
the motors are stopped on any exit.

  foosworld play --camera SRC --rods serial:PORT|sim|none [--record DIR] [--view]

--camera is what sees the table, --rods what moves its rods; the two must be one table:

  --camera 0 --rods serial:/dev/ttyUSB0   a real camera and real motor drivers
  --rods sim  (or --sim)                  the built-in simulator is camera and rods
                                          (--camera sim, or no --camera); --table,
                                          --pose and --seed choose the scene
  --camera 0 --rods none --calibration DIR
                                          vision only: no motors, the ball is tracked
                                          with the world model calibrated offline from
                                          DIR, a recording of a calibration on this
                                          table with this camera (--record of
                                          `foosworld calibrate` or `foosworld play`)

The simulated rods cannot move the foosmen a real camera sees (and a simulated camera
cannot see real rods), so --rods sim goes only with --camera sim.

Examples:

  foosworld play --camera 0 --rods serial:/dev/ttyUSB0 --view
  foosworld play --camera 0 --rods serial:/dev/ttyUSB0 --record session/
  foosworld play --camera 0 --rods none --calibration session/   # nothing moves
  foosworld play --rods sim --seconds 10 --view                  # writes out/play.mp4

--view shows the live overlay (rods, predicted foosmen, workspaces, ball and track, frame
rate) in a window where a display exists, else writes an annotated video to --out.
See docs/hardware.md for connecting a camera and motor drivers.
"""

SIM = "sim"
LOOP_WATCHDOG_S = 0.25  # the play loop must kick the watchdog this often
NO_FRAME_TICKS = 100  # iterations in a row without a frame: the camera is gone, stop
REPEAT_WINDOW_S = 10.0  # a warning repeated within this long is counted, not printed again


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--camera",
        metavar="SRC",
        help="device index, video file, image folder, GStreamer pipeline, URL, or sim (docs/hardware.md)",
    )
    parser.add_argument(
        "--rods",
        metavar="SPEC",
        default=None,
        help="serial:PORT[@BAUD] (motor drivers), sim (the simulator; with --camera sim or no "
        "--camera) or none (vision only, with --calibration)",
    )
    parser.add_argument(
        "--sim", action="store_true", help="play on the built-in simulator (the same as --rods sim)"
    )
    parser.add_argument(
        "--calibration",
        type=Path,
        metavar="DIR",
        help="with --rods none: calibrate offline from this recording instead of sweeping the rods",
    )
    parser.add_argument("--table", default="eutaft", help="simulated table (with --rods sim)")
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
    parser.add_argument(
        "--opponent-level",
        type=int,
        default=2,
        choices=(0, 1, 2, 3),
        help="with --rods sim: the scripted opponent's level (0: its rods stand still; default 2)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the session's statistics as JSON at the end"
    )
    parser.add_argument(
        "--rerun", type=Path, metavar="FILE.rrd", help="log frames, ball track and rods for the rerun viewer"
    )


def resolve_sources(args: argparse.Namespace) -> tuple[str, str]:
    """``(camera, rods)`` specs from ``--camera``, ``--rods`` and ``--sim``; ValueError saying why not."""
    camera, rods = args.camera, args.rods
    if args.sim:
        if camera not in (None, SIM) or rods not in (None, SIM):
            raise ValueError(
                "--sim is the simulator as camera and rods; drop --camera and --rods, or leave out "
                "--sim to play on real parts"
            )
        camera = rods = SIM
    if rods is not None and rods.strip().lower() == SIM:
        rods = SIM
        camera = SIM if camera is None else camera
        if camera.strip().lower() != SIM:
            raise ValueError(
                f"--rods sim moves the simulator's rods, which cannot move the foosmen camera "
                f"{camera!r} sees (calibration would wait for foosmen that never move); use "
                "--rods serial:PORT for motor drivers, --rods none --calibration DIR to track "
                "without motors, or --rods sim without --camera to play the whole simulator"
            )
        camera = SIM
    if camera is None:
        raise ValueError(
            "say what to play on: --camera SRC --rods serial:PORT|none, or --rods sim (the simulator)"
        )
    if rods is None:
        raise ValueError(
            f"--camera {camera} needs --rods: serial:PORT for motor drivers, or none (vision only, "
            "with --calibration DIR); see docs/hardware.md"
        )
    if camera.strip().lower() == SIM and rods != SIM:
        raise ValueError(
            f"--camera sim sees only the simulator's rods, not --rods {rods}: use --rods sim "
            "(or a real --camera with your motor drivers)"
        )
    vision_only = rods.strip().lower() == "none"
    if vision_only and args.calibration is None:
        raise ValueError(
            "--rods none cannot calibrate (the rods must sweep wall to wall): give --calibration "
            "DIR, a recording of a calibration on this table (made with --record)"
        )
    if args.calibration is not None and not vision_only:
        raise ValueError("--calibration DIR is for --rods none; with motors, play calibrates afresh")
    if args.calibration is not None and not args.calibration.is_dir():
        raise FileNotFoundError(f"--calibration {args.calibration}: no such folder")
    return camera, rods


class _Repeats(logging.Filter):
    """Lets a warning through once per ``window_s``; its repeats are counted, not printed.

    A camera that is gone makes the loop skip a frame each iteration (and the ball tracker
    say so too) until the loop gives up: one line each says it, the count says how often.
    "The same" is the same message template from the same logger, whatever its numbers.
    """

    def __init__(self, window_s: float = REPEAT_WINDOW_S) -> None:
        super().__init__()
        self.window_s = window_s
        self._shown: dict[tuple[str, str], float] = {}  # (logger, template) → when last shown
        self.hidden: dict[tuple[str, str], int] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return True
        key = (record.name, str(record.msg))
        last = self._shown.get(key)
        if last is not None and record.created - last < self.window_s:
            self.hidden[key] = self.hidden.get(key, 0) + 1
            return False
        self._shown[key] = record.created
        n = self.hidden.pop(key, 0)
        if n:
            record.msg = f"{record.msg} (and {n} more like it)"
        return True

    def summary(self) -> list[str]:
        """One line per warning that was repeated and not shown since."""
        out = [
            f"(and {n} more warning(s) like '{template.split('%')[0].rstrip(' (:=')}…')"
            for (_, template), n in self.hidden.items()
        ]
        self.hidden.clear()
        return out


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
        self.track: list[np.ndarray] = []
        self.next_s = 0.0

    def show(self, image: np.ndarray, world: WorldModel, tick: Tick, fps: float) -> None:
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
    camera, rods_spec = resolve_sources(args)
    if args.rerun is not None:
        from foosworld.rerun_log import check_available

        check_available()  # before calibrating: say now that the extra is missing
    if not args.rate_hz > 0:
        raise ValueError("--rate-hz must be positive")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for noisy in ("OpenGL", "OpenGL.acceleratesupport"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    repeats = _Repeats()
    handlers = list(logging.getLogger().handlers)
    for h in handlers:
        h.addFilter(repeats)
    try:
        return _run(args, camera, rods_spec, repeats)
    finally:
        for h in handlers:
            h.removeFilter(repeats)


def _run(args: argparse.Namespace, camera: str, rods_spec: str, repeats: _Repeats) -> int:
    from foosworld.calibration.pipeline import CalibrationSettings, calibrate
    from foosworld.hardware.safety import QUIET_STOP_S, shut_down
    from foosworld.interfaces import Clock, FrameSource, Rods
    from foosworld.runtime.play import PlaySettings
    from foosworld.runtime.session import start_play

    say = stamped()

    settings = CalibrationSettings(
        focal_px=args.known_focal_px, team_colour=None if args.team_color == "auto" else args.team_color
    )
    frames: FrameSource
    rods: Rods
    clock: Clock
    recorder = sim = safe = watchdog = calib = loop = None
    seen = 0
    track_t: list[float] = []
    track_xy: list = []  # type: ignore[type-arg]
    game = rr = None
    if camera == SIM:
        from foosworld.sim.poses import reference_pose
        from foosworld.sim.profiles import load_profile
        from foosworld.sim.table import SimTable

        profile = load_profile(args.table)
        sim = SimTable(profile, reference_pose(args.pose, profile), seed=args.seed)
        frames, rods, clock = sim.frames, sim.rods, sim.clock
        seconds = 10.0 if args.seconds is None else args.seconds
        threaded = False
    else:
        from foosworld.hardware import SafeRods, open_camera, open_rods
        from foosworld.interfaces import WallClock

        if args.calibration is not None:  # before opening anything: it takes a few seconds
            from foosworld.recording import Replay

            say(f"calibrating offline from the recording {args.calibration}")
            rep = Replay(args.calibration)
            calib = calibrate(
                rep.frames, rep.rods, rep.clock, settings, progress=lambda m: say(f"calibrate: {m}")
            )
        clock = WallClock()
        frames = open_camera(camera, clock=clock)
        if calib is not None and tuple(frames.image_size_px) != tuple(calib.world.camera.image_size_px):
            raise ValueError(
                f"camera {camera} gives {frames.image_size_px[0]}×{frames.image_size_px[1]} px frames "
                f"but the recording {args.calibration} was made at "
                f"{calib.world.camera.image_size_px[0]}×{calib.world.camera.image_size_px[1]} px: "
                "use the camera (and resolution) the recording was made with"
            )
        rods = safe = SafeRods(open_rods(rods_spec, clock=clock), clock)
        # until the loop runs, the rods stop whenever the host goes quiet (a camera that hangs
        # mid-sweep); the next command goes through
        watchdog = safe.watchdog(QUIET_STOP_S, kick_on_calls=True)
        seconds = args.seconds if args.seconds is not None else float("inf")
        threaded = True
    if args.record is not None:
        from foosworld.recording import Recorder

        try:
            recorder = Recorder(args.record, frames, rods, clock)
        except FileExistsError:
            shut_down(watchdog, rods, safe, None, sim)
            raise ValueError(f"--record {args.record}: the folder is not empty; choose a new one") from None
        assert recorder.rods is not None  # given rods, it records them
        frames, rods, clock = recorder.frames, recorder.rods, recorder.clock
    viewer = _Viewer(args.out) if args.view else None
    video = None
    try:
        if calib is None:
            calib = calibrate(frames, rods, clock, settings, progress=lambda m: say(f"calibrate: {m}"))
        if sim is not None:  # someone drops the ball in
            sim.place_ball((3.6 * calib.world.ratios.d_r, 0.4), (-0.8, 0.3))
            sim.step(0.05)
        loop, ident = start_play(
            frames, rods, clock, calib, PlaySettings(rate_hz=args.rate_hz), threaded_update=threaded
        )
        if args.calibration is not None:
            # the model check predicts the foosmen from the encoders, and there are none
            loop.updater = None
            say("vision only: nothing moves, and the world model is not re-checked (no encoders)")
        say(
            f"ball found at ({ident.uv_px[0]:.0f}, {ident.uv_px[1]:.0f}) px; playing at {args.rate_hz:.0f} Hz"
            + ("" if seconds == float("inf") else f" for {seconds:g} s")
            + " (Ctrl-C stops)"
        )
        if safe is not None:  # the loop stalls → every rod stops (issue: safety)
            watchdog = safe.watchdog(LOOP_WATCHDOG_S)
        t_play = clock.now()  # progress lines give the time into play, not the clock's reading
        t_end = t_play + seconds
        next_view, next_report = t_play, t_play + 2.0
        game = _SimGame(sim, args.opponent_level, args.seed) if sim is not None else None
        if args.rerun is not None:
            from foosworld.rerun_log import RerunLog

            rr = RerunLog(args.rerun)
        missed_in_a_row = 0
        while clock.now() < t_end:
            n_missed = loop.frame_errors
            tick = loop.tick()
            if watchdog is not None:
                watchdog.kick()
            missed_in_a_row = missed_in_a_row + 1 if loop.frame_errors > n_missed else 0
            if missed_in_a_row >= NO_FRAME_TICKS:  # a camera that is gone (or a video at its end)
                frames.grab()  # raises the camera's own FrameError, which says why
                missed_in_a_row = 0
            seen += bool(tick.ball.visible)
            track_t.append(tick.time_s)
            track_xy.append(tick.ball_xy_dw if tick.ball_xy_dw is not None else (float("nan"),) * 2)
            if game is not None and game.step():
                loop.tracker.lose()  # the referee put the ball back in play: look for it
                track_t.append(tick.time_s)
                track_xy.append((float("nan"),) * 2)
            if rr is not None:
                rr.log_tick(tick, loop.model.current, frames if sim is None else None, sim)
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
                    f"{tick.time_s - t_play:.1f} s into play: ball {xy}; model v{tick.model_version}; "
                    f"{1000 * loop.compute_s / max(loop.ticks, 1):.2f} ms per iteration"
                )
    except KeyboardInterrupt:
        say("stopped by Ctrl-C")
    finally:
        for line in repeats.summary():
            say(line)
        if loop is not None:
            say(
                f"{loop.ticks} iterations: ball seen in {seen}, {loop.frame_errors} frames missed; "
                "the motors are stopped"
            )
        stats = None
        if calib is not None and track_t:
            stats = _session_stats(track_t, track_xy, calib, game, args.out)
        if rr is not None:
            rr.close()
        failed = shut_down(watchdog, rods, safe, recorder, sim)
        video = viewer.close() if viewer is not None else None
    if failed:
        print(f"foosworld play: error: {failed}", file=sys.stderr)
        return 2
    if stats is not None:
        if args.json:
            import json

            out = {"iterations": loop.ticks if loop else 0, "ball_seen": seen, "stats": stats}
            if game is not None:
                out["score"] = dict(game.ref.score)
            print(json.dumps(out, indent=1))
        else:
            g = stats["goals"]
            say(
                f"goals: us {g['ours']}, opponent {g['opponent']}; shots: us "
                f"{stats['shots_per_team']['ours']}, opponent {stats['shots_per_team']['opponent']}; "
                f"heat map {stats.get('heat_map')}"
            )
    if video:
        say(f"wrote the annotated view to {video}")
    if recorder is not None:
        dropped = (
            f" ({recorder.n_dropped} frames dropped: the disk was too slow)" if recorder.n_dropped else ""
        )
        say(f"recorded the session to {args.record}{dropped} (calibrate it again with --recording)")
    return 0


class _SimGame:
    """On the simulator: the scripted opponent plays, and a referee keeps the ball in play."""

    def __init__(self, sim: SimTable, opponent_level: int, seed: int) -> None:
        import numpy as np

        from foosworld.experiments.match import Referee
        from foosworld.sim.opponent import Opponent, level

        self.sim = sim
        self.opp = Opponent(sim, level(opponent_level), attacks=True) if opponent_level > 0 else None
        self.ref = Referee(sim, np.random.default_rng(seed), {"ours": 0, "opponent": 0}, [], t0_s=0.0)
        self.next_s = sim.time_s

    def step(self) -> bool:
        """The opponent's move (every 10 ms) and the referee's call; True when the ball was put back."""
        if self.opp is not None and self.sim.time_s >= self.next_s:
            self.opp.act()
            self.next_s = self.sim.time_s + 0.01
        return self.ref.check() is not None


def _session_stats(
    track_t: list[float],
    track_xy: list[Any],
    calib: CalibrationResult,
    game: _SimGame | None,
    out: Path,
) -> dict[str, Any]:
    """Match-style statistics of the session from the player's own ball track (d_w)."""
    import numpy as np

    from foosworld.stats import Field, game_stats

    w = calib.world
    fld = Field(w.ratios, 64.0 if game is None else game.sim.profile.width_cm, w.layout, w.ball_radius_dw)
    goals = list(game.ref.goals) if game is not None else None
    return game_stats(np.array(track_t), np.array(track_xy, float), fld, goals, out)
