"""Frames of a recorded video, readable more than once (the analysis makes several passes).

A video file is re-opened for every pass (a long video does not fit in memory); frames
already in memory (tests, the simulator) are simply iterated. Timestamps come from the
file's frame rate: frame ``i`` is at ``i / fps`` seconds.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from foosworld.interfaces import FrameError

MIN_FRAMES_CHECKED = 3
"""Frames that must decode before the header's frame count is taken for the video's length."""


class VideoError(FrameError):
    """The video cannot be read, or holds too few frames; the message says what to do."""


class VideoFrames:
    """BGR frames (H, W, 3) uint8 of one video, by index, in order, any number of passes.

    Parameters
    ----------
    source : a path to a video file OpenCV can decode, or frames in memory.
    fps : frames per second; default: what the file says (30 if it says nothing).
    """

    def __init__(self, source: str | Path | Sequence[np.ndarray], fps: float | None = None) -> None:
        self._path: Path | None = None
        self._frames: Sequence[np.ndarray] | None = None
        self._declared: int | None = None
        self._first_decode: bool | None = None  # whether the first frames decode (file, checked once)
        if isinstance(source, str | Path):
            path = Path(source)
            if not path.is_file():
                raise VideoError(f"video {path} does not exist (give a video file: .mp4, .avi, .mkv, ...)")
            cap = cv2.VideoCapture(str(path))
            ok, first = cap.read() if cap.isOpened() else (False, None)
            file_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) if cap.isOpened() else 0.0
            declared = float(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0.0) if cap.isOpened() else 0.0
            cap.release()
            if not ok or first is None:
                raise VideoError(
                    f"could not decode {path} ({path.stat().st_size} bytes): it is not a video OpenCV "
                    "can read, or it is damaged or truncated (an .mp4 cut short loses the index at its "
                    "end); try the complete file, or .mp4 / .avi"
                )
            self._declared = int(declared) if 0 < declared < 1e9 else None
            self._path = path
            self.name = str(path)
            self.image_size_px = (int(first.shape[1]), int(first.shape[0]))
            self.fps = float(fps or (file_fps if 1.0 <= file_fps <= 10000.0 else 30.0))
            self._n: int | None = None
        else:
            frames = source
            if len(frames) == 0:
                raise VideoError("no frames given")
            first = np.asarray(frames[0])
            if first.ndim != 3 or first.shape[2] != 3 or first.dtype != np.uint8:
                raise VideoError(f"frames must be BGR (h, w, 3) uint8, got {first.shape} {first.dtype}")
            self._frames = frames
            self.name = f"{len(frames)} frames in memory"
            self.image_size_px = (int(first.shape[1]), int(first.shape[0]))
            self.fps = float(fps or 30.0)
            self._n = len(frames)

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        """(index, image) for every frame, from the start."""
        if self._frames is not None:
            yield from enumerate(self._frames)
            return
        assert self._path is not None
        cap = cv2.VideoCapture(str(self._path))
        i = 0
        try:
            while True:
                ok, image = cap.read()
                if not ok or image is None:
                    break
                if (image.shape[1], image.shape[0]) != self.image_size_px:
                    raise VideoError(
                        f"{self.name}: frame {i} changes size to {image.shape[1]}×{image.shape[0]}"
                    )
                yield i, image
                i += 1
        finally:
            cap.release()
        self._n = i

    @property
    def ends_early(self) -> str | None:
        """After a full pass: what was lost when fewer frames decoded than the file announces.

        A file cut short (an interrupted copy or download) decodes up to the cut; the rest of
        the analysis runs on what was read, and says so.
        """
        if self._path is None or self._declared is None or self._n is None or self._n >= self._declared:
            return None
        return (
            f"{self.name} ends early: {self._n} of the {self._declared} frames its header announces "
            "could be decoded (truncated or damaged file); analysed the frames that were read"
        )

    def __len__(self) -> int:
        """The number of frames: as counted by a full pass once one was made; before that, what
        the file's header announces when its first frames decode (decoding a whole video
        only to count it costs seconds; a file cut short decodes fewer, and
        :attr:`ends_early` says so after the pass), else counted by a pass."""
        if self._n is not None:
            return self._n
        if self._declared is not None and self._decodes(min(self._declared, MIN_FRAMES_CHECKED)):
            return self._declared
        self._n = sum(1 for _ in self)
        return self._n

    def _decodes(self, n: int) -> bool:
        """Whether the first ``n`` frames of the file decode (checked once)."""
        if self._first_decode is None:
            assert self._path is not None
            cap = cv2.VideoCapture(str(self._path))
            try:
                self._first_decode = sum(bool(cap.grab()) for _ in range(n)) == n
            finally:
                cap.release()
        return self._first_decode

    def sample(self, n: int) -> list[tuple[int, np.ndarray]]:
        """Up to ``n`` (index, image) pairs evenly spread over the video (one pass)."""
        total = len(self)
        want = set(np.linspace(0, total - 1, min(n, total)).round().astype(int).tolist())
        return [(i, img) for i, img in self if i in want]

    def timestamp_s(self, index: int) -> float:
        return index / self.fps
