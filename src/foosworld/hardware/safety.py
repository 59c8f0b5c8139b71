"""Safety around any :class:`foosworld.interfaces.Rods`: limits, a watchdog, stop on exit.

* :class:`RodLimits` / :class:`CommandLimiter` — every command range-limited (velocity to
  [−1, 1], angle to ±π, counts to the rod's [min, max] once the walls are known) and
  rate-limited per rod and axis: a command that comes sooner than ``min_interval_s`` after
  the last one sent on that axis is held back, and a newer one replaces it (coalescing), so
  the driver only ever sees the latest wish at a bounded rate. Held-back commands go out
  on the next call of any kind, or at :meth:`CommandLimiter.flush`.
* :class:`SafeRods` — a ``Rods`` wrapper applying those limits, a :meth:`SafeRods.watchdog`
  that stops every rod when the control loop stops kicking it, and a context manager that
  stops the motors on exit, on Ctrl-C and on any exception.

:class:`foosworld.hardware.serial_rods.SerialRods` uses the same :class:`CommandLimiter`.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal, Protocol

from foosworld.interfaces import Clock, CommandFunnel, Rods, WallClock
from foosworld.lifetime import Closing

log = logging.getLogger(__name__)

Kind = Literal["drive", "move_to", "set_angle"]
_AXIS: dict[str, str] = {"drive": "slide", "move_to": "slide", "set_angle": "angle"}


@dataclass(frozen=True)
class RodLimits:
    """Limits applied to every rod command.

    ``min_interval_s``: shortest time between two commands sent on one axis (slide or angle)
    of one rod; 0 disables rate limiting. ``max_velocity``: |velocity| bound (fraction of full
    speed). ``max_angle_rad``: |angle| bound. ``counts_margin``: how far inside the known
    walls a ``move_to`` target is kept, in counts.
    """

    min_interval_s: float = 0.005
    max_velocity: float = 1.0
    max_angle_rad: float = math.pi
    counts_margin: float = 0.0

    def __post_init__(self) -> None:
        if self.min_interval_s < 0 or not 0 < self.max_velocity <= 1 or self.max_angle_rad <= 0:
            raise ValueError(
                f"invalid rod limits {self}: need min_interval_s ≥ 0, 0 < max_velocity ≤ 1, max_angle_rad > 0"
            )


def counts_range_from_walls(
    p_left: Mapping[str, float], p_right: Mapping[str, float]
) -> dict[str, tuple[float, float]]:
    """[min, max] raw counts per role from the wall positions of encoder calibration (eq. 2).

    ``EncoderCalibration`` has them as ``.p_left`` and ``.p_right``; either may be the larger
    count, depending on the encoder's direction.
    """
    return {r: (min(p_left[r], p_right[r]), max(p_left[r], p_right[r])) for r in p_left}


class CommandLimiter:
    """Range and rate limits for one set of rods; sends through a callback.

    Parameters
    ----------
    roles
        The rods' roles; commands for any other role are a ValueError.
    clock
        Time for the rate limits.
    send
        ``send(kind, role, value)`` puts a limited command on the wire.
    limits
        The bounds.
    """

    def __init__(
        self,
        roles: tuple[str, ...],
        clock: Clock,
        send: Callable[[str, str, float], None],
        limits: RodLimits | None = None,
    ) -> None:
        self.roles = tuple(roles)
        self.limits = limits or RodLimits()
        self._clock = clock
        self._send = send
        self._last_sent_t: dict[tuple[str, str], float] = {}
        self._last_sent: dict[tuple[str, str], tuple[str, float]] = {}
        self._pending: dict[tuple[str, str], tuple[str, float]] = {}
        self.counts_range: dict[str, tuple[float, float]] = {}
        self._last_counts: dict[str, float] = {}
        self.n_coalesced = 0
        self.n_clipped = 0

    # -- limits ---------------------------------------------------------------------
    def set_counts_range(self, ranges: Mapping[str, tuple[float, float]]) -> None:
        """Raw-count [min, max] per role, once the walls are known (see :func:`counts_range_from_walls`)."""
        for role, (lo, hi) in ranges.items():
            self._check_role(role)
            if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
                raise ValueError(
                    f"counts range of the {role} rod must be finite with min < max, got {(lo, hi)}"
                )
            self.counts_range[role] = (float(lo), float(hi))

    def note_encoders(self, counts: Mapping[str, float]) -> None:
        """The latest readings, so a drive into a known wall is refused (see :meth:`limit`)."""
        self._last_counts.update(counts)

    def _check_role(self, role: str) -> None:
        if role not in self.roles:
            raise ValueError(
                f"unknown rod {role!r}: this table's controlled rods are {', '.join(self.roles)}"
            )

    def limit(self, kind: str, role: str, value: float) -> float:
        """The command's value clipped to the limits (ValueError for NaN or an unknown rod/kind)."""
        self._check_role(role)
        if kind not in _AXIS:
            raise ValueError(f"unknown rod command {kind!r}")
        v = float(value)
        if math.isnan(v):
            raise ValueError(f"{kind} of the {role} rod: the value is NaN (a bug upstream)")
        L = self.limits
        if kind == "drive":
            out = min(max(v, -L.max_velocity), L.max_velocity)
            rng, now = self.counts_range.get(role), self._last_counts.get(role)
            if rng is not None and now is not None:
                # do not push on into a wall we know: the stall current heats the motor
                lo, hi = rng
                if (out < 0 and now <= lo + L.counts_margin) or (out > 0 and now >= hi - L.counts_margin):
                    out = 0.0
        elif kind == "set_angle":
            out = min(max(v, -L.max_angle_rad), L.max_angle_rad)
        else:
            if math.isinf(v):
                raise ValueError(f"move_to of the {role} rod: the target is infinite")
            out = v
            if role in self.counts_range:
                lo, hi = self.counts_range[role]
                m = min(L.counts_margin, 0.5 * (hi - lo))
                out = min(max(v, lo + m), hi - m)
        if out != v:
            self.n_clipped += 1
        return out

    # -- rate -----------------------------------------------------------------------
    def submit(self, kind: str, role: str, value: float) -> None:
        """Limit a command; send it now if its axis is free, else hold it (replacing an older one)."""
        v = self.limit(kind, role, value)
        key = (role, _AXIS[kind])
        now = self._clock.now()
        self.flush(now)
        if self._last_sent.get(key) == (kind, v) and key not in self._pending:
            return  # the driver already does exactly this
        last = self._last_sent_t.get(key)
        if last is None or now - last >= self.limits.min_interval_s:
            self._pending.pop(key, None)
            self._emit(key, kind, v, now)
        else:
            if key in self._pending:
                self.n_coalesced += 1
            self._pending[key] = (kind, v)

    def _emit(self, key: tuple[str, str], kind: str, v: float, now: float) -> None:
        self._send(kind, key[0], v)
        self._last_sent_t[key] = now
        self._last_sent[key] = (kind, v)

    def flush(self, now: float | None = None, force: bool = False) -> None:
        """Send every held-back command whose axis is free again (all of them with ``force``)."""
        if not self._pending:
            return
        now = self._clock.now() if now is None else now
        for key, (kind, v) in list(self._pending.items()):
            last = self._last_sent_t.get(key)
            if force or last is None or now - last >= self.limits.min_interval_s:
                del self._pending[key]
                if self._last_sent.get(key) != (kind, v):
                    self._emit(key, kind, v, now)

    @property
    def pending(self) -> dict[tuple[str, str], tuple[str, float]]:
        """Held-back commands: (role, axis) → (kind, value)."""
        return dict(self._pending)

    def stopped(self) -> None:
        """Every motor was just stopped: forget held-back commands and what the driver was doing."""
        self._pending.clear()
        self._last_sent.clear()


