"""Identification on frames rendered by the MuJoCo simulator (``foosworld.sim``).

Only generality is tested: the built-in tables (other colours and sizes), the four
reference poses (perpendicular to strongly oblique, barrel distortion), the team colour
given as the profile's hex, no undistortion (identification precedes λ, METHOD §7.1).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from foosworld.sim.poses import reference_pose  # noqa: E402
from foosworld.sim.profiles import load_profile  # noqa: E402
from foosworld.sim.table import SimTable  # noqa: E402
from foosworld.vision.blobs import detect_colour_blobs  # noqa: E402
from foosworld.vision.colour import ColourModel  # noqa: E402
from foosworld.vision.foosmen import identify_foosmen  # noqa: E402
from foosworld.vision.tracking import FoosmenTracker  # noqa: E402


@pytest.mark.parametrize(("table", "pose"), [("eutaft", 1), ("eutaft", 2), ("eutaft", 4), ("b", 3), ("c", 4)])
def test_identifies_foosmen_on_rendered_frames(table: str, pose: str) -> None:
    profile = load_profile(table)
    sim = SimTable(profile, reference_pose(pose, profile), seed=pose)
    try:
        sim.set_alphas({"keeper": 0.3, "defence": 0.6, "midfield": 0.45, "attack": 0.8})
        frame = sim.frames.grab()
        truth = np.array(sim.truth()["foosmen_px"], dtype=float)
        colour = ColourModel.from_hex(profile.colors["controlled"])
        ident = identify_foosmen(detect_colour_blobs(frame.image, colour).uv_px)
        assert np.linalg.norm(ident.uv_px - truth, axis=1).max() < 2.0
        # ... and the tracker follows them after a move.
        tracker = FoosmenTracker(colour, ident.uv_px)
        sim.set_alphas({"keeper": 0.35, "defence": 0.62, "midfield": 0.5, "attack": 0.78})
        frame = sim.frames.grab()
        truth = np.array(sim.truth()["foosmen_px"], dtype=float)
        result = tracker.update(frame)
        assert result.found.all()
        assert np.linalg.norm(result.uv_px - truth, axis=1).max() < 2.0
    finally:
        sim.close()
