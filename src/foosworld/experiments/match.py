"""A whole game on the simulator: our player against the scripted opponent, with a referee.

The player sees the table only through FrameSource and Rods. The referee (simulator
truth) puts the ball in play, counts goals and puts the ball back: a kick-off from the
centre spot rolling towards the team that conceded (at the start: a team drawn by the
seed), and the same serve when the ball is dead (still out of every foosman's reach for
``DEAD_BALL_S``) or left the field. The opponent (:mod:`foosworld.sim.opponent`) defends
and, whenever a slow ball is in reach of its attack or midfield, strikes at our goal at
its level's speed. Statistics (:mod:`foosworld.stats`) come from the referee's ball track.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from foosworld.control.limits import REAL_TABLE, RodLimits
from foosworld.experiments.game import _Video
from foosworld.experiments.play_sim import Session, new_session, new_sim
from foosworld.progress import Progress
from foosworld.runtime.play import PlaySettings
from foosworld.runtime.tick import Tick
from foosworld.sim.opponent import Opponent, OpponentLevel, goal_half_dw, level
from foosworld.sim.options import SimChoice
from foosworld.sim.table import SimTable
from foosworld.stats import Field, game_stats

PERIOD_S = 0.01
DEAD_BALL_S = 2.0  # a ball this long below DEAD_SPEED_M_S is served again
DEAD_SPEED_M_S = 0.03
SERVE_SPEED_M_S = 0.35


@dataclass(frozen=True)
class MatchSettings(SimChoice):
    to: int = 5
    opponent_level: int = 2
    rate_hz: float = 100.0
    limits: RodLimits = REAL_TABLE
    max_s: float = 600.0  # simulated time; the game ends there whatever the score
    out: Path | None = None  # video, maps
    video: bool = True
    rerun: Path | None = None  # an .rrd recording for the rerun viewer


@dataclass
class Referee:
    """Goals, kick-offs and dead balls, from the simulator's truth."""

    sim: SimTable
    rng: np.random.Generator
    score: dict[str, int]
    goals: list[dict[str, Any]]
    serves: int = 0
    t0_s: float = 0.0  # goal times are from the kick-off
    _still_since: float | None = None
    _next_serve_towards: str = "ours"

    def serve(self, towards: str) -> None:
        """Ball on the centre spot, rolling slowly towards ``towards``'s midfield."""
        r = self.sim.profile.ratios
        vx = -SERVE_SPEED_M_S if towards == "ours" else SERVE_SPEED_M_S
        vy = float(self.rng.uniform(-0.1, 0.1))
        self.sim.place_ball((0.5 * r.d_l, 0.5 + float(self.rng.uniform(-0.05, 0.05))), (vx, vy))
        self.serves += 1
        self._still_since = None
        self._next_serve_towards = "opponent" if towards == "ours" else "ours"

    def check(self) -> str | None:
        """'goal', 'serve' (ball put back in play) or None; serves itself."""
        sim, r = self.sim, self.sim.profile.ratios
        x, y, _ = sim.ball_xyz_dw()
        g = goal_half_dw(sim)
        if abs(y - 0.5) < g and (x < -0.5 * r.d_r or x > r.d_l + 0.5 * r.d_r):
            team = "opponent" if x < 0 else "ours"
            self.score[team] += 1
            self.goals.append({"time_s": float(sim.time_s - self.t0_s), "team": team})
            self.serve("ours" if team == "opponent" else "opponent")  # the team conceding serves
            return "goal"
        off = not (-0.5 * r.d_r <= x <= r.d_l + 0.5 * r.d_r and -0.05 <= y <= 1.05)
        speed = float(np.hypot(*sim.ball_velocity_xy_m_s()))
        if speed < DEAD_SPEED_M_S:
            self._still_since = sim.time_s if self._still_since is None else self._still_since
        else:
            self._still_since = None
        dead = self._still_since is not None and sim.time_s - self._still_since > DEAD_BALL_S
        if off or dead:
            self.serve(self._next_serve_towards)
            return "serve"
        return None


