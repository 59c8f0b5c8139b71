"""Game statistics from a ball track in table coordinates: goals, shots, saves, possession, maps.

Works on what any of ``match``, ``play`` and ``track`` has: ball positions (X, Y) in d_w
with their times (NaN where the ball was not seen), the table's ratios and its width in
cm. Goals may be given (a referee: the simulator's truth) or are detected from the track
(the ball last seen beyond a goal line, inside the mouth).

* A **shot** starts when the ball moves towards a goal faster than ``SHOT_MIN_M_S`` after
  moving slower (a strike), for at least two frames (a one-frame jump is a misdetection
  or the ball put down elsewhere); its speed is the largest within the next 60 ms. Its outcome
  is ``goal`` (a goal for the shooting team follows within 1.5 s, before the ball changes
  direction), ``saved`` (the ball
  turned back before reaching the goal line) or ``missed``.
* **Saves** of a team: the other team's shots it saved.
* **Possession** of a team: the share of the seen time the ball was nearest (along X) to
  one of its rods; **per third**: the share of the seen time in our third (next to our
  goal, X < d_l/3), the middle and theirs.
* **Heat map** and **shot map**: PNG images of the field seen from above, our goal on the left.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from foosworld.topology import DEFAULT_LAYOUT, Layout, TopologyRatios

SHOT_MIN_M_S = 1.0  # slower rolls are not shots
SHOT_GOAL_WITHIN_S = 1.5
TEAMS = ("ours", "opponent")


@dataclass(frozen=True)
class Field:
    """What the statistics need of a table (d_w, and the width in cm for speeds)."""

    ratios: TopologyRatios
    width_cm: float
    layout: Layout = DEFAULT_LAYOUT
    ball_radius_dw: float = 1.5 / 64

    @property
    def goal_half_dw(self) -> float:
        return 0.5 * self.ratios.s_k + self.ball_radius_dw  # the keeper's stroke spans the goal

    @property
    def x_goal_ours(self) -> float:
        return -0.5 * self.ratios.d_r

    @property
    def x_goal_theirs(self) -> float:
        return self.ratios.d_l + 0.5 * self.ratios.d_r


def detect_goals(t_s: np.ndarray, xy_dw: np.ndarray, fld: Field) -> list[dict[str, Any]]:
    """Goals from the track alone: the ball beyond a goal line inside the mouth (first sample of each)."""
    out: list[dict[str, Any]] = []
    inside_prev = None
    for t, (x, y) in zip(t_s, xy_dw, strict=True):
        if not np.isfinite(x):
            continue
        team = None
        if abs(y - 0.5) < fld.goal_half_dw:
            team = "opponent" if x < fld.x_goal_ours else "ours" if x > fld.x_goal_theirs else None
        if team is not None and inside_prev is None:
            out.append({"time_s": float(t), "team": team})
        inside_prev = team
    return out


def detect_shots(
    t_s: np.ndarray, xy_dw: np.ndarray, fld: Field, goals: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """Shots in the track (see the module doc), each with time, team, speed (km/h) and outcome."""
    ok = np.all(np.isfinite(xy_dw), axis=1)
    t, xy = t_s[ok], xy_dw[ok]
    if len(t) < 3:
        return []
    dt = np.diff(t)
    v = np.diff(xy, axis=0) / np.maximum(dt, 1e-6)[:, None] * fld.width_cm / 100.0  # m/s
    gap = (dt > 0.1) | (np.diff(np.nonzero(ok)[0]) > 1)  # unseen in between: no velocity across it
    speed = np.hypot(v[:, 0], v[:, 1])
    shots: list[dict[str, Any]] = []
    k = 0
    while k < len(v):
        towards = abs(v[k, 0]) > 0.5 * speed[k] and speed[k] > SHOT_MIN_M_S and not gap[k]
        slow_before = k == 0 or speed[k - 1] < SHOT_MIN_M_S or np.sign(v[k - 1, 0]) != np.sign(v[k, 0])
        lasts = k + 1 < len(v) and not gap[k + 1] and speed[k + 1] > SHOT_MIN_M_S  # not a one-frame jump
        if not (towards and slow_before and lasts) or np.sign(v[k + 1, 0]) != np.sign(v[k, 0]):
            k += 1
            continue
        team = "ours" if v[k, 0] > 0 else "opponent"
        t0 = float(t[k])
        win = (t[1:] >= t0) & (t[1:] <= t0 + 0.06) & ~gap
        peak = float(np.max(speed[win])) if win.any() else float(speed[k])
        j = k
        while j + 1 < len(v) and np.sign(v[j + 1, 0]) == np.sign(v[k, 0]) and not gap[j + 1]:
            j += 1
        t_next = float(t[j + 1]) if j + 1 < len(t) else np.inf  # the ball's next move is another play
        scored = any(
            g["team"] == team and t0 <= g["time_s"] <= min(t0 + SHOT_GOAL_WITHIN_S, t_next + 0.05)
            for g in goals
        )
        x_end = float(xy[j + 1, 0])
        reached = x_end < fld.x_goal_ours + 0.05 if team == "opponent" else x_end > fld.x_goal_theirs - 0.05
        outcome = "goal" if scored else ("missed" if reached else "saved")
        shots.append(
            {
                "time_s": t0,
                "team": team,
                "speed_kmh": 3.6 * peak,
                "outcome": outcome,
                "from_xy_dw": [float(xy[k, 0]), float(xy[k, 1])],
                "to_xy_dw": [x_end, float(xy[j + 1, 1])],
            }
        )
        k = j + 1
    return shots


def possession(t_s: np.ndarray, xy_dw: np.ndarray, fld: Field) -> dict[str, Any]:
    """Share of the seen time per team (nearest rod along X) and per third of the field."""
    ok = np.all(np.isfinite(xy_dw), axis=1)
    if ok.sum() < 2:
        return {"ours": None, "opponent": None, "thirds": None}
    t, x = t_s[ok], xy_dw[ok, 0]
    w = np.diff(t, append=t[-1])
    w = np.where(w > 0.1, 0.0, w)  # a gap is not time seen
    total = float(w.sum()) or 1.0
    rods_x = np.array([rod.index * fld.ratios.d_r for rod in fld.layout.rods])
    teams = np.array([rod.team == "controlled" for rod in fld.layout.rods])
    nearest = np.argmin(np.abs(x[:, None] - rods_x[None, :]), axis=1)
    ours = float(w[teams[nearest]].sum() / total)
    d_l = fld.ratios.d_l
    thirds = {
        "our_third": float(w[x < d_l / 3].sum() / total),
        "middle": float(w[(x >= d_l / 3) & (x <= 2 * d_l / 3)].sum() / total),
        "their_third": float(w[x > 2 * d_l / 3].sum() / total),
    }
    return {"ours": ours, "opponent": 1.0 - ours, "thirds": thirds}


def _field_canvas(fld: Field, px_per_dw: float) -> tuple[np.ndarray, Any]:
    import cv2

    r = fld.ratios
    x0, x1 = -0.5 * r.d_r, r.d_l + 0.5 * r.d_r
    w, h = int((x1 - x0) * px_per_dw), int(px_per_dw)

    def to_px(x: float, y: float) -> tuple[int, int]:
        return int((x - x0) * px_per_dw), int((1.0 - y) * px_per_dw)  # our goal left, Y up

    img = np.full((h, w, 3), (40, 110, 45), np.uint8)
    for rod in fld.layout.rods:
        u = to_px(rod.index * r.d_r, 0)[0]
        col = (40, 40, 200) if rod.team == "controlled" else (200, 110, 30)
        cv2.line(img, (u, 0), (u, h - 1), col, 2)
    for xg in (fld.x_goal_ours, fld.x_goal_theirs):
        a, b = to_px(xg, 0.5 - fld.goal_half_dw), to_px(xg, 0.5 + fld.goal_half_dw)
        cv2.line(img, a, b, (255, 255, 255), 5)
    return img, to_px


def heat_map(xy_dw: np.ndarray, fld: Field, path: Path, px_per_dw: float = 300.0) -> Path:
    """Where the ball was (PNG): a 2-D histogram over the field, blended over its drawing."""
    import cv2

    img, to_px = _field_canvas(fld, px_per_dw)
    h, w = img.shape[:2]
    counts = np.zeros((h, w), np.float32)
    for x, y in xy_dw[np.all(np.isfinite(xy_dw), axis=1)]:
        u, v = to_px(float(x), float(y))
        if 0 <= u < w and 0 <= v < h:
            counts[v, u] += 1
    acc = np.asarray(cv2.GaussianBlur(counts, (0, 0), px_per_dw * 0.03), float)
    if acc.max() > 0:
        heat = cv2.applyColorMap((255 * acc / acc.max()).astype(np.uint8), cv2.COLORMAP_JET)
        alpha = np.clip(acc / acc.max() * 1.5, 0, 0.8)[..., None]
        img[...] = (img * (1 - alpha) + heat * alpha).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)
    return path


def shot_map(shots: list[dict[str, Any]], fld: Field, path: Path, px_per_dw: float = 300.0) -> Path:
    """Every shot as an arrow from where it was struck (PNG): green goal, yellow saved, grey missed."""
    import cv2

    img, to_px = _field_canvas(fld, px_per_dw)
    colours = {"goal": (60, 220, 60), "saved": (0, 220, 255), "missed": (180, 180, 180)}
    for s in shots:
        a, b = to_px(*s["from_xy_dw"]), to_px(*s["to_xy_dw"])
        cv2.arrowedLine(img, a, b, colours.get(s["outcome"], (255, 255, 255)), 2, tipLength=0.05)
        cv2.circle(img, a, 5, (255, 255, 255) if s["team"] == "ours" else (0, 0, 0), -1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)
    return path


def game_stats(
    t_s: np.ndarray,
    xy_dw: np.ndarray,
    fld: Field,
    goals: list[dict[str, Any]] | None = None,
    out_dir: Path | None = None,
) -> dict[str, Any]:
    """Every statistic of the module doc, JSON-ready; PNG maps into ``out_dir`` when given.

    ``t_s`` (N,) times, ``xy_dw`` (N, 2) ball positions in table coordinates (NaN unseen);
    ``goals``: [{"time_s", "team"}] if known, else detected from the track.
    """
    t = np.asarray(t_s, float)
    xy = np.asarray(xy_dw, float).reshape(-1, 2)
    if len(t) != len(xy):
        raise ValueError(f"{len(t)} times but {len(xy)} ball positions")
    goals = detect_goals(t, xy, fld) if goals is None else list(goals)
    shots = detect_shots(t, xy, fld, goals)
    out: dict[str, Any] = {
        "goals": {team: sum(1 for g in goals if g["team"] == team) for team in TEAMS},
        "goal_list": goals,
        "shots": shots,
        "shots_per_team": {team: sum(1 for s in shots if s["team"] == team) for team in TEAMS},
        "saves": {
            team: sum(1 for s in shots if s["team"] != team and s["outcome"] == "saved") for team in TEAMS
        },
        "fastest_shot_kmh": {
            team: max((s["speed_kmh"] for s in shots if s["team"] == team), default=None) for team in TEAMS
        },
        "possession": possession(t, xy, fld),
        "ball_seen_fraction": float(np.mean(np.all(np.isfinite(xy), axis=1))) if len(xy) else 0.0,
    }
    if out_dir is not None:
        out["heat_map"] = str(heat_map(xy, fld, Path(out_dir) / "heatmap.png"))
        out["shot_map"] = str(shot_map(shots, fld, Path(out_dir) / "shotmap.png"))
    return out
