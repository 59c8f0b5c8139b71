"""Ball vision speed and accuracy (METHOD §5, §7): prints one JSON object.

* ``roi_tracking_ms``: per-frame cost of :meth:`BallTracker.update` on an ROI (the grab
  excluded: frames are pre-cropped), median and 95th percentile over a moving-ball path.
* ``naive_full_frame_threshold_ms``: the naive alternative, HSV conversion + colour
  threshold of the whole frame, per frame; ``speedup_roi_vs_naive`` is their ratio.
* ``full_frame_search_ms``: colour search for the ball over a whole frame (what a lost
  ball costs without the tile scan).
* ``identification_ms``: first-time identification by shape (k-means, Canny, …).
* accuracy on the same path: ``tracking_error_px`` when fully visible.

The tracker runs with the play loop's settings (``runtime.session.play_tracker_config``:
the ROI allows the fastest ball of play); ``--max-speed-diameters-s`` overrides its speed
limit (the tracker's own default is 180).

Usage: ``python benchmarks/bench_ball.py [--size 1080x1440] [--frames 200]``.
Numbers only; tests never assert times (STYLE §12).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from foosworld.interfaces import Frame
from foosworld.runtime.session import play_tracker_config
from foosworld.vision.ball.identify import identify_ball
from foosworld.vision.ball.measure import full_frame_search
from foosworld.vision.ball.tracker import BallTracker

# The synthetic painters are test support: they live with the tests that use them.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "vision"))
from ball_synthetic import SyntheticRenderer, SyntheticTable, default_camera  # noqa: E402


def _stats_ms(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e3
    return {"median": round(float(np.median(a)), 4), "p95": round(float(np.percentile(a, 95)), 4)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="1080x1440", help="frame W×H")
    ap.add_argument("--pose", default="oblique")
    ap.add_argument("--color", default="#ff7f00")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--max-speed-diameters-s", type=float, default=None, help="default: the play loop's")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    cv2.setNumThreads(1)

    cam = default_camera(args.pose, (w, h))
    r = SyntheticRenderer(cam, SyntheticTable(ball_color=args.color), seed=0)
    # ~2 m/s diagonal path (64 cm table): 3.1 d_w/s.
    n = args.frames
    dt = 1.0 / args.rate_hz
    p0, p1 = np.array([0.3, 0.15]), np.array([1.4, 0.85])
    step = 3.1 * dt / np.linalg.norm(p1 - p0)
    phase = (np.arange(n) * step) % 2.0
    path = [p0 + (p1 - p0) * (ph if ph <= 1.0 else 2.0 - ph) for ph in phase]  # back and forth
    images = [r.render(p) for p in path]
    poly = r.field_polygon_px()

    t0 = time.perf_counter()
    ident = identify_ball(images[0], poly, 1.1 * r.ball_radius_px(path[0]))
    t_ident = time.perf_counter() - t0
    ident_err = float(np.linalg.norm(ident.uv_px - r.ball_px(path[0])))
    idents = []
    for k in range(1, 4):
        t0 = time.perf_counter()
        identify_ball(images[k * 7], poly, 1.1 * r.ball_radius_px(path[k * 7]))
        idents.append(time.perf_counter() - t0)

    config = play_tracker_config()
    if args.max_speed_diameters_s is not None:
        config = replace(config, max_speed_diameters_s=args.max_speed_diameters_s)
    tracker = BallTracker.from_identification(ident, poly, (w, h), timestamp_s=0.0, config=config)
    cost, err, roi_area, states, cost_whole = [], [], [], [], []
    for i in range(1, n):
        x0, y0, rw, rh = tracker.next_roi()
        frame = Frame(images[i][y0 : y0 + rh, x0 : x0 + rw], i * dt, (x0, y0, rw, rh), i)
        t0 = time.perf_counter()
        ob = tracker.update(frame)
        cost.append(time.perf_counter() - t0)
        roi_area.append(rw * rh)
        states.append(ob.state.value)
        if ob.state.value == "tracking" and not ob.partial:
            cost_whole.append(cost[-1])
        if ob.visible and r.ball_visibility(path[i]) > 0.999:
            err.append(float(np.linalg.norm(ob.uv_px - r.ball_px(path[i]))))

    naive = []
    for i in range(1, min(n, 60)):
        t0 = time.perf_counter()
        hsv = cv2.cvtColor(images[i], cv2.COLOR_BGR2HSV)
        ident.colour.mask_hsv(hsv)
        naive.append(time.perf_counter() - t0)

    full = []
    for i in range(1, min(n, 30)):
        t0 = time.perf_counter()
        full_frame_search(images[i], ident.colour, ident.radius_px)
        full.append(time.perf_counter() - t0)

    roi_ms = _stats_ms(cost)
    naive_ms = _stats_ms(naive)
    out = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "opencv": cv2.__version__},
        "frame_px": [w, h],
        "pose": args.pose,
        "ball_color": args.color,
        "ball_radius_px": round(ident.radius_px, 2),
        "rate_hz": args.rate_hz,
        "max_speed_diameters_s": config.max_speed_diameters_s,
        "roi_tracking_ms": roi_ms,
        "roi_tracking_whole_ball_ms": _stats_ms(cost_whole),
        "roi_mean_side_px": round(float(np.sqrt(np.mean(roi_area))), 1),
        "states": {k: states.count(k) for k in sorted(set(states))},
        "naive_full_frame_threshold_ms": naive_ms,
        "speedup_roi_vs_naive": round(naive_ms["median"] / max(roi_ms["median"], 1e-9), 1),
        "full_frame_search_ms": _stats_ms(full),
        "identification_ms": _stats_ms([t_ident, *idents]),
        "identification_error_px": round(ident_err, 3),
        "tracking_error_px": {
            "n": len(err),
            "mean": round(float(np.mean(err)), 3),
            "p95": round(float(np.percentile(err, 95)), 3),
            "max": round(float(np.max(err)), 3),
        },
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