@dataclass
class Game:
    """The course of one game: score, referee, the ball's true track (t from the kick-off, X, Y)."""

    score: dict[str, int]
    referee: Referee
    opponent: Opponent
    track_t: list[float]
    track_xy: list[np.ndarray]

    def stats(self, sim: SimTable, out_dir: Path | None) -> dict[str, Any]:
        r = sim.profile
        fld = Field(r.ratios, r.width_cm, r.layout, r.ball_radius_dw)
        return game_stats(np.array(self.track_t), np.array(self.track_xy), fld, self.referee.goals, out_dir)


def served_px(s: Session) -> np.ndarray:
    """The centre spot in the image (2,) px, from the player's own world model.

    Every serve is from there (the rule of the game, not the simulator's truth): the
    player's lost-ball scan starts at it.
    """
    world = s.loop.model.current
    return world.ball_px(np.array([0.5 * world.ratios.d_l, 0.5]))[0]


VISIBLE_EVERY = 10
"""A match samples every this many ticks whether the ball is in view and held (truth labels
around the ball, rendered: a few per cent of the game's time at 100 Hz)."""


def run_game(
    s: Session,
    lvl: OpponentLevel,
    seed: int,
    to: int,
    max_s: float,
    on_tick: Callable[[Tick], None],
    say: Progress,
    score: dict[str, int] | None = None,
) -> Game:
    """Kick off and play until a team has ``to`` goals or ``max_s`` simulated seconds have passed.

    ``score`` (updated as goals fall) lets a caller show it while the game runs.
    """
    sim = s.sim
    rng = np.random.default_rng(seed)
    opp = Opponent(sim, lvl, attacks=True, rng=np.random.default_rng([seed, 1]))
    score = {"ours": 0, "opponent": 0} if score is None else score
    ref = Referee(sim, rng, score, [], t0_s=sim.time_s)
    game = Game(score, ref, opp, [], [])
    ref.serve("ours" if rng.uniform() < 0.5 else "opponent")
    s.loop.tracker.lose(served_px(s))
    t0 = sim.time_s
    while max(score.values()) < to and sim.time_s - t0 < max_s:
        opp.act()
        s.loop.run(PERIOD_S, on_tick)
        game.track_t.append(sim.time_s - t0)
        game.track_xy.append(sim.ball_xyz_dw()[:2].copy())
        ev = ref.check()
        if ev is not None:  # the ball jumped: no velocity across the jump
            game.track_t.append(sim.time_s - t0)
            game.track_xy.append(np.full(2, np.nan))
            s.loop.tracker.lose(served_px(s))  # the ball was put down: the player looks for it
            if ev == "goal":
                say(
                    f"  {sim.time_s - t0:6.1f} s  goal for {ref.goals[-1]['team']}: "
                    f"{score['ours']}-{score['opponent']}"
                )
    return game


