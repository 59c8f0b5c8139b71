"""Calibration accuracy and compute time over tables × poses × seeds (issue: calibration).

Prints one line per run and a summary table against the acceptance bounds; ``--json``
writes every run. Numbers, not assertions: the tests check a representative subset.

    python benchmarks/bench_calibration.py                  # full grid: 4 tables × 4 poses × 5 seeds
    python benchmarks/bench_calibration.py --tables eutaft --poses 2 4 --seeds 0 1
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

BOUNDS = {"focal_rel": 0.03, "lambda_rel": 0.05, "ratios_max_abs": 0.004, "d_l_rel": 0.01}


def one(job: tuple[str, int, int, str, bool, str]) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from foosworld.calibration.pipeline import CalibrationSettings
    from foosworld.experiments.sim_calibration import run
    from foosworld.sim.profiles import load_profile

    table, pose, seed, light, refine, colour = job
    profile = load_profile(table)
    # the original's protocol (README's claims): the principal point known at the image centre,
    # as the reference cameras have it
    settings = CalibrationSettings(layout=profile.layout, refine=refine, principal_point_std_frac=0.0)
    try:
        r = run(
            profile,
            pose=pose,
            seed=seed,
            light=light,
            settings=settings,
            team_colour=profile.colors["controlled"] if colour == "given" else None,
        )
    except Exception as exc:  # a failed run is a result too
        return {
            "table": table,
            "pose": pose,
            "seed": seed,
            "light": light,
            "failed": f"{type(exc).__name__}: {exc}",
        }
    return r


def verdict(r: dict) -> str:
    if "failed" in r:
        return "FAILED"
    e, est = r["error"], r["estimate"]
    bad = []
    if est["focal_observable"]:
        if abs(e["focal_rel"]) > BOUNDS["focal_rel"]:
            bad.append("f")
    elif r["pose"] in (2, 4):
        bad.append("f-unobservable")
    for k in ("lambda_rel", "d_l_rel"):
        if abs(e[k]) > BOUNDS[k]:
            bad.append(k.split("_")[0])
    bad += [k for k, v in e["ratios"].items() if abs(v) > BOUNDS["ratios_max_abs"]]
    return "ok" if not bad else "OUT:" + ",".join(bad)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tables", nargs="+", default=["eutaft", "a", "b", "c"])
    ap.add_argument("--poses", nargs="+", type=int, default=[1, 2, 3, 4])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--light", default="bright", choices=["bright", "dim"])
    ap.add_argument(
        "--refine",
        action="store_true",
        help="add the joint least-squares refinement (METHOD §8 Beyond; off by default)",
    )
    ap.add_argument(
        "--colour",
        default="motion",
        choices=["motion", "given"],
        help="learn the team colour from motion (default) or give the profile's",
    )
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", type=Path, help="write every run to this file")
    args = ap.parse_args()
    jobs = [
        (t, p, s, args.light, args.refine, args.colour)
        for t in args.tables
        for p in args.poses
        for s in args.seeds
    ]
    results = []
    import multiprocessing  # spawn: a fork would inherit GL contexts and renderer threads

    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        for r in pool.map(one, jobs):
            results.append(r)
            if "failed" in r:
                print(f"{r['table']:>6} pose {r['pose']} seed {r['seed']}: {r['failed']}", flush=True)
                continue
            e, est = r["error"], r["estimate"]
            print(
                f"{r['table']:>6} pose {r['pose']} seed {r['seed']}: f {est['focal_px']:7.1f} "
                f"({e['focal_rel']:+.2%}{'' if est['focal_observable'] else ' unobservable'}) "
                f"λ {e['lambda_rel']:+.2%} ratios {e['ratios_max_abs']:.4f} d_l {e['d_l_rel']:+.2%} "
                f"reproj {e['reprojection_px']:.2f}px compute {r['timing_s']['compute']:.2f}s "
                f"({r['timing_s'].get('compute_cpu', float('nan')):.2f}s CPU)  {verdict(r)}",
                flush=True,
            )
    ok = sum(verdict(r) == "ok" for r in results)
    print(f"\n{ok}/{len(results)} runs within the bounds {BOUNDS} (poses 1 and 3 may report f unobservable)")
    computes = [r["timing_s"]["compute"] for r in results if "timing_s" in r]
    cpus = [r["timing_s"]["compute_cpu"] for r in results if "compute_cpu" in r.get("timing_s", {})]
    if computes:
        mean = sum(computes) / len(computes)
        print(f"calibration compute: mean {mean:.2f} s, max {max(computes):.2f} s (wall)")
    if cpus:
        mean = sum(cpus) / len(cpus)
        print(f"calibration compute CPU: mean {mean:.2f} s, max {max(cpus):.2f} s (all threads)")
    # the machine may be shared: at a load above its cores, times are upper bounds (CPU the fairer)
    load = os.getloadavg()
    print(f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
