"""Recorder cost on the calling thread, and frames dropped at 100 Hz (prints JSON).

A camera that delivers a canned frame (one simulator render, 1080 × 1440 px with sensor noise)
at ``--rate-hz`` is read through a :class:`Recorder` by a loop paced like the play loop:

* ``call_ms``: wall time of ``grab()`` / ``grab_roi()`` on the calling thread, with recording
  off and on (median, p95, max; "off" is the canned camera's own copy of the frame), and
  ``recorder_overhead_ms_median``, their difference — what a control loop pays for recording;
* ``sync_write_ms``: encoding + writing one image on the caller, as the recorder did before
  the writer thread (median), for comparison;
* ``full_frames_at_rate``: every tick a full frame (the worst case): frames written, dropped,
  the writer's sustained rate;
* ``play_pattern``: every tick a 96 × 96 ROI plus encoders and a command, a full frame at
  2 Hz (what ``foosworld play --record`` does): frames dropped (expected: none).

Usage: ``python benchmarks/bench_recording.py [--seconds 2] [--rate-hz 100] [--format png]``.
Numbers only; tests never assert times (STYLE §12).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from foosworld.hardware import NoRods  # noqa: E402
from foosworld.interfaces import Frame, WallClock, crop_frame  # noqa: E402
from foosworld.recording import Recorder  # noqa: E402


def _canned_image(seed: int) -> np.ndarray:
    """A realistic frame (the simulator at pose 2), else textured noise of the same size."""
    try:
        from foosworld.sim.poses import reference_pose
        from foosworld.sim.profiles import load_profile
        from foosworld.sim.table import SimTable

        p = load_profile("eutaft")
        sim = SimTable(p, reference_pose(2, p), seed=seed)
        try:
            return sim.render()[0]
        finally:
            sim.close()
    except Exception:  # no MuJoCo/GL: smooth noise compresses like a photo, roughly
        rng = np.random.default_rng(seed)
        small = rng.integers(0, 256, (135, 180, 3), dtype=np.uint8)
        return cv2.resize(small, (1440, 1080), interpolation=cv2.INTER_CUBIC)


class CannedCamera:
    """Hands out copies of one image, stamped with the wall clock (no waiting)."""

    def __init__(self, image: np.ndarray, clock: WallClock) -> None:
        self.image, self.clock, self.n = image, clock, 0

    @property
    def image_size_px(self) -> tuple[int, int]:
        return (self.image.shape[1], self.image.shape[0])

    def grab(self) -> Frame:
        self.n += 1
        return Frame(self.image.copy(), self.clock.now(), (0, 0, *self.image_size_px), self.n)

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        return crop_frame(self.grab(), x0, y0, w, h)


def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e3
    return {
        k: round(float(f(a)), 4)
        for k, f in (("median", np.median), ("p95", lambda x: np.percentile(x, 95)), ("max", np.max))
    }


def _paced(n: int, period_s: float, body) -> list[float]:  # type: ignore[no-untyped-def]
    """Run ``body(i)`` n times at a fixed rate; wall time of each call."""
    costs = []
    t_next = time.perf_counter()
    for i in range(n):
        t0 = time.perf_counter()
        body(i)
        costs.append(time.perf_counter() - t0)
        t_next += period_s
        time.sleep(max(0.0, t_next - time.perf_counter()))
    return costs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--format", default="png", choices=("png", "jpeg"))
    ap.add_argument("--max-pending-mb", type=float, default=256.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    n, period = int(args.seconds * args.rate_hz), 1.0 / args.rate_hz
    clock = WallClock()
    image = _canned_image(args.seed)
    cam = CannedCamera(image, clock)
    out: dict = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "frame_px": list(cam.image_size_px),
        "format": args.format,
        "rate_hz": args.rate_hz,
        "ticks": n,
    }
    with tempfile.TemporaryDirectory() as tmp:
        params = [cv2.IMWRITE_PNG_COMPRESSION, 1] if args.format == "png" else [cv2.IMWRITE_JPEG_QUALITY, 95]
        ext = ".png" if args.format == "png" else ".jpg"
        sync = [0.0] * 10
        for i in range(10):
            t0 = time.perf_counter()
            cv2.imwrite(str(Path(tmp) / f"sync{i}{ext}"), image, params)
            sync[i] = time.perf_counter() - t0
        out["sync_write_ms"] = round(float(np.median(sync) * 1e3), 2)

        off = _paced(n, period, lambda i: cam.grab())

        def recorder(name: str) -> Recorder:
            return Recorder(
                Path(tmp) / name,
                cam,
                NoRods(),
                clock,
                image_format=args.format,
                max_pending_mb=args.max_pending_mb,
            )

        rec = recorder("full")
        t0 = time.perf_counter()
        on = _paced(n, period, lambda i: rec.frames.grab())
        t_loop = time.perf_counter() - t0
        rec.close()
        t_all = time.perf_counter() - t0
        written = rec.meta["counts"].get("frame", 0)
        out["call_ms"] = {"full_frame_off": _stats(off), "full_frame_on": _stats(on)}
        out["full_frames_at_rate"] = {
            "frames_asked": n,
            "written": written,
            "dropped": rec.n_dropped,
            "writer_frames_per_s": round(written / t_all, 1),
            "close_waited_s": round(t_all - t_loop, 2),
        }

        roi_off = _paced(n, period, lambda i: cam.grab_roi(600 + i % 50, 500, 96, 96))
        rec = recorder("play")

        def tick(i: int) -> None:
            rec.frames.grab_roi(600 + i % 50, 500, 96, 96)
            rec.rods.read_encoders()
            rec.rods.move_to("keeper", float(i))
            if i % int(args.rate_hz / 2) == 0:
                rec.frames.grab()

        roi_on = _paced(n, period, tick)
        rec.close()
        out["call_ms"]["roi_tick_off"] = _stats(roi_off)
        out["call_ms"]["roi_tick_on"] = _stats(roi_on)
        out["play_pattern"] = {"counts": rec.meta["counts"], "dropped": rec.n_dropped}
        c = out["call_ms"]
        out["recorder_overhead_ms_median"] = {
            "full_frame": round(c["full_frame_on"]["median"] - c["full_frame_off"]["median"], 4),
            "roi_tick": round(c["roi_tick_on"]["median"] - c["roi_tick_off"]["median"], 4),
        }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
