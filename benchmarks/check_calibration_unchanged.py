"""Does a refactor leave calibration's numbers alone? (issue 10, acceptance "behaviour unchanged")

Runs ``foosworld calibrate --sim --json`` for every table × pose (seed 0, each run in its
own process, as a user would) and either records the estimates or compares them with a
recording: every number of ``estimate`` (f, λ, ratios, pose, ...) must match to a relative
1e-9 (an absolute 1e-12 near zero), every string exactly. Prints one row per run and exits
non-zero on any mismatch or failed run.

    python benchmarks/check_calibration_unchanged.py --record /work/baseline_calib.json
    python benchmarks/check_calibration_unchanged.py --compare /work/baseline_calib.json
    python benchmarks/check_calibration_unchanged.py --compare FILE --tables a --poses 3
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

REL_TOL = 1e-9
ABS_TOL = 1e-12


def calibrate(table: str, pose: int, seed: int) -> dict[str, Any]:
    """One ``foosworld calibrate --sim --json`` run: its estimate and notes, or its failure."""
    cmd = [
        sys.executable,
        "-m",
        "foosworld.cli",
        "calibrate",
        "--sim",
        "--table",
        table,
        "--pose",
        str(pose),
        "--seed",
        str(seed),
        "--json",
    ]
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        return {"failed": f"exit {proc.returncode}: {tail}"}
    out = json.loads(proc.stdout)
    return {"estimate": out["estimate"], "error": out["error"], "notes": out["notes"]}


def differences(before: Any, after: Any, path: str = "") -> list[tuple[str, Any, Any, float]]:
    """Leaves that differ: (path, before, after, relative difference; inf for a changed kind)."""
    if isinstance(before, dict) and isinstance(after, dict):
        out = []
        for k in sorted(set(before) | set(after)):
            out += differences(before.get(k), after.get(k), f"{path}.{k}" if path else k)
        return out
    if isinstance(before, list) and isinstance(after, list) and len(before) == len(after):
        out = []
        for i, (b, a) in enumerate(zip(before, after, strict=True)):
            out += differences(b, a, f"{path}[{i}]")
        return out
    numbers = (int, float)
    if (
        isinstance(before, numbers)
        and isinstance(after, numbers)
        and not isinstance(before, bool)
        and not isinstance(after, bool)
    ):
        d = abs(float(after) - float(before))
        scale = max(abs(float(before)), abs(float(after)))
        if d <= ABS_TOL or d <= REL_TOL * scale:
            return []
        return [(path, before, after, d / scale if scale > 0 else math.inf)]
    return [] if before == after else [(path, before, after, math.inf)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--record", type=Path, metavar="FILE", help="write the estimates to FILE")
    mode.add_argument("--compare", type=Path, metavar="FILE", help="compare with the estimates in FILE")
    ap.add_argument("--tables", nargs="+", default=["eutaft", "a"])
    ap.add_argument("--poses", nargs="+", type=int, default=[1, 2, 3, 4])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    baseline: dict[str, Any] = {}
    if args.compare is not None:
        if not args.compare.is_file():
            print(f"--compare {args.compare}: no such file (record one first with --record)", file=sys.stderr)
            return 2
        baseline = json.loads(args.compare.read_text())
    runs: dict[str, Any] = {}
    bad = 0
    print(f"{'run':<16} {'f (px)':>10} {'λ (1e-9)':>10} {'s_m/d_w':>9}  result")
    for table in args.tables:
        for pose in args.poses:
            key = f"{table}/pose{pose}/seed{args.seed}"
            r = runs[key] = calibrate(table, pose, args.seed)
            if "failed" in r:
                row = f"{key:<16} {'':>10} {'':>10} {'':>9}  FAILED {r['failed']}"
            else:
                est = r["estimate"]
                row = (
                    f"{key:<16} {est['focal_px']:>10.3f} {est['lambda'] * 1e9:>10.3f} "
                    f"{est['ratios']['s_m']:>9.5f}  "
                )
            if args.compare is not None:
                if key not in baseline:
                    row += "  (not in the recording)"
                    bad += 1
                else:
                    diff = differences(baseline[key], r)
                    # timings and notes' wording are not estimates: only estimate/error/failed count
                    diff = [d for d in diff if not d[0].startswith("notes")]
                    if diff:
                        bad += 1
                        row += f"  DIFFERS in {len(diff)} values"
                        for path, b, a, rel in diff[:12]:
                            row += f"\n      {path}: {b!r} -> {a!r} (rel {rel:.2e})"
                    else:
                        row += "  same"
                    if baseline[key].get("notes") != r.get("notes"):
                        row += "\n      notes changed: " + json.dumps(
                            {"before": baseline[key].get("notes"), "after": r.get("notes")}
                        )
            elif "failed" in r:
                bad += 1
            print(row, flush=True)
    if args.record is not None:
        args.record.write_text(json.dumps(runs, indent=1))
        print(f"recorded {len(runs)} runs to {args.record}")
    if bad:
        print(f"{bad} of {len(runs)} runs differ or failed", file=sys.stderr)
        return 1
    print(f"all {len(runs)} runs {'match' if args.compare else 'recorded'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
