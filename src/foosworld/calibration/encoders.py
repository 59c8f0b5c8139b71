"""Encoder calibration (METHOD §4, eq. 2): find each rod's wall positions P_L and P_R.

Every controlled rod is driven slowly to its left wall until its encoder stops changing,
then to its right wall. From then on ``α = (P − P_L) / (P_R − P_L)``. All rods move at
once: that motion is also what first identifies the foosmen (METHOD §5), so a callback
sees every poll and may grab frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from foosworld.errors import EncoderError
from foosworld.interfaces import Clock, Rods


@dataclass(frozen=True)
class EncoderCalibration:
    """Wall positions in raw counts per role; maps counts ↔ α (eq. 2)."""

    p_left: dict[str, float]
    p_right: dict[str, float]

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.p_left)

    def alpha(self, role: str, counts: float) -> float:
        """eq. 2: ``α = (P − P_L) / (P_R − P_L)``."""
        return (counts - self.p_left[role]) / (self.p_right[role] - self.p_left[role])

    def alphas(self, counts: dict[str, float]) -> dict[str, float]:
        return {role: self.alpha(role, c) for role, c in counts.items() if role in self.p_left}

    def counts(self, role: str, alpha: float) -> float:
        """Inverse of eq. 2, with α clipped to [0, 1] so no command pushes into a wall."""
        a = min(max(float(alpha), 0.0), 1.0)
        return self.p_left[role] + a * (self.p_right[role] - self.p_left[role])


@dataclass(frozen=True)
class SweepSettings:
    """How the walls are found: slow drive, a stall window, a time bound per sweep."""

    speed: float = 0.25  # fraction of the driver's full speed
    poll_s: float = 0.01
    window_s: float = 0.3  # an encoder that moves less than its own noise over this is stalled
    timeout_s: float = 20.0  # per sweep; a rod that never settles ends in EncoderError
    min_range_sigma: float = 50.0  # P_R − P_L must exceed this many noise sigmas


def _stalled(samples: np.ndarray) -> tuple[bool, float]:
    """Has the encoder stopped over this window? Returns (stalled, noise σ).

    The noise σ comes from successive differences (median absolute deviation), which a
    steady motion does not inflate. The rod has stopped when the two halves of the
    window differ by less than that noise can explain.
    """
    d = np.diff(samples)
    sigma = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / np.sqrt(2.0)
    half = len(samples) // 2
    step = abs(float(np.mean(samples[half:]) - np.mean(samples[:half])))
    return step <= 6.0 * sigma * 2.0 / np.sqrt(len(samples)) + 1e-9, sigma


def _sweep(
    rods: Rods,
    clock: Clock,
    direction: float,
    cfg: SweepSettings,
    on_poll: Callable[[dict[str, float]], None] | None,
) -> tuple[dict[str, float], dict[str, float]]:
    roles = rods.roles
    for role in roles:
        rods.drive(role, direction * cfg.speed)
    n_win = max(5, round(cfg.window_s / cfg.poll_s))
    history: dict[str, list[float]] = {r: [] for r in roles}
    times: list[float] = []
    done: dict[str, float] = {}
    sigmas: dict[str, float] = {}
    t0 = clock.now()
    try:
        while len(done) < len(roles):
            clock.sleep(cfg.poll_s)
            now = clock.now()
            counts = rods.read_encoders()
            times.append(now)
            for r in roles:
                history[r].append(float(counts[r]))
            if on_poll is not None:
                on_poll(counts)
            if len(times) < n_win:
                continue
            for r in roles:
                if r in done:
                    continue
                window = np.asarray(history[r][-n_win:])
                stalled, sigma = _stalled(window)
                if stalled:
                    done[r] = float(np.median(window))
                    sigmas[r] = sigma
                    rods.drive(r, 0.0)
            if now - t0 > cfg.timeout_s:
                moving = [r for r in roles if r not in done]
                side = "left" if direction < 0 else "right"
                raise EncoderError(
                    f"the {', '.join(moving)} rod's encoder never settled within {cfg.timeout_s:.0f} s "
                    f"while driving to the {side} wall: check that the rod can reach the wall and that "
                    "the encoder is mounted tight"
                )
    finally:
        for role in roles:
            rods.drive(role, 0.0)
    return done, sigmas


def calibrate_encoders(
    rods: Rods,
    clock: Clock,
    settings: SweepSettings | None = None,
    on_poll: Callable[[dict[str, float]], None] | None = None,
) -> EncoderCalibration:
    """Drive every controlled rod to its left, then its right wall (eq. 2).

    Parameters
    ----------
    rods, clock : the table, through the interfaces only.
    settings : sweep speed, stall window and time bound.
    on_poll : called with the raw counts at every poll (e.g. to grab frames).

    Raises
    ------
    EncoderError
        A rod never settles within the time bound, or its encoder never changes.
    """
    cfg = settings or SweepSettings()
    p_left, sig_l = _sweep(rods, clock, -1.0, cfg, on_poll)
    p_right, sig_r = _sweep(rods, clock, +1.0, cfg, on_poll)
    for role in rods.roles:
        sigma = max(sig_l[role], sig_r[role], 1e-9)
        span = abs(p_right[role] - p_left[role])
        if span < cfg.min_range_sigma * sigma or span == 0.0:
            raise EncoderError(
                f"the {role} rod's encoder did not change between the walls (P_L = {p_left[role]:.1f}, "
                f"P_R = {p_right[role]:.1f} counts): is the motor connected and the encoder wired?"
            )
    return EncoderCalibration(p_left, p_right)
