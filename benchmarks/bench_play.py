"""Play-loop speed on a calibrated simulated table (issue: play). Prints JSON; asserts nothing.

* ``loop_iteration_ms``: one whole iteration of the play loop — ball in the ROI, table
  coordinates, rod decisions and commands — without the time the simulator needs to render
  the ROI (``roi_render_ms``, which on hardware is the camera's transfer) or to step physics.
* ``world_model_check_ms``: one world-model check (detect the 11 foosmen, compare, PnP).
* ``ball_roi_track_ms``: the ball tracker's work per ROI frame.

    python benchmarks/bench_play.py [--rate-hz 100] [--seconds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from foosworld.experiments.play_sim import new_session, new_sim
    from foosworld.runtime.play import PlaySettings
    from foosworld.runtime.update import check_model
    from foosworld.sim import scenarios

    s = new_session(new_sim("eutaft", 2, 0), play=PlaySettings(rate_hz=args.rate_hz))
    sb = scenarios.static_ball_positions(s.sim)[1]
    s.sim.place_ball(sb.xy_dw, (0.0, 0.4))  # rolling slowly along Y: the rods keep working
    s.loop.tracker.lose()
    s.loop.run(0.5)
    c0, g0, n0 = s.loop.compute_s, s.loop.grab_s, s.loop.ticks
    track = []
    orig_update = s.loop.tracker.update

    def timed_update(frame):  # type: ignore[no-untyped-def]
        t = time.perf_counter()
        out = orig_update(frame)
        track.append(time.perf_counter() - t)
        return out

    s.loop.tracker.update = timed_update  # type: ignore[method-assign]
    s.loop.run(args.seconds)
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
    print(
        json.dumps(
            {
                "rate_hz": args.rate_hz,
                "iterations": n,
                "loop_iteration_ms": ms((s.loop.compute_s - c0) / n),
                "roi_render_ms": ms((s.loop.grab_s - g0) / n),
                "ball_roi_track_ms_median": ms(np.median(track)),
                "ball_roi_track_ms_p95": ms(np.percentile(track, 95)),
                "world_model_check_ms_median": ms(np.median(checks)),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
