"""One simulated game, the demo's main job: calibrate, find the ball, defend shots, survive a bump.

The player sees the table only through FrameSource and Rods; the simulator's truth is
read here to score it and to draw the video.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from foosworld.experiments.play_sim import Session, new_session, new_sim
from foosworld.experiments.sim_calibration import compare
from foosworld.progress import Progress
from foosworld.runtime.play import PlaySettings
from foosworld.runtime.tick import Tick
from foosworld.sim import scenarios
from foosworld.sim.options import SimChoice


@dataclass(frozen=True)
class GameSettings(SimChoice):
    light: str = "bright"
    shots: int = 8
    shot_speeds_m_s: tuple[float, float] = (3.0, 6.0)
    opponent_level: int = 2
    match_to: int = 3
    match_s: float = 20.0  # simulated seconds of the game at most
    out: Path | None = None  # where the heat and shot maps go without a video
    rate_hz: float = 100.0
    bump_shift_m: float = 0.02
    bump_angle_deg: float = 2.0
    video: Path | None = None
    video_every_s: float = 1 / 30


@dataclass
class _Video:
    """Annotated frames at a fixed simulated-time interval (the renders cost wall time only)."""

    session: Session
    path: Path
    every_s: float
    writer: Any = None
    next_s: float = 0.0
    track: list[np.ndarray] = field(default_factory=list)
    title: Callable[[], str] = lambda: "foosworld demo (simulator)"

    def __post_init__(self) -> None:
        from foosworld.viz import VideoWriter

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = VideoWriter(self.path, fps=round(1 / self.every_s))

    def on_tick(self, tk: Tick) -> None:
        if tk.ball.visible and tk.ball.uv_px is not None:
            self.track = [*self.track[-40:], tk.ball.uv_px.copy()]
        if tk.time_s < self.next_s:
            return
        self.next_s = tk.time_s + self.every_s
        from foosworld.viz import draw_overlay, side_by_side, top_view

        s = self.session
        image = s.sim.render(noise=False)[0]  # draws no random numbers: same game with or without video
        world = s.loop.model.current
        over = draw_overlay(
            image,
            world,
            tk,
            track_px=np.array(self.track) if self.track else None,
            fps=s.loop.settings.rate_hz,
            title=self.title(),
            scale=0.5,
        )
        self.writer.write(side_by_side(over, top_view(world, tk, size_px=(300, 720))))

    def close(self) -> None:
        self.writer.close()


def play_game(cfg: GameSettings, progress: Progress | None = None) -> dict[str, Any]:
    """Run the demo game and return its summary (see ``foosworld demo --help``)."""
    say = progress or (lambda msg: None)
    t_wall = time.perf_counter()
    say(f"building the simulated table '{cfg.table}' with the camera at pose {cfg.pose}")
    play = PlaySettings(rate_hz=cfg.rate_hz)
    sim = new_sim(cfg.table, cfg.pose, cfg.seed, light=cfg.light)
    s = new_session(sim, play=play, progress=lambda m: say(f"calibrate: {m}"))
    calib_err = compare(s.calib, s.sim.profile, s.sim.camera)
    say(
        f"calibrated: focal {calib_err['focal_rel']:+.1%}, "
        f"worst ratio {calib_err['ratios_max_abs']:.4f} d_w, "
        f"d_l {calib_err['d_l_rel']:+.2%}; ball found, radius {s.loop.model.current.ball_radius_dw:.4f} d_w"
    )
    video = _Video(s, cfg.video, cfg.video_every_s) if cfg.video else None
    on_tick = video.on_tick if video else None

    def run(duration_s: float) -> None:
        s.loop.run(duration_s, on_tick or (lambda tk: None))

    # 1. a still ball at six places, as in the original evaluation
    say("static ball at six positions: measuring rod alignment")
    align = []
    for sb in scenarios.static_ball_positions(s.sim):
        s.sim.place_ball(sb.xy_dw)
        s.loop.tracker.lose()
        run(1.2)  # the ROI scan has to find it first (up to ~0.6 s over the whole field)
        align.append(scenarios.alignment_cm(s.sim, sb.role))
    say(f"  alignment error {np.mean(align):.2f} cm mean, {np.max(align):.2f} cm max")

    # 2. the opponent's shots at our goal, a camera bump half-way
    from foosworld.experiments.match import run_game
    from foosworld.experiments.shots import play_out
    from foosworld.sim.opponent import Opponent, level, shot_plans

    rng = np.random.default_rng(cfg.seed)
    lvl = level(cfg.opponent_level)
    opp = Opponent(s.sim, lvl)
    plans = shot_plans(s.sim, cfg.shots, cfg.shot_speeds_m_s, rng)
    outcomes, bump_s = [], None
    for k, plan in enumerate(plans):
        if k == len(plans) // 2:
            bump_s = _bump(s, cfg, rng, run, say)
        opp.begin_shot(plan)
        s.loop.tracker.lose()  # the ball was put down at the shooter's feet
        outcome = play_out(s.sim, opp, run)[0]
        outcomes.append({"kind": plan.kind, "speed_m_s": plan.speed_m_s, "outcome": outcome})
        say(
            f"  shot {k + 1}/{len(plans)}: {plan.kind} from its {plan.rod} at "
            f"{plan.speed_m_s:.1f} m/s: {outcome}"
        )

    # 3. a game against the opponent
    score = {"ours": 0, "opponent": 0}
    if video:
        video.title = lambda: (
            f"foosworld demo: us {score['ours']} - {score['opponent']} opponent (level {lvl.level})"
        )
    say(f"a game against the level-{lvl.level} opponent: to {cfg.match_to} or {cfg.match_s:.0f} s of play")
    game = run_game(s, lvl, cfg.seed, cfg.match_to, cfg.match_s, on_tick or (lambda tk: None), say, score)
    match_stats = game.stats(s.sim, cfg.video.parent if cfg.video else cfg.out)
    blocked = sum(o["outcome"] == "blocked" for o in outcomes)
    sim_s = s.sim.time_s
    summary = {
        "table": cfg.table,
        "pose": cfg.pose,
        "seed": cfg.seed,
        "calibration_error": calib_err,
        "alignment_error_cm": {
            "mean": float(np.mean(align)),
            "max": float(np.max(align)),
            "positions": [float(a) for a in align],
        },
        "shots": len(outcomes),
        "blocked": blocked,
        "goals_conceded": sum(o["outcome"] == "goal" for o in outcomes),
        "undecided": sum(o["outcome"] == "undecided" for o in outcomes),
        "shot_outcomes": outcomes,
        "match": {
            "score": dict(score),
            "to": cfg.match_to,
            "simulated_s": float(game.track_t[-1]) if game.track_t else 0.0,
            "opponent": lvl.as_dict(),
            "stats": match_stats,
        },
        "bump_recovered_s": bump_s,
        "loop_rate_hz": float(cfg.rate_hz),
        "model_swaps": s.loop.model.swaps,
        "update_errors": getattr(s.loop.updater, "errors", 0),
        "frame_errors": s.loop.frame_errors,
        "simulated_s": float(sim_s),
        "wall_s": float(time.perf_counter() - t_wall),
        "loop_compute_ms_per_tick": float(1000 * s.loop.compute_s / max(s.loop.ticks, 1)),
        "roi_grab_ms_per_tick": float(1000 * s.loop.grab_s / max(s.loop.ticks, 1)),
        "ticks": s.loop.ticks,
        "video": str(video.writer.path) if video else None,
    }
    s.sim.close()
    return summary


def _bump(
    s: Session, cfg: GameSettings, rng: np.random.Generator, run: Callable[[float], None], say: Progress
) -> float | None:
    """Knock the camera; return the simulated seconds until a rod is aligned within 1 cm again."""
    # in front of the attack: every rod then hangs to block, so all 11 foosmen can be
    # compared (the check uses hanging foosmen only), and no white line touches the ball
    sb = scenarios.static_ball_positions(s.sim)[5]
    s.sim.place_ball(sb.xy_dw)
    s.loop.tracker.lose()
    run(0.8)
    version = s.loop.model.current.version
    s.sim.set_camera(scenarios.bumped(s.sim.camera, cfg.bump_shift_m, cfg.bump_angle_deg, s.sim.d_w_m, rng))
    say(f"camera bumped by {100 * cfg.bump_shift_m:.0f} cm and {cfg.bump_angle_deg:.0f}°")
    t0 = s.sim.time_s
    while s.sim.time_s - t0 < 4.0:
        run(0.05)
        if s.loop.model.current.version > version and scenarios.alignment_cm(s.sim, sb.role) < 1.0:
            t = s.sim.time_s - t0
            say(f"  model re-estimated and the rod back within 1 cm after {t:.2f} s")
            return float(t)
    say("  not recovered within 4 s")
    return None
