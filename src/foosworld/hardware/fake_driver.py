"""A software motor driver speaking foosworld protocol 1 on a pseudo-terminal.

For tests and for trying the serial path without hardware; it is also a compact reference
for firmware writers (docs/hardware.md is the specification). Each simulated rod slides
between two walls in raw counts, at ``speed_counts_s`` times the commanded fraction; at a
wall it stalls (its encoder stops changing), which is what the wall-finding sweep looks for.

    python -m foosworld.hardware.fake_driver      # prints the port to pass as serial:PORT
    python -m foosworld.hardware.fake_driver --help

POSIX only (``os.openpty``). Time is the wall clock: it stands for a real device.
"""

from __future__ import annotations

import os
import select
import sys
import threading
import time
import tty
from dataclasses import dataclass, field

from foosworld.hardware.serial_rods import PROTOCOL_NAME, PROTOCOL_VERSION, VELOCITY_FULL_SCALE
from foosworld.lifetime import Closing


@dataclass
class FakeRod:
    """One rod: walls ``[lo, hi]`` in counts, position, and what it was told to do."""

    lo: int = 0
    hi: int = 4000
    position: float = 2000.0
    velocity: float = 0.0  # fraction of full speed, in velocity mode
    target: float | None = None  # counts, in position mode
    angle_mrad: int = 0

    def step(self, dt_s: float, speed_counts_s: float) -> None:
        if self.target is not None:
            err = self.target - self.position
            dx = max(-speed_counts_s * dt_s, min(speed_counts_s * dt_s, err))
        else:
            dx = self.velocity * speed_counts_s * dt_s
        self.position = min(max(self.position + dx, self.lo), self.hi)


@dataclass
class FakeMotorDriver(Closing):
    """The device end of a pseudo-terminal; ``port`` is the path the host opens.

    Fault switches (set them from a test): ``silent`` — read commands, never answer (a hung
    device); ``garbage`` — answer every command with this text instead; ``no_newline`` —
    replies lack the end of line; ``reply_delay_s`` — answer late; ``version`` — the protocol
    version it claims.
    """

    n_rods: int = 4
    speed_counts_s: float = 20000.0
    rods: list[FakeRod] = field(default_factory=list)
    silent: bool = False
    garbage: str | None = None
    no_newline: bool = False
    reply_delay_s: float = 0.0
    version: int = PROTOCOL_VERSION
    received: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.rods:
            self.rods = [
                FakeRod(lo=-1000 * i, hi=3000 + 500 * i, position=1000.0) for i in range(self.n_rods)
            ]
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: bytes as sent
        self.port = os.ttyname(self._slave)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t_last = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="fake-motor-driver", daemon=True)
        self._thread.start()

    # -- protocol -------------------------------------------------------------------
    def _advance(self) -> None:
        now = time.monotonic()
        dt, self._t_last = now - self._t_last, now
        for rod in self.rods:
            rod.step(dt, self.speed_counts_s)

    def handle(self, line: str) -> str:
        """The reply to one command line (the protocol, as a firmware would implement it)."""
        with self._lock:
            self._advance()
            parts = line.split()
            if not parts:
                return "ERR empty line"
            op, args = parts[0], parts[1:]
            if op == "P" and not args:
                return f"P {PROTOCOL_NAME} {self.version} {len(self.rods)}"
            if op == "E?" and not args:
                return "E " + " ".join(str(int(round(r.position))) for r in self.rods)
            if op == "S" and not args:
                for r in self.rods:
                    r.velocity, r.target = 0.0, None
                return "OK"
            if op in ("V", "M", "A"):
                if len(args) != 2:
                    return f"ERR syntax: {op} takes <rod> <value>"
                try:
                    i, value = int(args[0]), int(args[1])
                except ValueError:
                    return "ERR syntax: rod and value must be integers"
                if not 0 <= i < len(self.rods):
                    return f"ERR no rod {i}"
                rod = self.rods[i]
                if op == "V":
                    if abs(value) > VELOCITY_FULL_SCALE:
                        return f"ERR range: velocity {value} outside -1000..1000"
                    rod.velocity, rod.target = value / VELOCITY_FULL_SCALE, None
                elif op == "M":
                    rod.target = float(min(max(value, rod.lo), rod.hi))
                else:
                    if abs(value) > 3142:
                        return f"ERR range: angle {value} outside -3142..3142 mrad"
                    rod.angle_mrad = value
                return "OK"
            return f"ERR unknown command {op!r}"

    # -- pty loop -------------------------------------------------------------------
    def _run(self) -> None:
        buf = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.01)
            if not ready:
                continue
            try:
                buf += os.read(self._master, 1024)
            except OSError:
                return
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                line = raw.decode("ascii", errors="replace").strip()
                self.received.append(line)
                if self.silent:
                    continue
                reply = self.garbage if self.garbage is not None else self.handle(line)
                if self.reply_delay_s:
                    time.sleep(self.reply_delay_s)
                try:
                    os.write(self._master, (reply + ("" if self.no_newline else "\n")).encode("ascii"))
                except OSError:
                    return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


def main(argv: list[str] | None = None) -> int:
    """``python -m foosworld.hardware.fake_driver``: run a fake driver until Ctrl-C."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m foosworld.hardware.fake_driver",
        description="A software foosworld motor driver (protocol 1) on a pseudo-terminal, for dry "
        "runs without hardware: it prints the port to pass as --rods serial:PORT and runs until "
        "Ctrl-C. Each rod slides between two walls and stalls there, as the wall sweep expects. "
        "POSIX only.",
    )
    parser.add_argument("--rods", type=int, default=4, metavar="N", help="number of rods (default 4)")
    parser.add_argument(
        "--speed",
        type=float,
        default=20000.0,
        metavar="COUNTS_PER_S",
        help="full speed in encoder counts per second (default 20000)",
    )
    args = parser.parse_args(argv)
    if args.rods < 1:
        parser.error("--rods must be at least 1")
    if not args.speed > 0:
        parser.error("--speed must be positive")
    if not hasattr(os, "openpty"):
        print("the fake motor driver needs pseudo-terminals (a POSIX system)", file=sys.stderr)
        return 2
    with FakeMotorDriver(n_rods=args.rods, speed_counts_s=args.speed) as dev:
        try:  # Ctrl-C may come as soon as the line is read, before the print has returned
            print(f"fake foosworld motor driver on {dev.port} (Ctrl-C to end); try --rods serial:{dev.port}")
            sys.stdout.flush()
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
