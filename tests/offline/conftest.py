"""One simulated game clip with ground truth, rendered once, and its analysis (session fixtures).

The clip (4 s at 30 fps, 540 × 720 px, EUTAFT at reference pose 2 with the original lens
scaled to that size) is written as an MP4, so the analysis reads a real video file.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

pytest.importorskip("mujoco")


@pytest.fixture(scope="session")
def clip(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    from foosworld.experiments.track_clip import ClipSettings, render_clip

    path = tmp_path_factory.mktemp("track") / "clip.mp4"
    frames, truth, info = render_clip(ClipSettings(seconds=4.0, seed=0), path)
    return SimpleNamespace(path=path, frames=frames, truth=truth, info=info)


@pytest.fixture(scope="session")
def tracked(clip: SimpleNamespace):  # type: ignore[no-untyped-def]
    from foosworld.offline.track import TrackSettings, track_video

    return track_video(Path(clip.path), TrackSettings(controlled_side="bottom"))


def grey_ramp_video(
    path: Path, n_frames: int, step: int = 20, fourcc: str = "MJPG", numbered: bool = False
) -> Path:
    """A small video (160 × 120 px, 10 fps) of plain grey frames ``step × i`` bright; ``numbered``:
    each frame shows its index (so consecutive frames differ for a codec that skips repeats)."""
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 10, (160, 120))
    for i in range(n_frames):
        img = np.full((120, 160, 3), step * i, np.uint8)
        if numbered:
            cv2.putText(img, str(i), (20, 60), cv2.FONT_HERSHEY_SIMPLEX, 1, (0, 0, 255), 2)
        w.write(img)
    w.release()
    return path


@pytest.fixture
def grey_video():  # type: ignore[no-untyped-def]
    """:func:`grey_ramp_video`, for the tests that need a throwaway video file."""
    return grey_ramp_video
