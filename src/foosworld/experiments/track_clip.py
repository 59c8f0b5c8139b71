"""A simulated game clip with ground truth, for judging ``foosworld track`` (issue #6, item 5).

Both teams move their rods through their strokes (every rod rests against both walls at
some point, at its own times, as in real play where nobody sweeps the rods together),
now and then a rod kicks, and the ball rolls and bounces. Every frame comes with the
simulator's truth: the ball's table position (d_w), its pixel, every rod's α.

Simulator-only; the tracker never sees the truth.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from foosworld.sim.options import SimChoice
from foosworld.sim.poses import default_intrinsics, reference_pose
from foosworld.sim.profiles import load_profile
from foosworld.sim.table import SimTable
from foosworld.viz import VideoWriter


@dataclass(frozen=True)
class ClipSettings(SimChoice):
    """What to render. ``scale`` shrinks the original 1080 × 1440 camera (f and λ follow)."""

    seconds: float = 4.0
    fps: float = 30.0
    scale: float = 0.5
    noise_sigma: float = 2.0


def _waypoints(rng: np.random.Generator, seconds: float) -> list[tuple[float, float]]:
    """(time s, α) targets for one rod: both walls once each, in random order, with rests."""
    walls = [0.0, 1.0]
    rng.shuffle(walls)
    t = float(rng.uniform(0.05, 0.4))
    out = [(0.0, float(rng.uniform(0.3, 0.7)))]
    targets = [walls[0], float(rng.uniform(0.2, 0.8)), walls[1], float(rng.uniform(0.3, 0.7))]
    for a in targets:
        out.append((t, a))
        t += float(rng.uniform(0.5, 0.9)) * seconds / 4.0
    return out


def render_clip(
    settings: ClipSettings, out_path: Path | None = None, progress: Callable[[str], None] | None = None
) -> tuple[list[np.ndarray], list[dict[str, Any]], dict[str, Any]]:
    """Render the clip: (frames BGR, per-frame truth, clip truth); optionally write an MP4.

    Per-frame truth: ``index``, ``time_s``, ``ball_xy_dw`` (ball centre, table frame),
    ``ball_px`` (label centroid, None when hidden), ``ball_visible_frac`` (the share of the
    ball's image seen), ``foosmen_px`` (11 controlled label
    centroids, None when hidden), ``alpha`` (controlled rods),
    ``opponent_alpha``. Clip truth: the camera, ratios, ``width_cm`` and the team colours.
    """
    say = progress or (lambda m: None)
    profile = load_profile(settings.table)
    W, H = (round(1080 * settings.scale), round(1440 * settings.scale))
    intr = default_intrinsics(
        focal_px=1152.0 * settings.scale, lam=-153e-9 / settings.scale**2, image_size_px=(W, H)
    )
    cam = reference_pose(settings.pose, profile, intr)
    rng = np.random.default_rng(settings.seed)
    sim = SimTable(profile, cam, seed=settings.seed, noise_sigma=settings.noise_sigma)
    try:
        roles = [rod.role for rod in profile.layout.controlled]
        plans = {("controlled", r): _waypoints(rng, settings.seconds) for r in roles}
        plans |= {("opponent", r): _waypoints(rng, settings.seconds) for r in roles}
        sim.set_alphas({r: plans[("controlled", r)][0][1] for r in roles})
        sim.set_alphas({r: plans[("opponent", r)][0][1] for r in roles}, team="opponent")
        # the ball starts between the controlled midfield and the opponent's attack, rolling
        d_r = profile.ratios.d_r
        speed = float(rng.uniform(0.4, 0.8))
        ang = float(rng.uniform(0.2, 0.6)) * float(rng.choice([-1.0, 1.0]))
        sim.place_ball(
            (3.5 * d_r, float(rng.uniform(0.35, 0.65))), (speed * np.cos(ang), speed * np.sin(ang))
        )
        kicks = sorted(float(t) for t in rng.uniform(0.5, settings.seconds, size=3))
        frames: list[np.ndarray] = []
        truth: list[dict[str, Any]] = []
        writer = VideoWriter(out_path, fps=settings.fps) if out_path is not None else None
        n = int(round(settings.seconds * settings.fps))
        dt = 1.0 / settings.fps
        for i in range(n):
            t = i * dt
            for (team, role), plan in plans.items():
                alpha = [a for (tw, a) in plan if tw <= t][-1]
                if team == "controlled":
                    sim.command_alpha(role, alpha)
                else:
                    sim.command_opponent(role, alpha=alpha)
            for k, tk in enumerate(kicks):  # a quick kick by one rod, back upright after
                role = roles[k % len(roles)]
                if tk <= t < tk + 0.15:
                    sim.command_opponent(role, angle_rad=0.8)
                elif tk + 0.15 <= t < tk + 0.3:
                    sim.command_opponent(role, angle_rad=0.0)
            if i:
                sim.step(dt)
            image = sim.render()[0]
            tr = sim.truth()
            frames.append(image)
            truth.append(
                {
                    "index": i,
                    "time_s": float(sim.time_s),
                    "ball_xy_dw": tr["ball_xy_dw"],
                    "ball_px": tr["ball_px"],
                    "ball_visible_frac": tr["ball_visible_frac"],
                    "foosmen_px": tr["foosmen_px"],
                    "alpha": tr["alpha"],
                    "opponent_alpha": tr["opponent_alpha"],
                }
            )
            if writer is not None:
                writer.write(image)
            if i % 30 == 0:
                say(f"rendered frame {i + 1}/{n}")
        if writer is not None:
            writer.close()
        clip = {
            "table": profile.name,
            "width_cm": float(profile.width_cm),
            "camera": sim.truth()["camera"],
            "ratios": profile.ratios.as_dict(),
            "colors": dict(profile.colors),
            "fps": settings.fps,
        }
    finally:
        sim.close()
    if out_path is not None:
        Path(out_path).with_suffix(".truth.json").write_text(json.dumps({"clip": clip, "frames": truth}))
    return frames, truth, clip
