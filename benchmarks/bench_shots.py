"""Shots at our goal, scored honestly: ours beside the no-move and oracle baselines (issue 13).

One calibration per (pose, rate, rod limits); every speed band is then shot on it with
``--n`` on-target shots from the active scripted opponent (see
``foosworld.experiments.shots``). Prints one line per configuration and, at the end, the
JSON of every configuration (without the per-shot lists unless ``--shots-json``); asserts nothing.

    python benchmarks/bench_shots.py                                   # poses 1 2 4, 100 Hz, real limits
    python benchmarks/bench_shots.py --poses 2 --rates 500 --n 20
    python benchmarks/bench_shots.py --limits real fast
    python benchmarks/bench_shots.py --poses 2 --attack 30    # our strikes at its goal instead
"""

from __future__ import annotations

import argparse
import json
import os

BANDS = ((1.0, 3.0), (3.0, 6.0), (6.0, 10.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--poses", nargs="+", type=int, default=[1, 2, 4])
    ap.add_argument("--rates", nargs="+", type=float, default=[100.0])
    ap.add_argument("--limits", nargs="+", default=["real"], help="'real', 'fast' or SPEED,ACCEL")
    ap.add_argument("--bands", nargs="+", default=[f"{lo:g}-{hi:g}" for lo, hi in BANDS])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--shots-json", action="store_true", help="keep every shot in the JSON")
    ap.add_argument(
        "--attack",
        type=int,
        default=0,
        metavar="N",
        help="instead: N of our strikes at still balls in our attack's window (aimed, then the plain kick)",
    )
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.attack:
        attack(args)
        return
    from foosworld.control.limits import parse_limits
    from foosworld.experiments.shots import ShotsConfig, run_bands

    bands = [tuple(float(v) for v in b.split("-")) for b in args.bands]
    results = []
    for limits in args.limits:
        for pose in args.poses:
            for rate in args.rates:
                cfg = ShotsConfig(
                    pose=pose, n=args.n, seed=args.seed, rate_hz=rate, limits=parse_limits(limits)
                )
                for r in run_bands(cfg, bands):  # type: ignore[arg-type]
                    b = r["baselines"]
                    lo, hi = r["ci95"]
                    print(
                        f"limits {limits}, pose {pose}, {rate:.0f} Hz, {r['config']['speeds_m_s']} m/s: "
                        f"ours {r['blocked']}/{r['shots']} ({r['blocked_rate']:.0%}, {lo:.0%}-{hi:.0%}) "
                        f"goal {r['goal']} undecided {r['undecided']}; no_move {b['no_move']['blocked']}; "
                        f"oracle {b['oracle']['blocked']}"
                        + (f"; FAILED START {r['failed_start']}" if r["failed_start"] else ""),
                        flush=True,
                    )
                    if not args.shots_json:
                        r.pop("shot_list")
                    results.append(r)
    print(json.dumps(results))


def attack(args: argparse.Namespace) -> None:
    """Our strikes at the opponent's goal (issue 13, point 4): aimed and plain, on the same balls."""
    from foosworld.experiments.shots import AttackConfig, run_attacks

    results = []
    for pose in args.poses:
        for strike in (True, False):
            cfg = AttackConfig(pose=pose, n=args.attack, seed=args.seed, strike=strike)
            r = run_attacks(cfg)
            lo, hi = r["ci95"]
            print(
                f"pose {pose}, {'aimed' if strike else 'plain kick'}: goal {r['goal']}/{r['trials']} "
                f"({r['goal_rate']:.0%}, {lo:.0%}-{hi:.0%}), conceded {r['conceded']}, "
                f"undecided {r['undecided']}; ball found {r['found']}, aimed strikes {r['aimed']}",
                flush=True,
            )
            if not args.shots_json:
                r.pop("trial_list")
            results.append(r)
    print(json.dumps(results))


if __name__ == "__main__":
    main()
