"""Replay: a recording read back as a FrameSource + Rods + Clock (semantics in :mod:`foosworld.recording`)."""

from __future__ import annotations

import bisect
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from foosworld.errors import DeviceError
from foosworld.interfaces import CommandFunnel, Frame, FrameError, clip_roi_px, crop_frame
from foosworld.recording.record import FORMAT_NAME, FORMAT_VERSION

TIE_S = 1e-6  # events closer than this count as simultaneous
SNAP_S = 4e-4  # a slept-to time this close to a recorded one becomes that one (under a sim step)


class ReplayClock:
    """A :class:`Clock` that moves only when slept on (or to a later looked-up event).

    After a sleep the time snaps to a recorded event time within :data:`SNAP_S`: the live
    clock summed its steps in another order, and a consumer comparing times (``now − last ≥
    period``) must see the very same floats to take the same decisions.
    """

    def __init__(self, t_start: float, recorded_times_s: list[float] | None = None) -> None:
        self._t = float(t_start)
        self._times = sorted(recorded_times_s or [])

    def now(self) -> float:
        return self._t

    def sleep(self, dt_s: float) -> None:
        if dt_s <= 0:
            return
        t = self._t + float(dt_s)
        i = bisect.bisect_left(self._times, t)
        near = [self._times[j] for j in (i - 1, i) if 0 <= j < len(self._times)]
        snap = min(near, key=lambda x: abs(x - t), default=None)
        if snap is not None and abs(snap - t) <= SNAP_S and snap > self._t:
            t = snap
        self._t = t

    def advance_to(self, t: float) -> None:
        self._t = max(self._t, float(t))


class _Track:
    """Events of one kind, sorted by time; nearest-in-time lookup, simultaneous ones in order."""

    def __init__(self, events: list[dict[str, Any]]) -> None:
        self.events = sorted(events, key=lambda e: e["t"])  # stable: recorded order within a time
        self.times = [float(e["t"]) for e in self.events]
        self.used = [False] * len(self.events)

    def nearest(self, t: float, ok: Callable[[dict[str, Any]], bool] | None = None) -> int | None:
        """Index of the nearest event accepted by ``ok`` (not yet marked used)."""
        n = len(self.times)
        if n == 0:
            return None
        i = bisect.bisect_left(self.times, t)
        best: int | None = None
        for j in range(i - 1, -1, -1):  # nearest acceptable on the left
            if ok is None or ok(self.events[j]):
                best = j
                break
        for j in range(i, n):  # … and on the right
            if ok is None or ok(self.events[j]):
                if best is None or abs(self.times[j] - t) < abs(self.times[best] - t) - TIE_S:
                    best = j
                break
        if best is None:
            return None
        # among simultaneous acceptable events, the first not handed out yet (else the last)
        t_best = self.times[best]
        lo = bisect.bisect_left(self.times, t_best - TIE_S)
        hi = bisect.bisect_right(self.times, t_best + TIE_S)
        block = [j for j in range(lo, hi) if ok is None or ok(self.events[j])]
        return next((j for j in block if not self.used[j]), block[-1])


class ReplayFrames:
    """The frames of a recording as a :class:`FrameSource` on a :class:`ReplayClock`."""

    def __init__(self, replay: Replay) -> None:
        self._r = replay
        self._cache: dict[str, np.ndarray] = {}

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self._r.image_size_px

    def _load(self, event: dict[str, Any]) -> Frame:
        name = event["file"]
        image = self._cache.get(name)
        if image is None:
            path = self._r.directory / name
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise FrameError(
                    f"recording {self._r.directory}: could not read {path}; is the recording complete?"
                )
            if len(self._cache) > 8:
                self._cache.pop(next(iter(self._cache)))
            self._cache[name] = image
        return Frame(image, float(event["timestamp_s"]), tuple(event["roi_px"]), int(event["index"]))

    def grab(self) -> Frame:
        track = self._r.tracks["grab"]
        j = track.nearest(self._r.clock.now())
        if j is None:
            raise FrameError(f"recording {self._r.directory} has no full frames")
        return self._load(self._r.take(track, j))

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        req = clip_roi_px(x0, y0, w, h, self.image_size_px)
        request = [int(x0), int(y0), int(w), int(h)]

        def holds(e: dict[str, Any]) -> bool:
            if e["kind"] == "frame_error":
                return e.get("request_px") == request
            rx, ry, rw, rh = e["roi_px"]
            return rx <= req[0] and ry <= req[1] and req[0] + req[2] <= rx + rw and req[1] + req[3] <= ry + rh

        now = self._r.clock.now()
        options = []
        for name in ("roi", "grab"):
            track = self._r.tracks[name]
            j = track.nearest(now, holds if name == "roi" else (lambda e: e["kind"] == "frame"))
            if j is not None:
                options.append((abs(track.times[j] - now), name != "roi", track, j))
        if not options:
            raise FrameError(f"recording {self._r.directory} has no frame holding the region {tuple(req)}")
        _, _, track, j = min(options, key=lambda o: (o[0], o[1]))
        return crop_frame(self._load(self._r.take(track, j)), *req)


COMMAND_OPS = ("drive", "move_to", "set_angle", "stop")


