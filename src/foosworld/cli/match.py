"""``foosworld match``: a whole game on the simulator against the scripted opponent."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from foosworld.progress import stamped

NAME = "match"
HELP = "a whole game on the simulator against the scripted opponent: score, statistics, video"
DESCRIPTION = """\
Calibrate a simulated table from scratch, then play a game against the scripted
opponent: kick-off from the centre spot, goals, the ball put back in play (after a goal
towards the team that conceded, and whenever it is dead or leaves the field), until one
team has --to goals (or --max-s of simulated time have passed).

Opponent levels (its shot speed band; how its rods defend):
  1   1-3 m/s; sees the ball 0.15 s late, goes where the ball is, no cover
  2   3-6 m/s; 0.03 s late, goes where the ball will cross, covers the goal
  3   6-10 m/s; no delay, predicts, covers

  foosworld match --sim --to 5 --opponent-level 2 --seed 0 --out out/match
  foosworld match --sim --to 3 --json > match.json

Writes OUT/match.mp4 (annotated, with the score), OUT/heatmap.png and OUT/shotmap.png.
--json prints score {ours, opponent} and stats (goals, shots with time, team, speed in
km/h and outcome, saves, possession per team and per third, the map files).
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from foosworld.sim.poses import POSES

    parser.add_argument(
        "--sim", action="store_true", help="on the built-in simulator (the only table so far)"
    )
    parser.add_argument("--to", type=int, default=5, help="goals to win (default 5)")
    parser.add_argument("--opponent-level", type=int, default=2, choices=(1, 2, 3), help="default 2")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0): same seed, same game")
    parser.add_argument("--table", default="eutaft", help="table profile (default eutaft)")
    parser.add_argument("--pose", type=int, choices=POSES, default=2, help="camera pose 1-4 (default 2)")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="play loop rate (default 100)")
    parser.add_argument(
        "--rod-limits", default="real", help="'real' (1 m/s, 4 m/s²), 'fast' (2 m/s, 30 m/s²) or SPEED,ACCEL"
    )
    parser.add_argument("--max-s", type=float, default=600.0, help="simulated seconds at most (default 600)")
    parser.add_argument("--out", type=Path, default=Path("out/match"), help="folder for video and maps")
    parser.add_argument("--no-video", action="store_true", help="skip the video (faster)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--rerun", type=Path, metavar="FILE.rrd", help="a recording for the rerun viewer")


def run(args: argparse.Namespace) -> int:
    from foosworld.control.limits import parse_limits
    from foosworld.experiments.match import MatchSettings, play_match
    from foosworld.sim.options import settings_from_args

    if not args.sim:
        raise ValueError("match needs --sim: a game against the scripted opponent runs on the simulator")
    if args.to < 1:
        raise ValueError(f"--to must be at least 1, got {args.to}")
    if not args.rate_hz > 0 or not args.max_s > 0:
        raise ValueError("--rate-hz and --max-s must be positive")
    if args.rerun is not None:
        from foosworld.rerun_log import check_available

        check_available()
    say = stamped(quiet=args.json)

    cfg = settings_from_args(
        MatchSettings, args, limits=parse_limits(args.rod_limits), video=not args.no_video
    )
    res = play_match(cfg, say)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "match.json").write_text(json.dumps(res, indent=1))
    if args.json:
        json.dump(res, sys.stdout, indent=1)
        print()
        return 0
    from foosworld.experiments.match import summary_text

    print(summary_text(res, args.out))
    return 0
