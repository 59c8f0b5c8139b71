"""Shots at our goal: how many the player blocks, by pose, loop rate and shot speed.

Each configuration calibrates a fresh simulated table, then takes ``--shots`` shots from
the opponent's attack and midfield rods at a random point of our goal. Prints one line per
configuration and a JSON summary; asserts nothing.

    python benchmarks/bench_shots.py                       # poses 1 2 4, 100 and 500 Hz
    python benchmarks/bench_shots.py --poses 2 --rates 100 --shots 20
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np


def run(pose: int, rate_hz: float, speeds: tuple[float, float], n: int, seed: int) -> dict:
    from foosworld.experiments.play_sim import new_session
    from foosworld.runtime.play import PlaySettings
    from foosworld.sim import scenarios

    s = new_session("eutaft", pose, seed, play=PlaySettings(rate_hz=rate_hz))
    rng = np.random.default_rng(seed)
    outcomes = []
    for shot in scenarios.random_shots(s.sim, n, speeds, rng):
        scenarios.lift_opponents(s.sim)
        s.sim.place_ball(shot.start_xy_dw, shot.velocity_m_s(s.sim))
        s.loop.tracker.lose()
        t0, out = s.sim.time_s, None
        while out is None:
            s.loop.run(0.02)
            out = scenarios.shot_outcome(s.sim, t0)
        outcomes.append(out)
    s.sim.close()
    blocked = sum(o == "blocked" for o in outcomes)
    return {
        "pose": pose,
        "rate_hz": rate_hz,
        "speeds_m_s": list(speeds),
        "shots": n,
        "blocked": blocked,
        "blocked_frac": blocked / max(n, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--poses", nargs="+", type=int, default=[1, 2, 4])
    ap.add_argument("--rates", nargs="+", type=float, default=[100.0, 500.0])
    ap.add_argument("--shots", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    results = []
    for pose in args.poses:
        for rate in args.rates:
            for speeds in ((1.0, 3.0), (3.0, 6.0)):
                try:
                    r = run(pose, rate, speeds, args.shots, args.seed)
                except Exception as exc:  # a failed configuration is a result too
                    r = {"pose": pose, "rate_hz": rate, "speeds_m_s": list(speeds), "failed": str(exc)[:200]}
                results.append(r)
                if "failed" in r:
                    print(f"pose {pose} {rate:.0f} Hz {speeds} m/s: FAILED {r['failed']}", flush=True)
                else:
                    print(
                        f"pose {pose} {rate:.0f} Hz shots {speeds[0]:.0f}-{speeds[1]:.0f} m/s: "
                        f"{r['blocked']}/{r['shots']} blocked",
                        flush=True,
                    )
    print(json.dumps(results))


if __name__ == "__main__":
    main()
