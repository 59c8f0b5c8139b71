"""Motor drivers as :class:`foosworld.interfaces.Rods`: a serial line protocol, and none at all.

:class:`SerialRods` speaks the *foosworld motor protocol, version 1* (docs/hardware.md has
the full grammar, for firmware writers): one ASCII line per command, one reply line per
command, host waits for each reply.

=============================  ===========================  ======================================
host → driver                  driver → host                meaning
=============================  ===========================  ======================================
``P``                          ``P foosworld 1 <n_rods>``   ping: protocol name, version, rods
``E?``                         ``E <c0> <c1> … <cn-1>``     raw encoder counts, rod order
``V <rod> <permille>``         ``OK``                       velocity, −1000…1000 of full speed
``M <rod> <counts>``           ``OK``                       move to a raw encoder target
``A <rod> <millirad>``         ``OK``                       rod angle, −3142…3142 mrad
``S``                          ``OK``                       stop every motor
(any)                          ``ERR <reason>``             refused; reason is free text
=============================  ===========================  ======================================

Rods are numbered 0… in the order of ``roles``. Negative velocity is towards the α = 0 wall.

:class:`NoRods` is the ``none`` backend for vision-only runs; :func:`open_rods` turns a
``--rods`` spec into either.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from foosworld.hardware.errors import DeviceError
from foosworld.hardware.safety import CommandLimiter, RodLimits
from foosworld.interfaces import Clock, CommandFunnel, WallClock
from foosworld.lifetime import Closing
from foosworld.topology import ROLES

log = logging.getLogger(__name__)

PROTOCOL_NAME = "foosworld"
PROTOCOL_VERSION = 1
VELOCITY_FULL_SCALE = 1000  # V takes per-mille of full speed
MAX_LINE_BYTES = 128


def format_command(kind: str, rod: int, value: float) -> str:
    """The wire line (without newline) for a limited command; integers only on the wire."""
    if kind == "drive":
        return f"V {rod} {int(round(value * VELOCITY_FULL_SCALE))}"
    if kind == "move_to":
        return f"M {rod} {int(round(value))}"
    if kind == "set_angle":
        return f"A {rod} {int(round(value * 1000.0))}"
    raise ValueError(f"unknown rod command {kind!r}")


class SerialRods(Closing, CommandFunnel):
    """The controlled rods behind a motor driver on a serial port (foosworld protocol 1).

    Parameters
    ----------
    port
        The serial device, e.g. ``/dev/ttyUSB0`` or ``COM3``.
    baudrate
        Line speed; the driver's firmware must use the same.
    roles
        The controlled rods, in the driver's rod order 0, 1, ….
    timeout_s
        Longest wait for one reply line.
    retries
        Re-sends after a timeout before giving up (every command is idempotent: absolute
        targets, stop, queries), with the input discarded first so a late reply cannot be
        taken for the next one.
    connect_timeout_s
        How long the first ping may keep failing (boards that reset when the port opens,
        like Arduinos, need ~2 s to boot).
    limits
        Range and rate limits on every command (:class:`RodLimits`).
    clock
        Time for the rate limits (default :class:`WallClock`).
    serial_port
        An already-open pyserial-like object (``write``, ``readline``, ``reset_input_buffer``,
        ``close``) instead of opening ``port``; for tests and exotic transports.

    Raises
    ------
    DeviceError
        The port cannot be opened, or nothing that speaks the protocol answers on it.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        roles: tuple[str, ...] = ROLES,
        timeout_s: float = 0.05,
        retries: int = 1,
        connect_timeout_s: float = 2.5,
        limits: RodLimits | None = None,
        clock: Clock | None = None,
        serial_port: Any = None,
    ) -> None:
        self.port = port
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self._roles = tuple(roles)
        self._lock = threading.RLock()
        self.log: deque[tuple[str, str]] = deque(maxlen=200)  # (sent, reply), newest last
        self.n_timeouts = 0
        self.consecutive_failures = 0
        self._first_failure: str | None = None  # since the last call that worked
        self._failures_since = 0
        if serial_port is not None:
            self._ser = serial_port
        else:
            try:
                import serial  # type: ignore[import-untyped]
            except ImportError:
                raise DeviceError("serial motor drivers need pyserial: pip install pyserial") from None
            try:
                self._ser = serial.Serial(
                    port, baudrate, timeout=self.timeout_s, write_timeout=self.timeout_s
                )
            except (serial.SerialException, OSError) as exc:
                raise DeviceError(
                    f"could not open the motor driver port {port}: {exc}; is it plugged in, and may you use "
                    "it (Linux: be in the 'dialout' group)?"
                ) from exc
        self._limiter = CommandLimiter(self._roles, clock or WallClock(), self._send_command, limits)
        self.firmware = self._handshake(connect_timeout_s)

    # -- wire -----------------------------------------------------------------------
    def _readline(self) -> str:
        """One reply line, or '' after ``timeout_s`` (partial lines count as none)."""
        deadline = time.monotonic() + self.timeout_s
        buf = b""
        while True:
            chunk = self._ser.readline()
            buf += chunk
            if buf.endswith(b"\n"):
                return buf.decode("ascii", errors="replace").strip()
            if len(buf) > MAX_LINE_BYTES:
                return buf[:MAX_LINE_BYTES].decode("ascii", errors="replace") + "…(no end of line)"
            if time.monotonic() >= deadline:
                if buf:
                    return buf.decode("ascii", errors="replace").strip() + "…(no end of line)"
                return ""

    def transact(self, line: str, expect: tuple[str, ...] = ()) -> str:
        """Send one command line and return the driver's reply line.

        Input waiting before the write can only be a reply that came too late for an
        earlier command, so it is discarded. A reply that does not start with one of
        ``expect`` (e.g. a late ``E …`` racing an ``M``) is set aside for one more line.

        Raises
        ------
        DeviceError
            No complete reply within ``timeout_s`` (after ``retries`` re-sends).
        """
        with self._lock:
            for _attempt in range(self.retries + 1):
                try:
                    self._discard_input()
                    self._ser.write((line + "\n").encode("ascii"))
                    reply = self._readline()
                    if expect and reply and not reply.startswith(expect):
                        reply = self._readline() or reply
                except Exception as exc:  # pyserial: SerialException, SerialTimeoutException, OSError
                    self.consecutive_failures += 1
                    raise DeviceError(
                        f"motor driver on {self.port} failed while sending {line!r}: {exc}; was it unplugged?"
                    ) from exc
                if reply and not reply.endswith("(no end of line)"):
                    self.consecutive_failures = 0
                    self.log.append((line, reply))
                    return reply
                self.n_timeouts += 1
                self.log.append((line, reply or "<timeout>"))
                self._discard_input()
                if reply:  # garbage that never ended: do not retry into a confused device
                    self.consecutive_failures += 1
                    raise DeviceError(
                        f"motor driver on {self.port} answered {line!r} with {reply!r}: a reply "
                        "must be one line ending in a newline; check the baud rate and firmware"
                    )
            self.consecutive_failures += 1
            tries = f" ({self.retries + 1} tries)" if self.retries else ""
            raise DeviceError(
                f"motor driver on {self.port} did not answer {line!r} within "
                f"{1000 * self.timeout_s:.0f} ms{tries}: check the cable and the firmware"
            )

    def _discard_input(self) -> None:
        try:
            self._ser.reset_input_buffer()
        except Exception:  # a vanished port: the next write will say so
            pass

    def _command(self, line: str) -> None:
        reply = self.transact(line, expect=("OK", "ERR"))
        if reply == "OK":
            return
        if reply.startswith("ERR"):
            reason = reply[3:].strip() or "no reason given"
            raise DeviceError(f"motor driver on {self.port} refused {line!r}: {reason}")
        raise DeviceError(
            f"motor driver on {self.port} answered {line!r} with {reply!r}; expected 'OK' or "
            "'ERR <reason>' (is another program talking to it, or is the firmware another "
            "protocol?)"
        )

    def _handshake(self, connect_timeout_s: float) -> str:
        deadline = time.monotonic() + connect_timeout_s
        self._discard_input()
        while True:
            try:
                reply = self.transact("P", expect=("P ", "ERR"))
                break
            except DeviceError:
                if time.monotonic() >= deadline:
                    raise DeviceError(
                        f"no foosworld motor driver answers on {self.port}: nothing replied to 'P' within "
                        f"{connect_timeout_s:.1f} s; check the port, the baud rate and that the firmware "
                        "speaks the foosworld protocol (docs/hardware.md)"
                    ) from None
        parts = reply.split()
        if len(parts) < 3 or parts[0] != "P" or parts[1] != PROTOCOL_NAME:
            raise DeviceError(
                f"the device on {self.port} answered 'P' with {reply!r}, not "
                f"'P {PROTOCOL_NAME} {PROTOCOL_VERSION} <n_rods>': is it a foosworld motor driver?"
            )
        if parts[2] != str(PROTOCOL_VERSION):
            raise DeviceError(
                f"motor driver on {self.port} speaks foosworld protocol {parts[2]}; this foosworld "
                f"speaks {PROTOCOL_VERSION}: update the firmware or foosworld"
            )
        if len(parts) >= 4:
            try:
                n = int(parts[3])
            except ValueError:
                raise DeviceError(
                    f"motor driver on {self.port} gave rod count {parts[3]!r} in {reply!r}"
                ) from None
            if n < len(self._roles):
                raise DeviceError(
                    f"motor driver on {self.port} drives {n} rods but {len(self._roles)} are "
                    f"configured ({', '.join(self._roles)}): configure fewer roles or fix the "
                    "firmware"
                )
        return reply

    @contextmanager
    def _naming_the_first_failure(self) -> Iterator[None]:
        """A call's DeviceError names the first call that failed since one last worked.

        A driver that dies mid-sweep fails every command after the one it died on — the
        clean-up's stop and zero velocities too — and the error that reaches the user is the
        last of them: it must say what failed first.
        """
        try:
            yield
        except DeviceError as exc:
            if self._first_failure is None:
                self._first_failure, self._failures_since = str(exc), 0
                raise
            self._failures_since += 1
            last = str(exc).removeprefix(f"motor driver on {self.port} ")
            raise DeviceError(
                f"{self._first_failure} (and {self._failures_since} command(s) after it failed "
                f"too, the last: {last})"
            ) from exc
        self._first_failure = None

    def _send_command(self, kind: str, role: str, value: float) -> None:
        self._command(format_command(kind, self._roles.index(role), value))

    # -- Rods -----------------------------------------------------------------------
    @property
    def roles(self) -> tuple[str, ...]:
        return self._roles

    @property
    def limiter(self) -> CommandLimiter:
        """The range and rate limits (e.g. ``rods.limiter.set_counts_range(...)`` after calibration)."""
        return self._limiter

    def ping(self) -> str:
        """The driver's answer to ``P``; raises :class:`DeviceError` if it is gone."""
        with self._lock, self._naming_the_first_failure():
            return self.transact("P")

    def read_encoders(self) -> dict[str, float]:
        """Raw counts of every rod (held-back commands are sent first)."""
        with self._lock, self._naming_the_first_failure():
            self._limiter.flush()
            reply = self.transact("E?", expect=("E ", "ERR"))
            parts = reply.split()
            n = len(self._roles)
            if reply.startswith("ERR"):
                raise DeviceError(
                    f"motor driver on {self.port} could not read the encoders: {reply[3:].strip()}"
                )
            if len(parts) < n + 1 or parts[0] != "E":
                raise DeviceError(
                    f"motor driver on {self.port} answered 'E?' with {reply!r}; expected "
                    f"'E' and {n} encoder counts"
                )
            try:
                values = [float(p) for p in parts[1 : n + 1]]
            except ValueError:
                raise DeviceError(
                    f"motor driver on {self.port} answered 'E?' with {reply!r}: the counts must be numbers"
                ) from None
            if not all(math.isfinite(v) for v in values):
                raise DeviceError(f"motor driver on {self.port} reported non-finite encoder counts {reply!r}")
            counts = dict(zip(self._roles, values, strict=True))
            self._limiter.note_encoders(counts)
            return counts

    def command(self, kind: str, role: str, value: float) -> None:
        with self._lock, self._naming_the_first_failure():
            self._limiter.submit(kind, role, value)

    def stop(self) -> None:
        """Stop every motor now (``S``; never rate-limited)."""
        with self._lock, self._naming_the_first_failure():
            self._limiter.stopped()
            self._command("S")

    def flush(self) -> None:
        """Send held-back (rate-limited) commands that are due."""
        with self._lock, self._naming_the_first_failure():
            self._limiter.flush()

    def close(self) -> None:
        """Stop the motors (best effort) and close the port."""
        with self._lock:
            try:
                self.stop()
            except DeviceError as exc:
                log.warning("could not stop the rods before closing %s: %s", self.port, exc)
            finally:
                self._ser.close()


