"""Real cameras as :class:`foosworld.interfaces.FrameSource`.

* :class:`OpenCVCamera` — anything ``cv2.VideoCapture`` opens: a device index, a video file,
  a GStreamer pipeline, a network stream URL.
* :class:`ImageFolderSource` — a folder of still images, one frame each.
* :class:`GenICamCamera` — an industrial camera through a GenTL producer (``harvesters``,
  optional), with the region of interest set on the sensor where the camera supports it.
* :func:`open_camera` — the ``--camera`` spec of the command line → one of the above.

Every source returns BGR uint8 frames, clips regions of interest to the image (as the
simulator does) and raises :class:`FrameError` with a message that says what to check.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from foosworld.interfaces import Clock, Frame, FrameError, FrameSource, WallClock, clip_roi_px, crop_frame
from foosworld.lifetime import Closing

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")
URL_SCHEMES = ("rtsp://", "rtsps://", "rtmp://", "http://", "https://", "udp://", "tcp://", "srt://")
TIMESTAMP_FILES = ("timestamps.txt", "timestamps.csv")


def as_bgr(image: np.ndarray) -> np.ndarray:
    """Grey (h, w), (h, w, 1) or BGRA (h, w, 4) → BGR (h, w, 3) uint8."""
    if image.dtype != np.uint8:
        # 16-bit sensors: keep the top 8 bits (the pipeline thresholds in 8-bit HSV)
        image = (image >> 8).astype(np.uint8) if image.dtype == np.uint16 else image.astype(np.uint8)
    if image.ndim == 2 or image.shape[2] == 1:
        return cv2.cvtColor(image.reshape(image.shape[:2]), cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


class OpenCVCamera(Closing):
    """A :class:`FrameSource` over ``cv2.VideoCapture``.

    Parameters
    ----------
    source
        A device index (``0`` or ``"0"``), a device path (``/dev/video2``), a video file, a
        GStreamer pipeline (contains ``" ! "``) or a stream URL (``rtsp://…``).
    size_px
        Requested (width, height); cameras may pick the nearest mode they support (a warning
        says so). ``None`` keeps the camera's default.
    fps
        Requested frame rate, or ``None``.
    clock
        Timestamps live cameras at grab time (default :class:`WallClock`). Video files are
        timestamped by their position in the file instead, so a recording replays at its
        own pace.

    Raises
    ------
    FrameError
        The source cannot be opened or delivers no first frame.
    """

    def __init__(
        self,
        source: int | str,
        size_px: tuple[int, int] | None = None,
        fps: float | None = None,
        clock: Clock | None = None,
    ) -> None:
        self._clock = clock or WallClock()
        self.source = source
        self._index = 0
        self._is_file = False
        if isinstance(source, int) or (isinstance(source, str) and source.strip().isdigit()):
            self.name = f"camera {int(source)}"
            self._cap = cv2.VideoCapture(int(source))
        elif isinstance(source, str) and " ! " in source:
            self.name = "GStreamer pipeline"
            self._cap = cv2.VideoCapture(source, cv2.CAP_GSTREAMER)
        else:
            src = str(source)
            self._is_file = not src.startswith(URL_SCHEMES) and not src.startswith("/dev/")
            if self._is_file and not Path(src).is_file():
                raise FrameError(f"video file {src} does not exist")
            self.name = f"video file {src}" if self._is_file else f"camera {src}"
            self._cap = cv2.VideoCapture(src)
        if not self._cap.isOpened():
            raise FrameError(f"could not open {self.name}: {self._hint()}")
        if not self._is_file:
            # keep at most one frame queued, so grab() returns the newest, not one 4 frames old
            self._cap.set(cv2.CAP_PROP_BUFFERSIZE, 1.0)
        if size_px is not None:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, float(size_px[0]))
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, float(size_px[1]))
        if fps is not None:
            self._cap.set(cv2.CAP_PROP_FPS, float(fps))
        self._fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        # One frame now: the only reliable way to learn the size (drivers report modes
        # they do not deliver). A file keeps it as its first frame; a live camera drops it.
        first = self._read()
        self._size = (int(first.image.shape[1]), int(first.image.shape[0]))
        self._pending: Frame | None = first if self._is_file else None
        if size_px is not None and tuple(size_px) != self._size:
            warnings.warn(
                f"{self.name} delivers {self._size[0]}×{self._size[1]} px, not the requested "
                f"{size_px[0]}×{size_px[1]}",
                stacklevel=2,
            )

    def _hint(self) -> str:
        if self._is_file:
            return "is it a video file OpenCV can decode (try an .mp4 or MJPG .avi)?"
        return "is it connected and not used by another program?"

    def _read(self) -> Frame:
        ok, image = self._cap.read()
        if not ok or image is None:
            if self._is_file:
                raise FrameError(f"{self.name} ended after {self._index} frames")
            raise FrameError(f"{self.name} returned no frame: {self._hint()}")
        if self._is_file:
            pos_ms = float(self._cap.get(cv2.CAP_PROP_POS_MSEC))
            t = pos_ms / 1000.0 if pos_ms > 0 or self._index == 0 else self._index / (self._fps or 30.0)
        else:
            t = self._clock.now()
        frame = Frame(as_bgr(image), t, (0, 0, image.shape[1], image.shape[0]), self._index)
        self._index += 1
        return frame

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self._size

    @property
    def fps(self) -> float:
        """The frame rate the source reports (0 if it does not say)."""
        return self._fps

    def grab(self) -> Frame:
        """The next frame (a live camera: the newest; a file: the next one in it)."""
        if self._pending is not None:
            frame, self._pending = self._pending, None
            return frame
        return self._read()

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        """The next frame cropped to (x0, y0, w, h), clipped to the image."""
        clip_roi_px(x0, y0, w, h, self._size)
        return crop_frame(self.grab(), x0, y0, w, h)

    def close(self) -> None:
        self._cap.release()


def _read_timestamps(path: Path, names: list[str]) -> list[float]:
    """``timestamps.txt``: one line per image, ``t`` or ``name t`` (seconds; ``#`` comments)."""
    by_name: dict[str, float] = {}
    plain: list[float] = []
    for k, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [p for p in re.split(r"[,\s]+", line) if p]
        try:
            if len(parts) == 1:
                plain.append(float(parts[0]))
            elif len(parts) == 2:
                by_name[parts[0]] = float(parts[1])
            else:
                raise ValueError
        except ValueError:
            raise ValueError(f"{path}, line {k}: expected 't' or 'name t' in seconds, got {raw!r}") from None
    if by_name:
        missing = [n for n in names if n not in by_name]
        if missing:
            raise ValueError(f"{path} has no timestamp for {missing[0]} ({len(missing)} images missing)")
        return [by_name[n] for n in names]
    if len(plain) != len(names):
        raise ValueError(f"{path} has {len(plain)} timestamps for {len(names)} images; give one a line")
    return plain


class ImageFolderSource:
    """The images of a folder, in sorted file-name order, as successive frames.

    Timestamps come from ``timestamps.txt`` (or ``.csv``) in the folder when present — one line
    per image, either ``t`` (in image order) or ``name t``, seconds — else from ``fps``.

    Parameters
    ----------
    directory
        The folder; images are files ending in one of :data:`IMAGE_SUFFIXES`.
    fps
        Frame rate for the timestamps when there is no timestamp file.
    loop
        Start again at the first image after the last, instead of raising :class:`FrameError`.
    """

    def __init__(self, directory: str | Path, fps: float = 30.0, loop: bool = False) -> None:
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise FileNotFoundError(f"image folder {self.directory} does not exist")
        self.files = sorted(p for p in self.directory.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise FileNotFoundError(
                f"image folder {self.directory} has no images ({', '.join(IMAGE_SUFFIXES)})"
            )
        if fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        stamp_file = next(
            (self.directory / n for n in TIMESTAMP_FILES if (self.directory / n).is_file()), None
        )
        names = [p.name for p in self.files]
        self.timestamps_s = (
            _read_timestamps(stamp_file, names) if stamp_file else [i / fps for i in range(len(self.files))]
        )
        self.loop = loop
        self._next = 0
        self._size = (int(self._load(0).shape[1]), int(self._load(0).shape[0]))

    def _load(self, i: int) -> np.ndarray:
        path = self.files[i]
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise FrameError(f"could not read image {path}: is it a complete, valid image file?")
        return as_bgr(image)

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self._size

    def __len__(self) -> int:
        return len(self.files)

    def grab(self) -> Frame:
        """The next image; :class:`FrameError` after the last (unless ``loop``) or if unreadable."""
        if self._next >= len(self.files):
            if not self.loop:
                raise FrameError(f"image folder {self.directory}: all {len(self.files)} images used")
            self._next = 0
        i = self._next
        self._next += 1
        image = self._load(i)
        if (image.shape[1], image.shape[0]) != self._size:
            raise FrameError(
                f"image {self.files[i]} is {image.shape[1]}×{image.shape[0]} px, the first "
                f"image {self._size[0]}×{self._size[1]}: a folder must hold one camera's frames"
            )
        return Frame(image, float(self.timestamps_s[i]), (0, 0, *self._size), i)

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        clip_roi_px(x0, y0, w, h, self._size)
        return crop_frame(self.grab(), x0, y0, w, h)


class GenICamCamera:
    """An industrial (GigE Vision / USB3 Vision) camera through a GenTL producer.

    Needs the optional ``harvesters`` package and the producer (``.cti``) of the camera's
    vendor. ROIs are set on the sensor (``OffsetX``/``OffsetY``/``Width``/``Height``, which
    raises the frame rate) when the camera allows changing them while streaming; otherwise
    frames are cropped. Untested without a camera: keep an eye on the first run.

    Parameters
    ----------
    cti_path
        The GenTL producer file.
    serial
        The camera's serial number; ``None`` takes the first camera found.
    clock
        Timestamps at fetch time (default :class:`WallClock`).
    """

    def __init__(self, cti_path: str | Path, serial: str | None = None, clock: Clock | None = None) -> None:
        try:
            from harvesters.core import Harvester  # type: ignore[import-not-found]
        except ImportError:
            raise FrameError(
                "GenICam cameras need the optional 'harvesters' package: pip install harvesters"
            ) from None
        if not Path(cti_path).is_file():
            raise FrameError(f"GenTL producer {cti_path} does not exist: give the vendor's .cti file")
        self._clock = clock or WallClock()
        self._h = Harvester()
        # harvesters ≥ 1.3 renamed its methods; accept both spellings
        (self._h.add_file if hasattr(self._h, "add_file") else self._h.add_cti_file)(str(cti_path))
        (self._h.update if hasattr(self._h, "update") else self._h.update_device_info_list)()
        if not self._h.device_info_list:
            raise FrameError(f"no GenICam camera found through {cti_path}: is it connected and powered?")
        key: dict[str, Any] = {"serial_number": serial} if serial else {}
        try:
            if hasattr(self._h, "create"):
                self._ia = self._h.create(key or 0)
            else:
                self._ia = self._h.create_image_acquirer(**key) if key else self._h.create_image_acquirer(0)
        except Exception as exc:  # harvesters raises several types here
            raise FrameError(f"could not open GenICam camera {serial or '(first)'}: {exc}") from exc
        self._nodes = self._ia.remote_device.node_map
        self._full = (int(self._nodes.WidthMax.value), int(self._nodes.HeightMax.value))
        self._sensor_roi = (0, 0, *self._full)
        self._set_sensor_roi(self._sensor_roi)
        self._index = 0
        (self._ia.start if hasattr(self._ia, "start") else self._ia.start_image_acquisition)()

    def _set_sensor_roi(self, roi: tuple[int, int, int, int]) -> bool:
        """Set OffsetX/OffsetY/Width/Height on the camera; False if it refuses (then crop)."""
        try:
            n = self._nodes
            n.OffsetX.value, n.OffsetY.value = 0, 0  # so any width/height is legal first
            n.Width.value, n.Height.value = roi[2], roi[3]
            n.OffsetX.value, n.OffsetY.value = roi[0], roi[1]
            self._sensor_roi = roi
            return True
        except Exception:  # read-only while streaming, or increments not met
            return False

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self._full

    def _fetch(self) -> Frame:
        fetch = self._ia.fetch if hasattr(self._ia, "fetch") else self._ia.fetch_buffer
        try:
            with fetch(timeout=1.0) as buffer:
                c = buffer.payload.components[0]
                image = np.array(c.data, copy=True).reshape(c.height, c.width, -1)
                fmt = str(c.data_format)
        except Exception as exc:
            raise FrameError(f"GenICam camera returned no frame: {exc}; is it still connected?") from exc
        t = self._clock.now()
        if fmt.startswith("Bayer"):
            code = {
                "BayerRG8": cv2.COLOR_BayerRG2BGR,
                "BayerGR8": cv2.COLOR_BayerGR2BGR,
                "BayerBG8": cv2.COLOR_BayerBG2BGR,
                "BayerGB8": cv2.COLOR_BayerGB2BGR,
            }.get(fmt)
            if code is None:
                raise FrameError(
                    f"GenICam pixel format {fmt} is not supported: set PixelFormat to BayerRG8, BGR8 or Mono8"
                )
            image = cv2.cvtColor(image[..., 0], code)
        elif fmt.startswith("RGB"):
            image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
        self._index += 1
        return Frame(as_bgr(image), t, self._sensor_roi, self._index)

    def grab(self) -> Frame:
        if self._sensor_roi != (0, 0, *self._full):
            self._set_sensor_roi((0, 0, *self._full))
        return self._fetch()

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        roi = clip_roi_px(x0, y0, w, h, self._full)
        if roi != self._sensor_roi:
            self._set_sensor_roi(roi)
        return crop_frame(self._fetch(), *roi)

    def close(self) -> None:
        (self._ia.stop if hasattr(self._ia, "stop") else self._ia.stop_image_acquisition)()
        self._ia.destroy()
        self._h.reset()


def open_camera(
    spec: str, size_px: tuple[int, int] | None = None, fps: float | None = None, clock: Clock | None = None
) -> FrameSource:
    """The camera a ``--camera`` spec names.

    ``"0"``, ``"1"`` — a device index; ``"/dev/video2"`` — a device path; ``"game.mp4"`` — a
    video file; ``"shots/"`` — a folder of images (:class:`ImageFolderSource`, ``fps`` for its
    timestamps); ``"genicam:/opt/vendor/producer.cti"`` or ``"genicam:PATH.cti@SERIAL"`` — a
    GenICam camera; ``"rtsp://…"``, ``"http://…"`` — a stream; anything with ``" ! "`` — a
    GStreamer pipeline.

    Raises
    ------
    FileNotFoundError, FrameError, ValueError
        With what was understood and what to give instead.
    """
    s = spec.strip()
    if not s:
        raise ValueError(
            "empty camera spec: give a device index (0), a video file, an image folder, "
            "genicam:PATH.cti or a stream URL"
        )
    if s.lower().startswith("genicam:"):
        rest = s[len("genicam:") :]
        cti, _, serial = rest.partition("@") if "@" in rest else (rest, "", "")
        return GenICamCamera(cti, serial or None, clock=clock)
    if s.isdigit() or s.startswith(URL_SCHEMES) or s.startswith("/dev/") or " ! " in s:
        return OpenCVCamera(s, size_px=size_px, fps=fps, clock=clock)
    path = Path(s)
    if path.is_dir():
        if (path / "events.jsonl").is_file() and (path / "meta.json").is_file():
            raise ValueError(
                f"{path} is a foosworld recording, not a camera: replay it with --recording {path}"
            )
        return ImageFolderSource(path, fps=fps or 30.0)
    if path.is_file():
        if path.suffix.lower() in IMAGE_SUFFIXES:
            raise ValueError(f"camera {s} is a single image: put it in a folder and give the folder")
        return OpenCVCamera(s, size_px=size_px, fps=fps, clock=clock)
    raise FileNotFoundError(
        f"camera {s!r}: no such file or folder; give a device index (0), a video file, "
        "an image folder, genicam:PATH.cti or a stream URL (rtsp://…)"
    )
