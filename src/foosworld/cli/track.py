"""``foosworld track VIDEO``: the ball in table coordinates from any video of a table, no motors."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from foosworld.progress import stamped

if TYPE_CHECKING:
    import numpy as np

NAME = "track"
HELP = "find rods, foosmen and ball in a video of any table (no motors) and write per-frame ball positions"
DESCRIPTION = """\
Analyse a recorded video of a football table, with no motors and no encoders:

  1. estimate the lens distortion from curved straight edges (eq. 6),
  2. find both teams by their motion and the 1-2-3-5-5-3-2-1 layout (invariants),
  3. identify the rods and foosmen in every frame,
  4. take the positions where each rod was seen at its walls as the L and R images,
     and estimate the topology ratios, d_l, the focal length (if the view allows) and
     the camera pose from them (eq. 7-16),
  5. find the ball by its shape, track it by colour, and give its table position
     (X, Y in units of the table width d_w) in every frame where it is seen.

What the video does not allow (no encoders; f in a view with too little perspective;
a rod that never reached a wall) is listed under "not estimated", with the reason.
Progress goes to stderr; --json prints the result on stdout.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("video", type=Path, help="video file (.mp4, .avi, ...)")
    parser.add_argument(
        "--team-color",
        default="auto",
        help="controlled team's colour '#rrggbb', or 'auto' (default): find both teams by motion",
    )
    parser.add_argument(
        "--controlled-side",
        choices=("left", "right", "top", "bottom"),
        default=None,
        help="the goal (as seen in the image) the controlled team defends",
    )
    parser.add_argument("--out", type=Path, default=None, help="write the annotated video here (.mp4)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    parser.add_argument("--focal-px", type=float, default=None, help="known focal length in pixels")
    parser.add_argument("--fps", type=float, default=None, help="frame rate, if the file does not say")
    parser.add_argument(
        "--out-scale", type=float, default=1.0, help="size of the annotated video over the input (default 1)"
    )


def run(args: argparse.Namespace) -> int:
    from foosworld.offline.track import FrameTrack, TrackSettings, track_video
    from foosworld.world import WorldModel

    colour = None if str(args.team_color).lower() == "auto" else str(args.team_color)
    if args.focal_px is not None and not args.focal_px > 0:
        raise ValueError("--focal-px must be positive")
    if not args.out_scale > 0:
        raise ValueError("--out-scale must be positive")
    if args.out is not None:
        _check_out(Path(args.out))
    say = stamped(stream=sys.stderr)

    writer = None
    on_frame = None
    if args.out is not None:
        from foosworld.offline.annotate import Annotator
        from foosworld.viz import VideoWriter

        annotate = Annotator(scale=args.out_scale)

        def on_frame(image: np.ndarray, ft: FrameTrack, world: WorldModel | None) -> None:
            nonlocal writer
            if writer is None:
                writer = VideoWriter(args.out, fps=fps)
            try:
                writer.write(annotate(image, ft, world))
            except (OSError, RuntimeError) as exc:  # a full disk, a path ffmpeg refuses
                raise ValueError(f"could not write the annotated video to {args.out}: {exc}") from exc

    fps = args.fps or _file_fps(args.video)
    settings = TrackSettings(
        team_colour=colour, controlled_side=args.controlled_side, focal_px=args.focal_px, fps=args.fps
    )
    try:
        result = track_video(args.video, settings, say, on_frame)
    finally:
        if writer is not None:
            writer.close()
    out = result.to_json()
    if args.json:
        json.dump(out, sys.stdout)
        print()
        return 0
    seen = sum(f["ball_xy_dw"] is not None for f in out["frames"])
    r = out["ratios"]
    if r is None:  # no one model for the video: what each stable segment gave
        _print_segments(result.video, out)
        if args.out is not None and writer is not None:
            print(f"  annotated video: {writer.path}")
        return 0
    focal = f"{out['focal_px']:.0f} px" if out["focal_px"] else "not estimated"
    strokes = f"k {r['s_k']:.3f} d {r['s_d']:.3f} m {r['s_m']:.3f} a {r['s_a']:.3f}"
    print(f"""
{result.video}: {len(out["frames"])} frames, {out["rods_found"]} rods found
  teams        ours {out["controlled_color"]} (defends the {out["controlled_side"]} goal), \
opponent {out["opponent_color"] or "not found"}
  lens         lambda {out["lambda"]:.3g} px^-2
  focal        {focal} ({out["focal_used"]})
  table        d_l/d_w {r["d_l"]:.3f}; strokes {strokes}
  ball         seen in {seen} of {len(out["frames"])} frames
  not estimated: {", ".join(out["not_estimated"]) or "nothing"}""")
    for note in out["notes"]:
        print(f"  note: {note}")
    if args.out is not None and writer is not None:
        print(f"  annotated video: {writer.path}")
    return 0


VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v")


def _check_out(out: Path) -> None:
    """Refuse an ``--out`` that cannot be a video file before the analysis starts."""
    if out.is_dir():
        raise ValueError(
            f"--out {out} is a folder: give the annotated video's file name, "
            f"e.g. --out {out / 'annotated.mp4'}"
        )
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(
            f"--out {out}: give a video file name ending in {', '.join(VIDEO_SUFFIXES)} "
            f"(e.g. {out.with_suffix('.mp4')})"
        )
    folder = next((p for p in out.parents if p.exists()), Path("."))
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise ValueError(f"--out {out}: cannot write in {folder}")


def _print_segments(video: str, out: dict) -> None:  # type: ignore[type-arg]
    """Per segment: frames, whether the field is in view, λ, the model or why not."""
    n_ball = sum(f["ball_px"] is not None for f in out["frames"])
    print(f"\n{video}: {len(out['frames'])} frames, ball seen in {n_ball}; {len(out['segments'])} segment(s)")
    for seg in out["segments"]:
        a, b = seg["frames"]
        head = f"  segment {seg['index']} (frames {a}-{b - 1}): "
        if not seg["in_view"]:
            print(head + f"field not wholly in view ({seg['reason']})")
            continue
        lam = f"lambda {seg['lambda']:.3g}" + (f" ± {seg['lambda_std']:.2g}" if seg["lambda_std"] else "")
        teams = ", ".join(seg["team_colors"] or [])
        d_l = (
            f"d_l/d_w {seg['d_l']:.3f} ± {seg['d_l_std'] or float('nan'):.3f}"
            if seg["d_l"] is not None
            else ""
        )
        ratios = ", ".join(f"{k} {v:.3f}" for k, v in (seg["ratios"] or {}).items())
        print(head + f"teams {teams}; {lam}; {d_l or 'd_l not estimated'}; {ratios or 'no ratios'}")
        for key in ("d_l", "pose"):
            if key in seg["not_estimated"]:
                print(f"    {key} not estimated: {seg['not_estimated'][key]}")
    for note in out["notes"]:
        print(f"  note: {note}")


def _file_fps(path: Path) -> float:
    from foosworld.offline.video import VideoFrames

    return VideoFrames(path).fps