class Watchdog(Closing):
    """Stops every rod when :meth:`kick` is not called within ``timeout_s``.

    With a background thread (wall-clock hardware) it checks on its own; in simulated time
    call :meth:`check` with the clock's time. After it trips, :class:`SafeRods` refuses motion
    commands until the next :meth:`kick`. With ``kick_on_calls`` every call on the rods
    kicks it (the host stopped talking to the rods → they stop; the next call goes through):
    for phases without a loop to kick it, like calibration.
    """

    def __init__(self, rods: SafeRods, timeout_s: float, thread: bool, kick_on_calls: bool = False) -> None:
        if timeout_s <= 0:
            raise ValueError(f"watchdog timeout must be positive, got {timeout_s} s")
        self.timeout_s = float(timeout_s)
        self.kick_on_calls = bool(kick_on_calls)
        self._rods = rods
        self._last_kick = rods.clock.now()
        self.tripped = False
        self.n_trips = 0
        self._lock = threading.Lock()
        self._stop_event = threading.Event()
        self._thread: threading.Thread | None = None
        if thread:
            self._thread = threading.Thread(target=self._run, name="foosworld-watchdog", daemon=True)
            self._thread.start()

    def kick(self) -> None:
        """The control loop is alive; re-arms a tripped watchdog."""
        with self._lock:
            self._last_kick = self._rods.clock.now()
            self.tripped = False

    def check(self, now: float | None = None) -> bool:
        """Trip (stop every rod) if the last kick is older than the timeout. Returns ``tripped``."""
        now = self._rods.clock.now() if now is None else now
        with self._lock:
            late = not self.tripped and now - self._last_kick > self.timeout_s
            if late:
                self.tripped = True
        if late and self.kick_on_calls:  # expected while the host computes: not alarming
            log.info("rods idle for %.1f s: stopped (the next command moves them again)", self.timeout_s)
        elif late:
            log.warning(
                "watchdog: no kick for %.0f ms (limit %.0f ms): stopping every rod",
                1000 * (now - self._last_kick),
                1000 * self.timeout_s,
            )
        if late:
            try:
                self._rods._stop_inner()
            finally:  # counted once the stop went out (what a caller waiting on it expects)
                with self._lock:
                    self.n_trips += 1
        return self.tripped

    def _run(self) -> None:
        period = max(self.timeout_s / 4.0, 0.001)
        while not self._stop_event.wait(period):
            try:
                self.check()
            except Exception:  # the driver itself failed; the main loop will hear of it
                log.exception("watchdog: stopping the rods failed")

    def close(self) -> None:
        """End the background thread (if any)."""
        self._stop_event.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)


