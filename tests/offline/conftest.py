"""One simulated game clip with ground truth, rendered once, and its analysis (session fixtures).

The clip (4 s at 30 fps, 540 × 720 px, EUTAFT at reference pose 2 with the original lens
scaled to that size) is written as an MP4, so the analysis reads a real video file.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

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