class ReplayRods(CommandFunnel):
    """The rods of a recording: recorded encoder readings; commands checked and logged only.

    A call that raised in the live session (an ``error`` event: the motor driver died, say)
    raises again here, with the recorded message, when the replay reaches it: the nearest
    recorded reading (or command of that op and rod) is that error.
    """

    def __init__(self, replay: Replay) -> None:
        self._r = replay
        self.commands: list[tuple[float, str, str | None, float | None]] = []  # (t, op, role, value)

    @property
    def roles(self) -> tuple[str, ...]:
        return self._r.roles

    def read_encoders(self) -> dict[str, float]:
        track = self._r.tracks["encoders"]
        j = track.nearest(self._r.clock.now())
        if j is None:
            raise ValueError(
                f"recording {self._r.directory} has no encoder readings (it was made without "
                "rods); calibration needs them"
            )
        event = self._r.take(track, j)
        return {r: float(event["counts"][r]) for r in self.roles}

    def _log(self, op: str, role: str | None, value: float | None) -> None:
        if role is not None and role not in self.roles:
            raise ValueError(f"unknown rod {role!r}: the recording's rods are {', '.join(self.roles)}")
        track = self._r.tracks[op]
        j = track.nearest(self._r.clock.now(), lambda e: e.get("role") == role)
        if j is not None and track.events[j]["kind"] == "error" and not track.used[j]:
            self._r.take(track, j)  # raises the recorded error
        if j is not None:
            track.used[j] = True
        self.commands.append((self._r.clock.now(), op, role, None if value is None else float(value)))

    def command(self, kind: str, role: str, value: float) -> None:
        self._log(kind, role, value)

    def stop(self) -> None:
        self._log("stop", None, None)


class Replay:
    """A recording played back: ``.frames`` (FrameSource), ``.rods`` (Rods), ``.clock`` (Clock).

    Raises
    ------
    FileNotFoundError, ValueError
        Not a recording, or one of an unknown format version.
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        meta_path, events_path = self.directory / "meta.json", self.directory / "events.jsonl"
        if not meta_path.is_file() or not events_path.is_file():
            raise FileNotFoundError(
                f"{self.directory} is not a foosworld recording (no meta.json and events.jsonl): "
                "record one with --record DIR of `foosworld calibrate` or `foosworld play` "
                "(in Python: foosworld.recording.Recorder)"
            )
        self.meta: dict[str, Any] = json.loads(meta_path.read_text())
        if self.meta.get("format") != FORMAT_NAME or self.meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{meta_path}: format {self.meta.get('format')!r} version "
                f"{self.meta.get('format_version')!r}; this foosworld reads {FORMAT_NAME} "
                f"version {FORMAT_VERSION}"
            )
        self.events: list[dict[str, Any]] = []
        for k, line in enumerate(events_path.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                self.events.append(json.loads(line))
            except json.JSONDecodeError:
                if k == len(events_path.read_text(encoding="utf-8").splitlines()):
                    break  # a session cut off mid-line: keep everything before
                raise ValueError(f"{events_path}, line {k}: not valid JSON") from None
        self.image_size_px: tuple[int, int] = tuple(self.meta["image_size_px"])  # type: ignore[assignment]
        self.roles: tuple[str, ...] = tuple(self.meta["roles"])
        by = lambda pred: [e for e in self.events if pred(e)]  # noqa: E731
        self.tracks = {
            "grab": _Track(
                by(
                    lambda e: (
                        e["kind"] == "frame" or (e["kind"] == "frame_error" and e.get("request") == "grab")
                    )
                )
            ),
            "roi": _Track(
                by(lambda e: e["kind"] == "roi" or (e["kind"] == "frame_error" and e.get("request") == "roi"))
            ),
            "encoders": _Track(
                by(lambda e: e["kind"] == "encoders" or (e["kind"] == "error" and e["op"] == "read_encoders"))
            ),
        }
        for op in COMMAND_OPS:  # a command's own track: the recorded ones, and the ones that raised
            self.tracks[op] = _Track(by(lambda e, op=op: e["kind"] in ("command", "error") and e["op"] == op))
        self.recorded_commands = [
            (e["t"], e["op"], e.get("role"), e.get("value")) for e in self.events if e["kind"] == "command"
        ]
        t_start = self.meta.get("t_start")
        if t_start is None:
            t_start = self.events[0]["t"] if self.events else 0.0
        self.t_start = float(t_start)
        self.clock = ReplayClock(float(t_start), [float(e["t"]) for e in self.events])
        self.frames = ReplayFrames(self)
        self.rods = ReplayRods(self)

    def session_s(self, t: float) -> str:
        """A recorded clock reading as the time into the session, e.g. "12.345 s into the session"."""
        return f"{float(t) - self.t_start:.3f} s into the session"

    def take(self, track: _Track, j: int) -> dict[str, Any]:
        """Hand out event ``j`` of ``track``: the clock moves to it; a recorded failure raises again.

        A live call that raised (``frame_error``: :class:`FrameError`; ``error``, a rod call:
        :class:`DeviceError`) raises here with the recorded message and when it happened.
        """
        track.used[j] = True
        event = track.events[j]
        self.clock.advance_to(event["t"])
        if event["kind"] in ("frame_error", "error"):
            error = FrameError if event["kind"] == "frame_error" else DeviceError
            raise error(f"{event['message']} (recorded {self.session_s(event['t'])})")
        return event
