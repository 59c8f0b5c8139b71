"""``foosworld demo``: the main job, one simulated game from a cold start."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from foosworld.progress import stamped

NAME = "demo"
HELP = "one simulated game: calibrate from scratch, find the ball, defend shots, survive a camera bump"
DESCRIPTION = """\
Run the whole system on the built-in simulator, no hardware needed:

  1. calibrate the camera and the table from the invariants (no checkerboard),
  2. find the ball by its shape and learn its colour,
  3. align the rods with a still ball at six places (rod alignment error, cm),
  4. defend the scripted opponent's shots at our goal (3-6 m/s: straight, angled, bank,
     pull and push), with the camera knocked half-way,
  5. play a short game against the opponent (level 2, to 3 goals or 20 s of play) and
     show its statistics: goals, shots, saves, possession, heat map and shot map.

Writes OUT/demo.mp4 (annotated: ball, predicted foosmen, workspaces, rod commands),
OUT/summary.json, and OUT/pose-1.png .. pose-4.png (what the camera sees at the four
reference poses). Takes a couple of minutes on a laptop.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from foosworld.sim.poses import POSES
    from foosworld.sim.profiles import BUILTIN_TABLES

    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder (default out/)")
    parser.add_argument(
        "--table",
        default="eutaft",
        help=f"built-in table ({', '.join(BUILTIN_TABLES)}) or a profile TOML (default eutaft)",
    )
    parser.add_argument("--pose", type=int, choices=POSES, default=2, help="camera pose 1-4 (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0): same seed, same game")
    parser.add_argument("--shots", type=int, default=8, help="number of shots (default 8)")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="play loop rate (default 100)")
    parser.add_argument("--no-video", action="store_true", help="skip the video (faster)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def _render_poses(out: Path, table: str, say: Callable[[str], None]) -> list[Path]:
    import cv2

    from foosworld.sim.poses import POSES, reference_pose
    from foosworld.sim.profiles import load_profile
    from foosworld.sim.table import SimTable

    profile = load_profile(table)
    paths = []
    for pose in POSES:
        sim = SimTable(profile, reference_pose(pose, profile), seed=0)
        path = out / f"pose-{pose}.png"
        cv2.imwrite(str(path), sim.frames.grab().image)
        sim.close()
        paths.append(path)
    say(f"rendered the four reference poses: {', '.join(p.name for p in paths)}")
    return paths


def run(args: argparse.Namespace) -> int:
    from foosworld.experiments.game import GameSettings, play_game
    from foosworld.sim.options import settings_from_args

    if args.shots < 0:
        raise ValueError("--shots must be 0 or more")
    if not args.rate_hz > 0:
        raise ValueError("--rate-hz must be positive")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    say = stamped(quiet=args.json)

    _render_poses(out, args.table, say)
    cfg = settings_from_args(GameSettings, args, video=None if args.no_video else out / "demo.mp4")
    summary = play_game(cfg, say)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    if args.json:
        json.dump(summary, sys.stdout, indent=1)
        print()
        return 0
    a = summary["alignment_error_cm"]
    t_bump = summary["bump_recovered_s"]
    bump = "not recovered" if t_bump is None else f"recovered after {t_bump:.2f} s"
    print(f"""
Done in {summary["wall_s"]:.0f} s ({summary["simulated_s"]:.1f} s of simulated play).
  calibration  focal {summary["calibration_error"]["focal_rel"]:+.1%}, worst ratio \
{summary["calibration_error"]["ratios_max_abs"]:.4f} d_w, table length {
        summary["calibration_error"]["d_l_rel"]:+.2%}
  alignment    {a["mean"]:.2f} cm mean, {a["max"]:.2f} cm max (a straight hit needs < 1 cm)
  shots        {summary["blocked"]} of {summary["shots"]} blocked, {summary["goals_conceded"]} conceded, \
{summary["undecided"]} undecided
  camera bump  {bump}
  loop         {summary["loop_rate_hz"]:.0f} Hz: {
        summary["loop_compute_ms_per_tick"]:.2f} ms of our compute per \
iteration, + {summary["roi_grab_ms_per_tick"]:.2f} ms for the simulator to render each ROI
Look at:
  {out / "demo.mp4" if summary["video"] else "(no video)"}   the game, annotated
  {out / "summary.json"}   every number above
  {out}/pose-1.png .. pose-4.png   the four reference camera poses""")
    from foosworld.experiments.match import summary_text

    m = summary["match"]
    res = {
        **m,
        "finished": max(m["score"].values()) >= m["to"],
        "wall_s": summary["wall_s"],
        "video": summary["video"],
    }
    print(summary_text(res, out).replace(str(out / "match.json"), str(out / "summary.json")))
    return 0
