"""``foosworld experiments``: re-run the original work's evaluation on the simulator."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

NAME = "experiments"
HELP = "re-run the original's evaluation (Tables III-VIII, Figs 11-12) on the simulator"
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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    p = sub.add_parser(
        "paper",
        help="Tables III-VIII and Figs 11-12 of the original, on the simulator",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
    parser.set_defaults(_parser=parser)


def run(args: argparse.Namespace) -> int:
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
