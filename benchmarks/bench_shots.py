"""Shots at our goal: how many the player blocks, by pose, loop rate and shot speed.

Each configuration calibrates a fresh simulated table, then takes ``--shots`` shots from
the opponent's attack and midfield rods at a random point of our goal: the ball first rests
at the shooter's feet for ``--aim-s`` (as in a game, the player sees it coming), or with 0
appears already moving and must be found cold. Prints one line per
configuration and a JSON summary; asserts nothing.

    python benchmarks/bench_shots.py                       # poses 1 2 4, 100 and 500 Hz
    python benchmarks/bench_shots.py --poses 2 --rates 100 --shots 20
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np


def run(pose: int, rate_hz: float, speeds: tuple[float, float], n: int, seed: int, aim_s: float) -> dict:
    from foosworld.experiments.play_sim import new_session
    from foosworld.runtime.play import PlaySettings
    from foosworld.sim import scenarios

    s = new_session("eutaft", pose, seed, play=PlaySettings(rate_hz=rate_hz))
    rng = np.random.default_rng(seed)
    outcomes = [
        scenarios.shoot(s.sim, shot, s.loop.run, aim_s=aim_s, lose=s.loop.tracker.lose)
        for shot in scenarios.random_shots(s.sim, n, speeds, rng)
    ]
    s.sim.close()
    blocked = sum(o == "blocked" for o in outcomes)
    return {
        "pose": pose,
        "rate_hz": rate_hz,
        "speeds_m_s": list(speeds),
        "aim_s": aim_s,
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
    ap.add_argument(
        "--aim-s",
        type=float,
        nargs="+",
        default=[0.4, 0.0],
        help="how long the ball rests at the shooter's feet before the shot (0: it appears "
        "already moving and the player must find it cold); default both 0.4 and 0",
    )
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    results = []
    for aim_s in args.aim_s:
        for pose in args.poses:
            for rate in args.rates:
                for speeds in ((1.0, 3.0), (3.0, 6.0)):
                    lo, hi = speeds
                    what = f"aim {aim_s:.1f} s, pose {pose}, {rate:.0f} Hz, shots {lo:.0f}-{hi:.0f} m/s"
                    try:
                        r = run(pose, rate, speeds, args.shots, args.seed, aim_s)
                    except Exception as exc:  # a failed configuration is a result too
                        r = {"pose": pose, "rate_hz": rate, "speeds_m_s": [lo, hi], "failed": str(exc)[:200]}
                    results.append(r)
                    if "failed" in r:
                        print(f"{what}: FAILED {r['failed']}", flush=True)
                    else:
                        print(f"{what}: {r['blocked']}/{r['shots']} blocked", flush=True)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