class NoRods(CommandFunnel):
    """The ``none`` backend: accepts every command, moves nothing, reports fixed encoders.

    For vision-only runs (tracking with a saved world model, a camera without motors).
    Calibration needs moving rods, so it fails on these with an :class:`EncoderError`.

    Parameters
    ----------
    roles
        The rods to pretend to have.
    counts
        The fixed raw count each reports (default 0).
    """

    def __init__(self, roles: tuple[str, ...] = ROLES, counts: dict[str, float] | None = None) -> None:
        self._roles = tuple(roles)
        self._counts = {r: float((counts or {}).get(r, 0.0)) for r in self._roles}
        self.commands: deque[tuple[str, str | None, float | None]] = deque(maxlen=1000)

    @property
    def roles(self) -> tuple[str, ...]:
        return self._roles

    def _check(self, role: str) -> None:
        if role not in self._roles:
            raise ValueError(
                f"unknown rod {role!r}: this table's controlled rods are {', '.join(self._roles)}"
            )

    def read_encoders(self) -> dict[str, float]:
        return dict(self._counts)

    def command(self, kind: str, role: str, value: float) -> None:
        self._check(role)
        self.commands.append((kind, role, float(value)))

    def stop(self) -> None:
        self.commands.append(("stop", None, None))


def open_rods(
    spec: str, roles: tuple[str, ...] = ROLES, clock: Clock | None = None, timeout_s: float = 0.05
) -> SerialRods | NoRods:
    """The rods a ``--rods`` spec names: ``none``, ``serial:PORT`` or ``serial:PORT@BAUD``.

    ``serial:/dev/ttyUSB0``, ``serial:COM3@57600``. (The simulator's rods come with its frames
    and clock, so ``sim`` is handled by the caller.)
    """
    s = spec.strip()
    if s.lower() == "none":
        return NoRods(roles)
    if s.lower().startswith("serial:"):
        rest = s[len("serial:") :]
        port, _, baud = rest.rpartition("@") if "@" in rest else (rest, "", "")
        if not port:
            raise ValueError(f"--rods {spec!r}: give the port, e.g. serial:/dev/ttyUSB0")
        try:
            baudrate = int(baud) if baud else 115200
        except ValueError:
            raise ValueError(
                f"--rods {spec!r}: baud rate {baud!r} is not a number (serial:PORT@115200)"
            ) from None
        return SerialRods(port, baudrate, roles=roles, timeout_s=timeout_s, clock=clock)
    raise ValueError(
        f"--rods {spec!r}: use 'none' (no motors) or 'serial:PORT[@BAUD]', e.g. serial:/dev/ttyUSB0"
    )
