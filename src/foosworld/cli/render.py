"""``foosworld render``: one simulated camera frame (and optionally its ground truth)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "render"
HELP = "render a simulated frame of a table to a PNG (and its ground truth to JSON)"
DESCRIPTION = """\
Render what the camera sees of a simulated football table, lens distortion and
sensor noise included. Examples:

  foosworld render --table eutaft --pose 2 --out frame.png --truth truth.json
  foosworld render --table a --eye 0.5,0.1,-1.3 --look-at 0.55,0.32,0 --out a.png
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from foosworld.sim.options import add_scene_arguments

    add_scene_arguments(parser)
    parser.add_argument("--out", required=True, type=Path, help="PNG file to write")
    parser.add_argument("--truth", type=Path, default=None, help="also write the ground truth as JSON")


def run(args: argparse.Namespace) -> int:
    import cv2

    from foosworld.sim.options import scene_from_args

    table = scene_from_args(args)
    try:
        frame = table.frames.grab()
        if not args.out.parent.exists():
            raise FileNotFoundError(f"--out {args.out}: directory {args.out.parent} does not exist")
        if not cv2.imwrite(str(args.out), frame.image):
            raise ValueError(f"--out {args.out}: could not write the image (use a .png name)")
        print(f"wrote {args.out} ({frame.image.shape[1]}x{frame.image.shape[0]})")
        if args.truth is not None:
            args.truth.write_text(json.dumps(table.truth(), indent=2))
            print(f"wrote {args.truth}")
    finally:
        table.close()
    return 0
