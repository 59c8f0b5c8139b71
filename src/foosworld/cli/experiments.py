"""``foosworld experiments``: re-run the original work's evaluation on the simulator."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

NAME = "experiments"
HELP = "re-run the original's evaluation on the simulator, or calibrate randomized worlds (generalize)"
DESCRIPTION = """\
Re-run the evaluation of the original work (METHOD §8) on the simulator and write a
report beside the original's numbers: focal length and λ per camera pose with an OpenCV
checkerboard baseline (Table III), EUTAFT ratios (IV), d_l/d_w (V), rod alignment (VI),
tables A, B, C (VII, VIII), and Figs 11-12.

  foosworld experiments paper --out results/           # full: 10 runs per pose on EUTAFT, 5 on A-C
  foosworld experiments paper --out /tmp/q --quick     # 2 runs per cell, a few minutes
  foosworld experiments paper --out results/ --jobs 8 --seed 100

Writes DIR/report.md, DIR/results.json (every number, with the command reproducing
each run alone) and DIR/*.png.
"""


GENERALIZE_DESCRIPTION = """\
Draw N random simulated worlds (tables, colours, light, people, camera effects, and a
camera anywhere above the table with a division, Brown-Conrady or fisheye lens), calibrate
each from a cold start and align the rods with a still ball, and judge both against the
simulator's truth. Each draw runs in its own process, limited to 60 s of CPU time.

  foosworld experiments generalize --n 20 --seed 0 --jobs 2 --out results/generalize
  foosworld experiments generalize --n 3 --seed 1 --json --out /tmp/g > g.json

Writes DIR/report.md, DIR/results.json and DIR/*.png; --json also prints the result
(summary: n, ok, flagged, out_of_bounds, failed, crash, confident_wrong; draws).
"""


def _experiment(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str, help_: str, description: str
) -> argparse.ArgumentParser:
    """One experiment's parser; its description (with examples) is printed as written."""
    return sub.add_parser(
        name, help=help_, description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    g = _experiment(
        sub,
        "generalize",
        "calibration on N randomized simulated worlds, judged by truth",
        GENERALIZE_DESCRIPTION,
    )
    g.add_argument("--n", type=int, required=True, help="number of worlds to draw")
    g.add_argument("--seed", type=int, default=0, help="seed of the grid (default 0)")
    g.add_argument("--jobs", type=int, default=1, help="draws run at once, one process each (default 1)")
    g.add_argument("--out", type=Path, required=True, help="directory for report.md, results.json, figures")
    g.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    g.add_argument("--cpu-limit-s", type=float, default=60.0, help=argparse.SUPPRESS)
    g.add_argument("--small", action="store_true", help=argparse.SUPPRESS)  # 720p cameras only (tests)
    p = _experiment(
        sub, "paper", "Tables III-VIII and Figs 11-12 of the original, on the simulator", DESCRIPTION
    )
    p.add_argument("--out", required=True, type=Path, help="directory for report.md, results.json, figures")
    p.add_argument(
        "--quick",
        action="store_true",
        help="2 runs per cell (EUTAFT; 1 on tables A-C), smaller checkerboard: a smoke test",
    )
    p.add_argument(
        "--jobs", type=int, default=os.cpu_count() or 1, help="worker processes (default: CPU count)"
    )
    p.add_argument(
        "--seed", type=int, default=0, help="first seed; run k of a cell uses seed + k (default 0)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    # restrictions for tests and debugging, not part of the evaluation
    p.add_argument(
        "--tables", nargs="+", default=None, choices=["eutaft", "a", "b", "c"], help=argparse.SUPPRESS
    )
    p.add_argument("--poses", nargs="+", type=int, default=None, choices=[1, 2, 3, 4], help=argparse.SUPPRESS)
    p.add_argument("--runs", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--no-checkerboard", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--no-alignment", action="store_true", help=argparse.SUPPRESS)
    p.add_argument(
        "--from-results",
        type=Path,
        default=None,
        help="re-write the report from an earlier results.json without re-running",
    )
    q = _experiment(
        sub,
        "shots",
        "shots at our goal with the opponent active: ours beside no-move and oracle baselines",
        SHOTS_DESCRIPTION,
    )
    q.add_argument("--pose", type=int, default=2, choices=[1, 2, 3, 4], help="camera pose (default 2)")
    q.add_argument("--table", default="eutaft", help="table profile (default eutaft)")
    q.add_argument("--speed", default="3-6", help="shot speed band LO-HI in m/s (default 3-6)")
    q.add_argument("--n", type=int, default=50, help="number of shots (default 50)")
    q.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    q.add_argument("--rate-hz", type=float, default=100.0, help="play loop rate (default 100)")
    q.add_argument(
        "--rod-limits",
        default="real",
        help="slide limits of the rods: 'real' (1.0 m/s, 4 m/s², a real table's motors), "
        "'fast' (2 m/s, 30 m/s², the simulator's old drives) or SPEED,ACCEL (default real)",
    )
    q.add_argument("--opponent-level", type=int, default=2, choices=[1, 2, 3], help="how its rods defend")
    q.add_argument("--json", action="store_true", help="print the result as JSON (with every shot)")
    parser.set_defaults(_parser=parser)


SHOTS_DESCRIPTION = """\
Shots from the scripted opponent's attack and midfield rods at our goal (straight, angled,
bank, pull and push shots, all aimed inside the goal mouth), while its other rods defend.
Each shot is played from the same state three times: by our player (camera and encoders
only), by rods that never move, and by an oracle that knows the ball's true path and moves
our rods within the same limits. Outcomes: blocked, goal or undecided; rates with a 95 %
Wilson interval. A player that fails to start blocks nothing.

  foosworld experiments shots --pose 2 --speed 3-6 --n 50 --json
"""


def _band(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(p) for p in text.split("-"))
    except ValueError:
        raise ValueError(f"--speed {text!r}: write LO-HI in m/s, e.g. 3-6") from None
    if not 0 < lo <= hi:
        raise ValueError(f"--speed {text!r}: need 0 < LO <= HI")
    return lo, hi


def run_shots_cli(args: argparse.Namespace) -> int:
    import json

    from foosworld.control.limits import parse_limits
    from foosworld.experiments.shots import ShotsConfig, run_shots

    if args.n < 1:
        raise ValueError(f"--n must be at least 1, got {args.n}")
    if not args.rate_hz > 0:
        raise ValueError("--rate-hz must be positive")
    cfg = ShotsConfig(
        table=args.table,
        pose=args.pose,
        speeds_m_s=_band(args.speed),
        n=args.n,
        seed=args.seed,
        rate_hz=args.rate_hz,
        limits=parse_limits(args.rod_limits),
        opponent_level=args.opponent_level,
    )
    say = (lambda m: print(m, file=sys.stderr, flush=True)) if not args.json else (lambda m: None)
    res = run_shots(cfg, say)
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    b = res["baselines"]
    lo, hi = res["ci95"]
    print(
        f"{res['shots']} shots at {args.speed} m/s, pose {args.pose}, {args.rate_hz:.0f} Hz: "
        f"ours {res['blocked']} blocked, {res['goal']} goals, {res['undecided']} undecided "
        f"({res['blocked_rate']:.0%}, 95 % {lo:.0%}-{hi:.0%}); no_move {b['no_move']['blocked']} blocked; "
        f"oracle {b['oracle']['blocked']} blocked"
        + (f"; FAILED START: {res['failed_start']}" if res["failed_start"] else "")
    )
    return 0


def _run_generalize(args: argparse.Namespace) -> int:
    import json

    from foosworld.experiments.generalize import failure_messages, run_grid, write_report

    if args.n < 1 or args.jobs < 1:
        raise ValueError(f"--n and --jobs must be at least 1 (got {args.n}, {args.jobs})")
    command = "foosworld " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else ""
    if not command.startswith("foosworld experiments generalize"):
        command = f"foosworld experiments generalize --n {args.n} --seed {args.seed} --jobs {args.jobs}"
    result = run_grid(
        args.n,
        args.seed,
        args.jobs,
        cpu_limit_s=args.cpu_limit_s,
        small=args.small,
        log=lambda m: print(m, file=sys.stderr, flush=True),
    )
    paths = write_report(result, args.out, command)
    if args.json:
        json.dump({k: result[k] for k in ("summary", "draws")}, sys.stdout, indent=1)
        print()
    else:
        s = result["summary"]
        print(", ".join(f"{k} {v}" for k, v in s.items()) + f"; wrote {paths['report']}")
        for msg, k in failure_messages(result)[:8]:
            print(f"  {k}x {msg}")
    return 0


def run(args: argparse.Namespace) -> int:
    if getattr(args, "experiment", None) == "shots":
        return run_shots_cli(args)
    if getattr(args, "experiment", None) == "generalize":
        return _run_generalize(args)
    if getattr(args, "experiment", None) != "paper":
        args._parser.print_help()
        return 0
    from foosworld.experiments.paper import PaperConfig, rebuild, run_paper
    from foosworld.experiments.report import write_report

    if args.from_results is not None:
        import json

        if not args.from_results.is_file():
            raise FileNotFoundError(f"--from-results {args.from_results}: no such file")
        pr = rebuild(json.loads(args.from_results.read_text()))
        paths = write_report(pr, args.out)
        print(f"re-wrote {paths['report']} from {len(pr.runs)} runs in {args.from_results}")
        return 0

    if args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    if args.runs is not None and args.runs < 1:
        raise ValueError(f"--runs must be at least 1, got {args.runs}")
    cfg = PaperConfig.make(
        quick=args.quick,
        seed=args.seed,
        tables=args.tables,
        poses=args.poses,
        runs=args.runs,
        checkerboard=not args.no_checkerboard,
        alignment=not args.no_alignment,
    )
    command = "foosworld " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else "foosworld"
    if not command.startswith("foosworld experiments"):
        command = (
            "foosworld experiments paper --out "
            + shlex.quote(str(args.out))
            + (" --quick" if args.quick else "")
            + f" --jobs {args.jobs} --seed {args.seed}"
        )
    pr = run_paper(
        cfg,
        args.jobs,
        command=command,
        progress=not args.no_progress,
        log=lambda m: print(m, file=sys.stderr, flush=True),
    )
    paths = write_report(pr, args.out)
    n_fail = sum(1 for r in pr.runs if "failed" in r or "alignment_failed" in r)
    print(
        f"{len(pr.runs)} runs ({n_fail} failed) in {pr.elapsed_s:.0f} s; wrote {paths['report']}, "
        f"{paths['results']} and {len(paths) - 2} figure(s)"
    )
    if pr.pending:
        print("pending: " + ", ".join(pr.pending))
    return 0
