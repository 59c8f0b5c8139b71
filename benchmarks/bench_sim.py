"""Simulator speed: full-frame render, 96×96 ROI render, physics × real time (prints JSON).

Run: ``python benchmarks/bench_sim.py [--table eutaft] [--pose 1] [--repeats 20]``.
Timings are wall-clock medians on this machine; they are numbers to watch, not tests.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import numpy as np  # noqa: E402

from foosworld.sim.poses import reference_pose  # noqa: E402
from foosworld.sim.profiles import load_profile  # noqa: E402
from foosworld.sim.table import SimTable  # noqa: E402


def _median_ms(fn, repeats: int) -> float:  # type: ignore[no-untyped-def]
    fn()  # warm-up (GL init, texture upload, map build)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--table", default="eutaft")
    ap.add_argument("--pose", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    profile = load_profile(args.table)
    table = SimTable(profile, reference_pose(args.pose, profile), seed=0)
    W, H = table.camera.image_size_px
    uv_ball = table.camera.project(table.ball_xyz_dw()[None])[0]
    x0, y0 = int(uv_ball[0]) - 48, int(uv_ball[1]) - 48
    full_ms = _median_ms(table.frames.grab, args.repeats)
    labels_ms = _median_ms(table.labels, max(3, args.repeats // 4))
    roi_ms = _median_ms(lambda: table.frames.grab_roi(x0, y0, 96, 96), args.repeats * 5)
    roi_geoms = table._renderer.last_drawn_geoms if table._renderer else None
    # Physics: all controlled rods sweeping, ball rolling.
    table.place_ball((0.5, 0.4), (1.0, 0.6))
    for role in table.rods.roles:
        table.rods.drive(role, 0.5)
    sim_s = 2.0
    t0 = time.perf_counter()
    table.step(sim_s)
    wall_s = time.perf_counter() - t0
    result = {
        "table": profile.name,
        "pose": args.pose,
        "image_size_px": [W, H],
        "canvas_px": list(table._ensure_view().canvas_px),
        "full_frame_ms": round(full_ms, 2),
        "roi_96_ms": round(roi_ms, 2),
        "roi_geoms_drawn": roi_geoms,
        "labels_full_frame_ms": round(labels_ms, 2),
        "physics_timestep_ms": table.model.opt.timestep * 1e3,
        "physics_x_real_time": round(sim_s / wall_s, 1),
    }
    print(json.dumps(result, indent=2))
    table.close()


if __name__ == "__main__":
    main()
