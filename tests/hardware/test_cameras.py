"""Cameras: image folders, OpenCV over a small MJPG video, ROI cropping, the spec parser."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from foosworld.hardware.cameras import ImageFolderSource, OpenCVCamera, open_camera
from foosworld.interfaces import Frame, FrameError, FrameSource, crop_frame


def _image(i: int, size=(64, 48)) -> np.ndarray:
    img = np.zeros((size[1], size[0], 3), np.uint8)
    img[:, :, 1] = 40 * i
    cv2.rectangle(img, (10 + 5 * i, 10), (20 + 5 * i, 20), (255, 255, 255), -1)
    return img


@pytest.fixture
def folder(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"img_{i:03d}.png"), _image(i))
    return tmp_path


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (64, 48))
    assert writer.isOpened()
    for i in range(5):
        writer.write(_image(i))
    writer.release()
    return path


def test_image_folder_frames_in_order(folder):
    src = ImageFolderSource(folder, fps=10.0)
    assert isinstance(src, FrameSource)
    assert src.image_size_px == (64, 48) and len(src) == 3
    frames = [src.grab() for _ in range(3)]
    assert [f.timestamp_s for f in frames] == pytest.approx([0.0, 0.1, 0.2])
    assert [f.index for f in frames] == [0, 1, 2]
    assert np.array_equal(frames[2].image, _image(2))
    with pytest.raises(FrameError, match="all 3 images used"):
        src.grab()


def test_image_folder_timestamps_file(folder):
    (folder / "timestamps.txt").write_text("# seconds\nimg_002.png 0.9\nimg_000.png 0.5\nimg_001.png 0.7\n")
    src = ImageFolderSource(folder)
    assert [src.grab().timestamp_s for _ in range(3)] == pytest.approx([0.5, 0.7, 0.9])
    (folder / "timestamps.txt").write_text("1.0\n2.0\n")
    with pytest.raises(ValueError, match="2 timestamps for 3 images"):
        ImageFolderSource(folder)


def test_unreadable_image_names_the_file(folder):
    (folder / "img_001.png").write_bytes(b"\x89PNG truncated")
    src = ImageFolderSource(folder)
    src.grab()
    with pytest.raises(FrameError, match=r"could not read image .*img_001\.png"):
        src.grab()


def test_empty_or_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="has no images"):
        ImageFolderSource(tmp_path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ImageFolderSource(tmp_path / "nope")


def test_roi_is_cropped_and_clipped(folder):
    src = ImageFolderSource(folder)
    f = src.grab_roi(50, 40, 30, 30)
    assert f.roi_px == (50, 40, 14, 8) and f.image.shape == (8, 14, 3)
    assert np.array_equal(f.image, _image(0)[40:48, 50:64])
    with pytest.raises(ValueError, match="lies outside"):
        src.grab_roi(100, 100, 10, 10)
    # cropping an ROI frame keeps full-frame coordinates
    sub = crop_frame(Frame(_image(1)[10:30, 5:45], 0.0, (5, 10, 40, 20)), 0, 0, 12, 15)
    assert sub.roi_px == (5, 10, 7, 5)
    assert np.array_equal(sub.image, _image(1)[10:15, 5:12])


def test_opencv_camera_on_a_video_file(video):
    cam = OpenCVCamera(str(video))
    assert isinstance(cam, FrameSource)
    assert cam.image_size_px == (64, 48) and cam.fps == pytest.approx(25.0)
    frames = [cam.grab() for _ in range(4)] + [cam.grab_roi(8, 8, 16, 16)]
    assert [f.timestamp_s for f in frames] == pytest.approx([0.0, 0.04, 0.08, 0.12, 0.16])
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert frames[-1].roi_px == (8, 8, 16, 16) and frames[-1].image.shape == (16, 16, 3)
    # MJPG is lossy: the frames are close to what was written, not equal
    assert np.abs(frames[2].image.astype(int) - _image(2)).mean() < 6
    with pytest.raises(FrameError, match=r"video file .*clip\.avi ended after 5 frames"):
        cam.grab()
    cam.close()


def test_opencv_camera_errors(tmp_path):
    with pytest.raises(FrameError, match="does not exist"):
        OpenCVCamera(str(tmp_path / "missing.mp4"))
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    with pytest.raises(FrameError, match="bad.mp4"):
        OpenCVCamera(str(bad))


def test_open_camera_specs(folder, video, tmp_path):
    assert isinstance(open_camera(str(folder)), ImageFolderSource)
    cam = open_camera(str(video))
    assert isinstance(cam, OpenCVCamera)
    cam.close()
    with pytest.raises(FileNotFoundError, match="no such file or folder; give a device index"):
        open_camera(str(tmp_path / "nothing.mp4"))
    with pytest.raises(ValueError, match="single image"):
        open_camera(str(folder / "img_000.png"))
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "meta.json").write_text("{}")
    (tmp_path / "rec" / "events.jsonl").write_text("")
    with pytest.raises(ValueError, match="is a foosworld recording.*--recording"):
        open_camera(str(tmp_path / "rec"))
    with pytest.raises(FrameError, match="harvesters|does not exist"):
        open_camera("genicam:/nonexistent/producer.cti")


def test_missing_device_index_is_a_clear_error():
    with pytest.raises(
        FrameError, match="could not open camera 57: is it connected and not used by another program"
    ):
        OpenCVCamera(57)
