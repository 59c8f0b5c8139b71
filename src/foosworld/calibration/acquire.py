"""Calibration's acquisition: the only calibration code that drives the table (METHOD §7, part 1).

Through the three interfaces only — :class:`Rods`, :class:`FrameSource`, :class:`Clock` —
so the simulator, a real table or a recording all work the same:

1. Encoder calibration (METHOD §4, eq. 2): every controlled rod is driven slowly to its
   left wall until its encoder stops changing, then to its right wall. From then on
   ``α = (P − P_L) / (P_R − P_L)``. All rods move at once: that motion is also what first
   identifies the foosmen (METHOD §5), so frames are grabbed during the sweep.
2. The rods to known α's (L = 0, R = 1 and a few between), each settled, and frames grabbed.

What the frames show is worked out elsewhere (:mod:`foosworld.calibration.pipeline`,
:mod:`foosworld.calibration.solve`); nothing here looks at an image.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from foosworld.errors import EncoderError
from foosworld.interfaces import Clock, FrameSource, Rods
from foosworld.progress import Progress
from foosworld.world import EncoderCalibration


@dataclass(frozen=True)
class SweepSettings:
    """How the walls are found: slow drive, a stall window, a time bound per sweep."""

    speed: float = 0.25  # fraction of the driver's full speed
    poll_s: float = 0.01
    window_s: float = 0.3  # an encoder that moves less than its own noise over this is stalled
    timeout_s: float = 20.0  # per sweep; a rod that never settles ends in EncoderError
    min_range_sigma: float = 50.0  # P_R − P_L must exceed this many noise sigmas


def _stalled(samples: np.ndarray, times_s: np.ndarray | None = None) -> tuple[bool, float]:
    """Has the encoder stopped over this window? Returns (stalled, noise σ).

    The noise σ comes from successive differences (median absolute deviation), which a
    steady motion does not inflate. The rod has stopped when the two halves of the
    window differ by less than that noise can explain. With the polls' times, each
    difference is scaled to the median poll interval first: a busy host (or a USB link)
    polls unevenly, and a steady motion's differences then vary with the intervals, which
    would read as noise and call a moving rod stalled.
    """
    d = np.diff(samples)
    if times_s is not None:
        dt = np.diff(np.asarray(times_s, float))
        if len(dt) == len(d) and np.all(dt > 0):
            d = d * (float(np.median(dt)) / dt)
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
            before = clock.now()
            counts = rods.read_encoders()
            now = clock.now()
            times.append(0.5 * (before + now))  # the driver read its counts in between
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
                stalled, sigma = _stalled(window, np.asarray(times[-n_win:]))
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


@dataclass(frozen=True)
class AcquireSettings:
    """Where the rods go and how often frames are grabbed."""

    sweep: SweepSettings = field(default_factory=SweepSettings)
    alphas: tuple[float, ...] = (0.0, 1.0, 0.15, 0.35, 0.5, 0.65, 0.85)  # L and R, then more data
    frames_per_position: int = 1
    settle_timeout_s: float = 3.0
    capture_period_s: float = 0.04  # frames grabbed while the rods sweep, for motion
    rest_capture_period_s: float = 0.25  # ... and while they rest against a wall


@dataclass(frozen=True)
class Captures:
    """What the table showed: frames during the sweep and with the rods at rest.

    ``background``: one frame before anything moved. ``sweep_frames`` with the raw
    ``sweep_counts`` at which each was grabbed. ``still``: α → the frames grabbed with every
    rod settled at that α (``frames_per_position`` of them), in ``AcquireSettings.alphas`` order.
    """

    image_size_px: tuple[int, int]
    background: np.ndarray
    sweep_frames: tuple[np.ndarray, ...]
    sweep_counts: tuple[dict[str, float], ...]
    encoders: EncoderCalibration
    still: dict[float, tuple[np.ndarray, ...]]


def wait_settled(rods: Rods, clock: Clock, targets: dict[str, float], timeout_s: float) -> None:
    """Poll until every rod is at its target (or stalled at a wall), within a time bound."""
    t0 = clock.now()
    last: dict[str, float] | None = None
    span = {r: max(abs(t), 1.0) for r, t in targets.items()}
    while clock.now() - t0 < timeout_s:
        clock.sleep(0.05)
        now = rods.read_encoders()
        if last is not None and all(abs(now[r] - last[r]) < 1e-4 * span[r] + 2.0 for r in targets):
            return
        last = now
    # Not fatal: a rod still creeping gives a slightly blurred position.


def acquire(frames: FrameSource, rods: Rods, clock: Clock, cfg: AcquireSettings, say: Progress) -> Captures:
    """Sweep the rods wall to wall (eq. 2), then hold them at every α and grab frames.

    An :class:`EncoderError` says which rod never settled within the time bound, or whose
    encoder never changed.
    """
    say("encoders: driving every rod to its left wall, then its right (eq. 2)")
    background = frames.grab().image
    sweep_frames: list[np.ndarray] = []
    sweep_counts: list[dict[str, float]] = []
    last_capture = [-np.inf]

    def capture(counts: dict[str, float]) -> None:
        # Densely while the rods move, rarely while they rest against a wall: the
        # frames must show the foosmen spread over their strokes (motion, static mask).
        dt = clock.now() - last_capture[0]
        moved = not sweep_counts or any(abs(counts[r] - sweep_counts[-1][r]) > 2.0 for r in counts)
        if dt >= cfg.capture_period_s and (moved or dt >= cfg.rest_capture_period_s):
            last_capture[0] = clock.now()
            sweep_frames.append(frames.grab().image)
            sweep_counts.append(dict(counts))

    encoders = calibrate_encoders(rods, clock, cfg.sweep, on_poll=capture)
    say(f"rods to {len(cfg.alphas)} positions between the walls, {cfg.frames_per_position} frame(s) each")
    still: dict[float, tuple[np.ndarray, ...]] = {}
    for a in cfg.alphas:
        targets = {r: encoders.counts(r, a) for r in rods.roles}
        for r, c in targets.items():
            rods.move_to(r, c)
        wait_settled(rods, clock, targets, cfg.settle_timeout_s)
        still[a] = tuple(frames.grab().image for _ in range(max(1, cfg.frames_per_position)))
    W, H = frames.image_size_px
    return Captures((int(W), int(H)), background, tuple(sweep_frames), tuple(sweep_counts), encoders, still)