def play_match(cfg: MatchSettings, progress: Progress | None = None) -> dict[str, Any]:
    """Play to ``cfg.to`` goals (or ``cfg.max_s`` of simulated time); the result and statistics."""
    say = progress or (lambda m: None)
    t_wall = time.perf_counter()
    lvl = level(cfg.opponent_level)
    say(f"building the table and calibrating (pose {cfg.pose}, seed {cfg.seed})")
    s: Session = new_session(
        new_sim(cfg.table, cfg.pose, cfg.seed, rod_limits=cfg.limits), play=PlaySettings(rate_hz=cfg.rate_hz)
    )
    sim = s.sim
    score: dict[str, int] = {"ours": 0, "opponent": 0}
    video = None
    if cfg.out is not None and cfg.video:
        video = _Video(
            s,
            cfg.out / "match.mp4",
            1 / 30,
            title=lambda: (
                f"foosworld match: us {score['ours']} - {score['opponent']} opponent (level {lvl.level})"
            ),
        )
    seen = [0, 0]
    # every VISIBLE_EVERY-th tick against the truth: is the ball in full view (the truth's
    # labels), and does the player hold it there (within 3 of its radii)?
    in_view = [0, 0, 0]  # ticks sampled, ball ≥ 90 % in view, held then
    rr = None
    if cfg.rerun is not None:
        from foosworld.rerun_log import RerunLog

        rr = RerunLog(cfg.rerun)

    def on_tick(tk: Tick) -> None:
        seen[0] += 1
        seen[1] += tk.ball_xy_dw is not None
        if seen[0] % VISIBLE_EVERY == 0:
            in_view[0] += 1
            if sim.ball_visible_fraction() >= 0.9:
                in_view[1] += 1
                tr = s.loop.tracker
                true_uv = sim.camera.project(sim.ball_xyz_dw()[None])[0]
                in_view[2] += bool(
                    tk.ball_xy_dw is not None
                    and tr.uv_px is not None
                    and np.hypot(*(tr.uv_px - true_uv)) < 3.0 * tr.radius_px
                )
        if video is not None:
            video.on_tick(tk)
        if rr is not None:
            rr.log_tick(tk, s.loop.model.current, None, sim)

    say(f"kick-off against the level-{lvl.level} opponent, to {cfg.to}")
    game = run_game(s, lvl, cfg.seed, cfg.to, cfg.max_s, on_tick, say, score)
    if video is not None:
        video.close()
    if rr is not None:
        rr.close()
    stats = game.stats(sim, cfg.out)
    opp, ref = game.opponent, game.referee
    result = {
        "score": dict(score),
        "winner": "ours"
        if score["ours"] > score["opponent"]
        else "opponent"
        if score["opponent"] > score["ours"]
        else "draw",
        "to": cfg.to,
        "finished": max(score.values()) >= cfg.to,
        "opponent": lvl.as_dict(),
        "opponent_shots_taken": opp.shots_taken,
        # our aimed strikes (control.strike): where from, at what, how clear the line looked
        "aimed_strikes": list(s.loop.striker.strikes) if s.loop.striker is not None else [],
        "opponent_seen": s.loop.opponents is not None,
        "serves": ref.serves,
        "pose": cfg.pose,
        "seed": cfg.seed,
        "rate_hz": cfg.rate_hz,
        "rod_limits": cfg.limits.as_dict(),
        "simulated_s": float(game.track_t[-1]) if game.track_t else 0.0,
        "wall_s": float(time.perf_counter() - t_wall),
        "ball_seen_by_player": seen[1] / max(seen[0], 1),
        # of the sampled ticks with the ball at least 90 % in view: held by the player there
        "ball_in_view": in_view[1] / max(in_view[0], 1),
        "ball_held_when_in_view": in_view[2] / max(in_view[1], 1),
        "mean_latency_ms": 1000 * s.loop.mean_latency_s,
        "stats": stats,
        "video": str(video.writer.path) if video else None,
    }
    sim.close()
    return result


def summary_text(res: dict[str, Any], out: Path) -> str:
    """The match-style statistics, readable (also what `foosworld demo` ends with)."""
    st = res["stats"]
    sc = res["score"]
    pos = st["possession"]
    fast = st["fastest_shot_kmh"]

    def kmh(v: float | None) -> str:
        return "—" if v is None else f"{v:.0f} km/h"

    thirds = pos.get("thirds") or {}
    end = f"to {res['to']}" if res["finished"] else f"stopped after {res['simulated_s']:.0f} s"
    lines = [
        "",
        f"Final score: us {sc['ours']} - {sc['opponent']} opponent (level {res['opponent']['level']}, {end})",
        f"  shots        us {st['shots_per_team']['ours']}, opponent {st['shots_per_team']['opponent']}"
        f" (fastest: us {kmh(fast['ours'])}, opponent {kmh(fast['opponent'])})",
        f"  saves        us {st['saves']['ours']}, opponent {st['saves']['opponent']}",
    ]
    if pos.get("ours") is not None:
        lines.append(
            f"  possession   us {pos['ours']:.0%}, opponent {pos['opponent']:.0%}; ball in our third "
            f"{thirds.get('our_third', 0):.0%}, middle {thirds.get('middle', 0):.0%}, "
            f"their third {thirds.get('their_third', 0):.0%}"
        )
    if res.get("ball_held_when_in_view") is not None:
        lines.append(
            f"  ball         seen by the player in {res['ball_seen_by_player']:.0%} of the ticks; in full "
            f"view {res['ball_in_view']:.0%} of the time, and held there {res['ball_held_when_in_view']:.0%}"
        )
    lines += [
        f"  simulated    {res['simulated_s']:.0f} s of play in {res['wall_s']:.0f} s",
        "Look at:",
        f"  {res['video'] or '(no video)'}",
        f"  {st.get('heat_map', '(no heat map)')}   where the ball was",
        f"  {st.get('shot_map', '(no shot map)')}   every shot",
        f"  {out / 'match.json'}   every number",
    ]
    return "\n".join(lines)
