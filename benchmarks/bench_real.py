"""``foosworld track`` on real footage (issue #12): prints one line per clip and a JSON summary.

Per clip (``*.mp4`` with ``*.labels.json`` beside it, as in ``../shared/real``):

* frames with both teams and all 8 rods found, of all frames;
* frames with the whole field in view;
* the ball within 10 px of the label, of the labelled frames; balls reported where
  none is labelled, of those frames;
* seconds of initialisation (reading, camera motion, rods, λ, teams per segment, and each
  segment's sampling grid, colour tables and ball background and colour: everything
  before the per-frame pass; wall clock and CPU) and ms per frame of tracking (the per-frame
  pass: men read along the rod lines, the ball; decoding excluded), wall clock and CPU, over the frames
  tracked (those with the field in view: the others cost nothing).

Usage: ``python benchmarks/bench_real.py [DIR]`` (default ``../shared/real`` relative to
the repository root). When DIR is missing it says so and exits 0. Numbers only; tests
never assert times (STYLE §12).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from foosworld.offline.track import TrackSettings, track_video

DEFAULT_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "real"


def _labels(video: Path) -> list[dict[str, Any]] | None:
    lab = video.with_suffix(".labels.json")
    if not lab.exists():
        return None
    frames: list[dict[str, Any]] = json.loads(lab.read_text())["frames"]
    return frames


def bench_clip(video: Path) -> dict[str, Any]:
    res = track_video(video, TrackSettings())
    frames = res.frames
    n = len(frames)
    both = sum(f.teams_found == 2 and f.rods_found == 8 for f in frames)
    in_view = sum(f.in_view for f in frames)
    out: dict[str, Any] = {
        "clip": video.name,
        "frames": n,
        "both_teams_and_8_rods": both,
        "in_view": in_view,
    }
    labels = _labels(video)
    if labels is not None:
        by_index = {f.index: f for f in frames}
        lab_n = hit = none_n = false = 0
        for lab in labels:
            ft = by_index.get(int(lab["index"]))
            if ft is None:
                continue
            if lab.get("ball_px") is not None:
                lab_n += 1
                if ft.ball_px is not None and np.hypot(*(np.asarray(ft.ball_px) - lab["ball_px"])) <= 10.0:
                    hit += 1
            else:
                none_n += 1
                false += ft.ball_px is not None
        out.update(ball_within_10px=hit, labelled=lab_n, ball_where_none=false, unlabelled=none_n)
    t = res.timing_s
    scene_t = res.scene.timing_s if res.scene is not None else {}
    init_s = float(sum(scene_t.get(k, 0.0) for k in ("read_and_motion", "segments", "frames_init")))
    cpu_keys = ("read_and_motion_cpu", "segments_cpu", "frames_init_cpu")
    init_cpu_s = float(sum(scene_t.get(k, 0.0) for k in cpu_keys))
    out["init_s"] = round(init_s, 2)
    out["init_cpu_s"] = round(init_cpu_s, 2)
    out["init_ms_per_frame"] = round(1000 * init_s / max(n, 1), 1)
    out["tracking_ms_per_frame"] = round(float(scene_t.get("frames_per_frame_ms", float("nan"))), 1)
    out["tracking_cpu_ms_per_frame"] = round(float(scene_t.get("frames_cpu_per_frame_ms", float("nan"))), 1)
    out["frames_tracked"] = int(scene_t.get("frames_tracked", 0))
    out["total_s"] = t.get("total")
    return out


def main(argv: list[str]) -> int:
    folder = Path(argv[0]) if argv else DEFAULT_DIR
    if not folder.is_dir():
        print(f"bench_real: no real footage at {folder} (give a folder of *.mp4 clips); nothing to measure")
        return 0
    clips = sorted(folder.glob("*.mp4"))
    if not clips:
        print(f"bench_real: no *.mp4 clips in {folder}; nothing to measure")
        return 0
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"bench_real: load average {load} on {os.cpu_count()} cores", flush=True)
    rows = []
    for clip in clips:
        r = bench_clip(clip)
        rows.append(r)
        ball = "no labels"
        if "labelled" in r:
            ball = f"ball {r['ball_within_10px']}/{r['labelled']} within 10 px, "
            ball += f"{r['ball_where_none']}/{r['unlabelled']} where none labelled"
        n = r["frames"]
        print(
            f"{r['clip']}: both teams + 8 rods {r['both_teams_and_8_rods']}/{n}, in view {r['in_view']}/{n}; "
            f"{ball}; init {r['init_s']} s ({r['init_cpu_s']} CPU; {r['init_ms_per_frame']} ms/frame), "
            f"tracking {r['tracking_ms_per_frame']} ms/frame ({r['tracking_cpu_ms_per_frame']} CPU) "
            f"over the {r['frames_tracked']} frames tracked",
            flush=True,
        )
    # the machine may be shared: its load at the end too (timings at load are upper bounds)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"bench_real: load average {load} at the end", flush=True)
    print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