class SafeRods(Closing, CommandFunnel):
    """A :class:`Rods` wrapper: limits on every command, a watchdog, stop on exit.

    Parameters
    ----------
    inner
        The rods to protect (a driver, the simulator, anything implementing ``Rods``).
    clock
        Time for rate limits and the watchdog (default :class:`WallClock`).
    limits
        Range and rate limits (:class:`RodLimits`).
    counts_range
        Raw-count [min, max] per role if already known; later :meth:`set_counts_range`.

    Examples
    --------
    >>> with SafeRods(SerialRods("/dev/ttyUSB0"), WallClock()) as rods:   # doctest: +SKIP
    ...     dog = rods.watchdog(0.1)
    ...     while playing:
    ...         dog.kick(); rods.move_to("keeper", target)
    """

    def __init__(
        self,
        inner: Rods,
        clock: Clock | None = None,
        limits: RodLimits | None = None,
        counts_range: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        self.inner = inner
        self.clock = clock or WallClock()
        self._lock = threading.RLock()
        self._limiter = CommandLimiter(tuple(inner.roles), self.clock, self._send_inner, limits)
        if counts_range:
            self._limiter.set_counts_range(counts_range)
        self._watchdog: Watchdog | None = None
        self.n_refused = 0

    # -- Rods -----------------------------------------------------------------------
    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.inner.roles)

    @property
    def limiter(self) -> CommandLimiter:
        return self._limiter

    def set_counts_range(self, ranges: Mapping[str, tuple[float, float]]) -> None:
        """Clip ``move_to`` targets to these raw-count ranges from now on."""
        with self._lock:
            self._limiter.set_counts_range(ranges)

    def read_encoders(self) -> dict[str, float]:
        with self._lock:
            self._activity()
            self._limiter.flush()
            counts = self.inner.read_encoders()
            self._limiter.note_encoders(counts)
            return counts

    def stop(self) -> None:
        """Stop every motor now (never rate-limited; drops held-back commands)."""
        self._stop_inner()

    def flush(self) -> None:
        """Send held-back commands whose rate limit has passed."""
        with self._lock:
            self._limiter.flush()

    # -- internals ------------------------------------------------------------------
    def _activity(self) -> None:
        if self._watchdog is not None and self._watchdog.kick_on_calls:
            self._watchdog.kick()

    def command(self, kind: str, role: str, value: float) -> None:
        with self._lock:
            self._activity()
            if self._watchdog is not None and self._watchdog.tripped:
                self._limiter.limit(kind, role, value)  # still validate
                self.n_refused += 1
                return
            self._limiter.submit(kind, role, value)

    def _send_inner(self, kind: str, role: str, value: float) -> None:
        getattr(self.inner, kind)(role, value)

    def _stop_inner(self) -> None:
        with self._lock:
            self._limiter.stopped()
            self.inner.stop()

    # -- watchdog and lifetime ------------------------------------------------------
    def watchdog(self, timeout_s: float, thread: bool | None = None, kick_on_calls: bool = False) -> Watchdog:
        """Arm a watchdog (replacing any): every rod stops if a kick is late by ``timeout_s``.

        ``thread``: check in a background thread; default only when the clock is the wall
        clock (in simulated time, call :meth:`Watchdog.check` from the loop instead).
        ``kick_on_calls``: every call on these rods is a kick (see :class:`Watchdog`).
        """
        if self._watchdog is not None:
            self._watchdog.close()
        use_thread = isinstance(self.clock, WallClock) if thread is None else thread
        self._watchdog = Watchdog(self, timeout_s, use_thread, kick_on_calls)
        return self._watchdog

    def close(self) -> None:
        """Stop the watchdog thread and every motor."""
        if self._watchdog is not None:
            self._watchdog.close()
        self._stop_inner()

    def closing_what(self) -> str:
        return "stop the rods"


QUIET_STOP_S = 1.0
"""Before the play loop runs: no call on the rods for this long stops them (a camera that
hangs mid-sweep)."""


class _Closable(Protocol):
    def close(self) -> None: ...


def shut_down(
    watchdog: Watchdog | None,
    rods: Rods,
    safe: SafeRods | None,
    recorder: _Closable | None,
    sim: _Closable | None,
) -> str | None:
    """Stop the motors first, whatever else fails; then finish the recording and the simulator.

    Returns the recording's error, if its writer failed (raising here, in a ``finally``,
    would hide the error that ended the session).
    """
    from foosworld.recording import RecordingError

    error = None
    try:
        if watchdog is not None:  # the one armed (arming another closes the previous)
            watchdog.close()
        rods.stop()
    finally:
        try:
            if safe is not None and hasattr(safe.inner, "close"):
                safe.inner.close()  # the serial port (it stops the motors once more)
            if recorder is not None:
                try:
                    recorder.close()
                except RecordingError as exc:
                    error = str(exc)
        finally:
            if sim is not None:
                sim.close()
    return error
