"""Recording: :class:`Recorder` wraps a FrameSource and Rods and writes what passes through them.

The format and the writer's behaviour are described in :mod:`foosworld.recording`.
"""

from __future__ import annotations

import json
import logging
import queue
import shutil
import threading
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np

from foosworld.interfaces import Clock, CommandFunnel, Frame, FrameError, FrameSource, Rods
from foosworld.lifetime import Closing

log = logging.getLogger(__name__)

FORMAT_NAME = "foosworld-recording"
FORMAT_VERSION = 1


def _software() -> str:
    from foosworld import __version__

    return f"foosworld {__version__}"


class RecordingError(OSError):
    """The recording's writer thread failed (disk full, folder gone, …): the recording is incomplete."""


def _imwrite(path: str, image: np.ndarray, params: list[int]) -> bool:
    """Write one image (module level so a test can slow or break the writer)."""
    return bool(cv2.imwrite(path, image, params))


class _EventLog:
    """The open events.jsonl and frames/ of a recording, written by a background thread.

    Callers (any thread) only stamp the time, copy the image and enqueue: the PNG/JPEG
    encoding, the JSON and the disk happen on the writer thread, in the order of the calls.
    The queue is unbounded for events (small, never dropped) and bounded for images: a frame
    whose image would take the pending images over ``max_pending_mb`` is *dropped* — no file,
    a ``frame_dropped`` event in its place, counted in :attr:`n_dropped` and logged — so a
    slow disk costs frames, never the caller's time. The first writer error is logged and
    raised again by :meth:`flush` / :meth:`close` (as :class:`RecordingError`).
    """

    def __init__(
        self,
        directory: Path,
        clock: Clock,
        image_format: str,
        jpeg_quality: int,
        png_compression: int,
        max_pending_mb: float,
    ) -> None:
        self.directory = directory
        self.clock = clock
        self.ext = {"png": ".png", "jpeg": ".jpg", "jpg": ".jpg"}[image_format]
        self.params = (
            [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]
            if self.ext == ".png"
            # full-resolution chroma: 4:2:0 subsampling smears the team colour at blob edges
            else [
                cv2.IMWRITE_JPEG_QUALITY,
                int(jpeg_quality),
                cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444,
            ]
        )
        self.max_pending_bytes = int(max_pending_mb * 1e6)
        (directory / "frames").mkdir(parents=True, exist_ok=True)
        self._file: TextIO = open(directory / "events.jsonl", "w", encoding="utf-8")  # noqa: SIM115
        self._queue: queue.Queue[tuple[dict[str, Any], np.ndarray | None] | None] = queue.Queue()
        self._lock = threading.Lock()  # orders seq numbers and queue entries alike
        self._seq = 0
        self._pending_bytes = 0
        self.n_dropped = 0
        self.counts: dict[str, int] = {}  # events written, by kind
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="foosworld-recorder", daemon=True)
        self._thread.start()

    # -- calling thread ---------------------------------------------------------------
    def write(self, kind: str, **fields: Any) -> None:
        event = {"t": float(self.clock.now()), "kind": kind, **fields}
        with self._lock:
            self._queue.put((event, None))

    def frame(self, kind: str, frame: Frame, **extra: Any) -> None:
        fields = {
            "index": int(frame.index),
            "timestamp_s": float(frame.timestamp_s),
            "roi_px": [int(v) for v in frame.roi_px],
            **extra,
        }
        t = float(self.clock.now())
        nbytes = int(frame.image.nbytes)
        with self._lock:
            if self._pending_bytes + nbytes > self.max_pending_bytes:
                self.n_dropped += 1
                n = self.n_dropped
                request = "grab" if kind == "frame" else kind
                self._queue.put(({"t": t, "kind": "frame_dropped", "request": request, **fields}, None))
            else:
                n = 0
                seq = self._seq
                self._seq += 1
                self._pending_bytes += nbytes
                name = f"frames/{seq:06d}{self.ext}"
                event = {"t": t, "kind": kind, "seq": seq, **fields, "file": name}
                # a copy: the caller may draw on its frame while the writer still encodes it
                self._queue.put((event, frame.image.copy()))
        if n and (n == 1 or n % 100 == 0):
            log.warning(
                "recording %s: the writer is behind (over %.0f MB of images waiting); %d frame(s) "
                "dropped so far",
                self.directory,
                self.max_pending_bytes / 1e6,
                n,
            )

    def flush(self) -> None:
        """Wait until everything enqueued so far is on disk; raise the writer's error if any."""
        self._queue.join()
        self._raise()

    def close(self) -> None:
        """Write what is pending, end the writer thread, close the file; raise its error if any."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._file.close()
        self._raise()

    def _raise(self) -> None:
        if self.error is not None:
            raise RecordingError(f"recording {self.directory} is incomplete: {self.error}") from self.error

    # -- writer thread ----------------------------------------------------------------
    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                event, image = item
                try:
                    if image is not None:
                        path = self.directory / event["file"]
                        if not _imwrite(str(path), image, self.params):
                            raise OSError(f"could not write {path}: is the disk full?")
                    self._file.write(json.dumps(event, separators=(",", ":")) + "\n")
                    self.counts[event["kind"]] = self.counts.get(event["kind"], 0) + 1
                    if self._queue.empty():  # idle: on disk, in case the program dies
                        self._file.flush()
                except Exception as exc:
                    if self.error is None:
                        self.error = exc
                        log.error("recording %s: writing failed: %s", self.directory, exc)
                finally:
                    if image is not None:
                        with self._lock:
                            self._pending_bytes -= int(image.nbytes)
            finally:
                self._queue.task_done()


class RecordingFrames:
    """A :class:`FrameSource` that records every frame (and every failure) it passes on."""

    def __init__(self, inner: FrameSource, log: _EventLog) -> None:
        self.inner = inner
        self._log = log

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self.inner.image_size_px

    def grab(self) -> Frame:
        try:
            frame = self.inner.grab()
        except FrameError as exc:
            self._log.write("frame_error", request="grab", message=str(exc))
            raise
        self._log.frame("frame", frame)
        return frame

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        request = [int(x0), int(y0), int(w), int(h)]
        try:
            frame = self.inner.grab_roi(x0, y0, w, h)
        except FrameError as exc:
            self._log.write("frame_error", request="roi", request_px=request, message=str(exc))
            raise
        self._log.frame("roi", frame, request_px=request)
        return frame


class RecordingRods(CommandFunnel):
    """A :class:`Rods` that records every encoder reading and command it passes on."""

    def __init__(self, inner: Rods, log: _EventLog) -> None:
        self.inner = inner
        self._log = log

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.inner.roles)

    def _call(
        self, op: str, fn: Callable[[], Any], role: str | None = None, value: float | None = None
    ) -> Any:
        try:
            out = fn()
        except Exception as exc:
            self._log.write("error", op=op, role=role, value=value, message=str(exc))
            raise
        if op != "read_encoders":
            self._log.write("command", op=op, role=role, value=value)
        return out

    def read_encoders(self) -> dict[str, float]:
        counts = self._call("read_encoders", self.inner.read_encoders)
        self._log.write("encoders", counts={r: float(c) for r, c in counts.items()})
        return counts

    def command(self, kind: str, role: str, value: float) -> None:
        self._call(kind, lambda: getattr(self.inner, kind)(role, value), role, float(value))

    def stop(self) -> None:
        self._call("stop", self.inner.stop)


class Recorder(Closing):
    """Records a session to ``directory``: use ``.frames``, ``.rods`` and ``.clock`` in its place.

    Parameters
    ----------
    directory
        Where to write; created if missing, must be empty unless ``overwrite``.
    frames, rods, clock
        The live session (``rods`` may be None for a camera-only recording).
    image_format
        ``"png"`` (lossless: replay gives exactly the live results) or ``"jpeg"``.
    jpeg_quality
        0–100, for JPEG.
    png_compression
        0–9, for PNG (1: fast, a little larger).
    overwrite
        Replace an existing recording in ``directory``.
    max_pending_mb
        Images waiting for the writer thread, at most (MB). A frame that would exceed it is
        dropped (a ``frame_dropped`` event, :attr:`n_dropped`, a warning) rather than making
        the caller wait; events, encoder readings and commands are never dropped.

    Writing happens on a background thread: the calling thread only copies the image and
    enqueues. :meth:`flush` waits for everything so far; :meth:`close` (also on leaving a
    ``with`` block) writes what is pending and raises :class:`RecordingError` if the writer
    failed (it also logs the failure when it happens).

    Examples
    --------
    >>> with Recorder("runs/today", cam, rods, WallClock()) as rec:      # doctest: +SKIP
    ...     calibrate(rec.frames, rec.rods, rec.clock)
    >>> replay = Replay("runs/today")                                     # doctest: +SKIP
    >>> calibrate(replay.frames, replay.rods, replay.clock)               # doctest: +SKIP
    """

    def __init__(
        self,
        directory: str | Path,
        frames: FrameSource,
        rods: Rods | None,
        clock: Clock,
        image_format: str = "png",
        jpeg_quality: int = 95,
        png_compression: int = 1,
        overwrite: bool = False,
        max_pending_mb: float = 256.0,
    ) -> None:
        self.directory = Path(directory)
        fmt = image_format.lower()
        if fmt not in ("png", "jpeg", "jpg"):
            raise ValueError(f"image_format must be 'png' or 'jpeg', got {image_format!r}")
        if not 0 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in 0..100, got {jpeg_quality}")
        if not max_pending_mb > 0:
            raise ValueError(f"max_pending_mb must be positive, got {max_pending_mb}")
        if self.directory.exists() and any(self.directory.iterdir()):
            if not overwrite:
                raise FileExistsError(
                    f"recording folder {self.directory} is not empty: choose a new folder "
                    "or pass overwrite=True"
                )
            for name in ("frames", "events.jsonl", "meta.json"):
                p = self.directory / name
                shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.clock = clock
        self._log = _EventLog(self.directory, clock, fmt, jpeg_quality, png_compression, max_pending_mb)
        self.frames = RecordingFrames(frames, self._log)
        self.rods = RecordingRods(rods, self._log) if rods is not None else None
        self.meta: dict[str, Any] = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "software": _software(),
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "image_size_px": [int(v) for v in frames.image_size_px],
            "roles": list(rods.roles) if rods is not None else [],
            "image_format": "jpeg" if fmt in ("jpeg", "jpg") else "png",
            "jpeg_quality": int(jpeg_quality),
            "clock": type(clock).__name__,
            "t_start": float(clock.now()),
            "t_end": None,
            "counts": {},
        }
        self._write_meta()
        self._closed = False

    def _write_meta(self) -> None:
        (self.directory / "meta.json").write_text(json.dumps(self.meta, indent=2) + "\n")

    def note(self, message: str) -> None:
        """Add a free-text note to the events (e.g. "camera bumped here")."""
        self._log.write("note", message=str(message))

    @property
    def n_dropped(self) -> int:
        """Frames dropped so far because the writer was behind (see ``max_pending_mb``)."""
        return self._log.n_dropped

    @property
    def error(self) -> BaseException | None:
        """The writer's first error, if any (:meth:`close` raises it)."""
        return self._log.error

    def flush(self) -> None:
        """Wait until everything recorded so far is on disk (raises :class:`RecordingError`)."""
        self._log.flush()

    def close(self) -> None:
        """Finish the recording: write what is pending, then the end time and counts to meta.json.

        Raises :class:`RecordingError` if the writer failed at any point.
        """
        if self._closed:
            return
        self._closed = True
        self.meta["t_end"] = float(self.clock.now())
        try:
            self._log.close()
        finally:
            self.meta["counts"] = dict(self._log.counts)
            self._write_meta()
            if self._log.n_dropped:
                log.warning(
                    "recording %s: %d frame(s) dropped (the writer was behind)",
                    self.directory,
                    self._log.n_dropped,
                )

    def closing_what(self) -> str:
        return f"finish the recording {self.directory}"
