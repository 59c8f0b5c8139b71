"""Play-loop speed on a calibrated simulated table (issue: play). Prints JSON; asserts nothing.

* ``loop_iteration_ms``: one whole iteration of the play loop — ball in the ROI, table
  coordinates, rod decisions and commands — without the time the simulator needs to render
  the ROI (``roi_render_ms``, which on hardware is the camera's transfer) or to step physics,
  mean and median over the iterations.
* ``world_model_update_ms_per_iteration``: the world-model checks the simulator's updater
  runs in the loop's thread (one every 0.5 s), spread over the iterations; on hardware they
  run beside the loop (``ThreadedUpdater``), so they are not in ``loop_iteration_ms``.
* ``stages_ms_median``: where an iteration's time goes (the ROI's choice, the ball in it,
  its table position and filter, the rods' decisions, the encoders and commands).
* ``world_model_check_ms``: one world-model check (detect the 11 foosmen, compare, PnP).
* ``ball_roi_track_ms``: the ball tracker's work per ROI frame.

OpenCV runs in one thread (``--cv-threads``, as ``bench_ball.py``): on ROI-sized images
its worker threads cost more to wake than they save, and on a shared machine they queue.

    python benchmarks/bench_play.py [--rate-hz 100] [--seconds 2] [--cv-threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def _timed(spent: dict[str, float], stage: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn``, adding its wall time (s) to ``spent[stage]`` at every call."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        out = fn(*args, **kwargs)
        spent[stage] += time.perf_counter() - t
        return out

    return wrapper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--cv-threads", type=int, default=1, help="cv2.setNumThreads (0: OpenCV's default)")
    args = ap.parse_args()
    import cv2

    if args.cv_threads > 0:
        cv2.setNumThreads(args.cv_threads)
    os.environ.setdefault("MUJOCO_GL", "egl")
    import foosworld.runtime.play as play
    from foosworld.experiments.play_sim import new_session, new_sim
    from foosworld.runtime.update import check_model
    from foosworld.sim import scenarios

    s = new_session(new_sim("eutaft", 2, 0), play=play.PlaySettings(rate_hz=args.rate_hz))
    sb = scenarios.static_ball_positions(s.sim)[1]
    s.sim.place_ball(sb.xy_dw, (0.0, 0.4))  # rolling slowly along Y: the rods keep working
    s.loop.tracker.lose()
    s.loop.run(0.5)
    c0, g0, u0, n0 = s.loop.compute_s, s.loop.grab_s, s.loop.update_s, s.loop.ticks
    # Per iteration: the loop's own time and each stage's (wall s).
    names = ("roi_choice", "ball_roi_track", "ball_table_and_filter", "rod_decisions", "rod_io")
    spent = dict.fromkeys(names, 0.0)
    loop, tracker, rods = s.loop, s.loop.tracker, s.loop.rods
    tracker.next_roi = _timed(spent, "roi_choice", tracker.next_roi)  # type: ignore[method-assign]
    tracker.update = _timed(spent, "ball_roi_track", tracker.update)  # type: ignore[method-assign]
    loop._ball_state = _timed(spent, "ball_table_and_filter", loop._ball_state)  # type: ignore[method-assign]
    respond = play.respond
    play.respond = _timed(spent, "rod_decisions", respond)  # type: ignore[assignment]
    for name in ("read_encoders", "move_to", "set_angle"):
        setattr(rods, name, _timed(spent, "rod_io", getattr(rods, name)))
    per_tick: list[float] = []
    stages: dict[str, list[float]] = {k: [] for k in names}
    last = [s.loop.compute_s]

    def on_tick(_tick: object) -> None:
        per_tick.append(s.loop.compute_s - last[0])
        last[0] = s.loop.compute_s
        for k in names:
            stages[k].append(spent[k])
            spent[k] = 0.0

    try:
        s.loop.run(args.seconds, on_tick=on_tick)
    finally:
        play.respond = respond
    n = s.loop.ticks - n0
    world = s.loop.model.current
    image = s.sim.frames.grab().image
    alphas = s.loop.encoders.alphas(s.sim.rods.read_encoders())
    checks = []
    for _ in range(10):
        t = time.perf_counter()
        check_model(world, image, alphas, s.loop.updater.detect, s.loop.updater.settings)
        checks.append(time.perf_counter() - t)
    ms = lambda x: round(1000 * float(x), 3)  # noqa: E731
    track = stages["ball_roi_track"]
    print(
        json.dumps(
            {
                "rate_hz": args.rate_hz,
                "cv_threads": cv2.getNumThreads(),
                "iterations": n,
                "loop_iteration_ms": ms((s.loop.compute_s - c0) / n),
                "loop_iteration_ms_median": ms(np.median(per_tick)),
                "loop_iteration_ms_p95": ms(np.percentile(per_tick, 95)),
                "world_model_update_ms_per_iteration": ms((s.loop.update_s - u0) / n),
                "roi_render_ms": ms((s.loop.grab_s - g0) / n),
                "stages_ms_median": {k: ms(np.median(v)) for k, v in stages.items()},
                "ball_roi_track_ms_median": ms(np.median(track)),
                "ball_roi_track_ms_p95": ms(np.percentile(track, 95)),
                "world_model_check_ms_median": ms(np.median(checks)),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
