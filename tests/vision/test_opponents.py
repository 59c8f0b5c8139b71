"""The opponent's men measured along its rod lines on rendered frames (vision/opponents.py).

Round trip against the simulator's truth: render with the opponent's rods at drawn α,
learn its colour from the frame alone, measure its men's Y and compare with where the
simulator put them. The world model is the true camera (calibration is tested elsewhere).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from foosworld.sim.poses import reference_pose  # noqa: E402
from foosworld.sim.profiles import load_profile  # noqa: E402
from foosworld.sim.table import SimTable  # noqa: E402
from foosworld.topology import rod_men_xy  # noqa: E402
from foosworld.vision.colour import ColourModel  # noqa: E402
from foosworld.vision.opponents import OpponentView, men_from_flags, rod_bands, runs  # noqa: E402
from foosworld.world import WorldModel  # noqa: E402


@pytest.mark.parametrize("pose", [1, 2, 4])
def test_learns_the_opponent_colour_and_measures_its_men(pose: int) -> None:
    profile = load_profile("eutaft")
    sim = SimTable(profile, reference_pose(pose, profile), seed=pose)
    try:
        rng = np.random.default_rng(pose)
        alphas = {r.role: float(rng.uniform(0.1, 0.9)) for r in profile.layout.opponent}
        sim.set_alphas(alphas, team="opponent")
        image = sim.frames.grab().image
        world = WorldModel(sim.camera, profile.ratios, profile.ball_radius_dw, profile.layout)
        ours = ColourModel.from_hex(profile.colors["controlled"])
        view = OpponentView.learn(image, world, [ours])
        assert view.colour.distance(ColourModel.from_hex(profile.colors["opponent"])) < 1.0
        roles = ("defence", "keeper")
        roi = view.roi_px(roles, sim.camera.image_size_px)
        frame = sim.frames.grab_roi(*roi)  # only the rods in front of our attack, as in play
        men = view.measure(frame.image, frame.roi_px, roles, frame.timestamp_s)
        for rod in profile.layout.opponent:
            if rod.role not in roles:
                continue
            true = np.sort(rod_men_xy(rod, alphas[rod.role], profile.ratios, profile.opponent_ratios)[:, 1])
            seen = np.array(men.y_dw[rod.role])
            assert len(seen) == rod.n_men
            assert np.abs(seen - true).max() < 0.01  # 6 mm on a 64 cm table
    finally:
        sim.close()


def test_no_opponent_colour_is_said_so() -> None:
    profile = load_profile("eutaft")
    sim = SimTable(profile, reference_pose(2, profile), seed=0)
    try:
        world = WorldModel(sim.camera, profile.ratios, profile.ball_radius_dw, profile.layout)
        field = np.full((1440, 1080, 3), (50, 125, 46), np.uint8)  # a bare green field
        with pytest.raises(ValueError, match="holds its layout"):
            OpponentView.learn(field, world)
    finally:
        sim.close()


def test_runs_and_men_along_a_band() -> None:
    flags = np.zeros(60, bool)
    flags[10:20] = True
    flags[21:24] = True  # a gap of one station: the same man
    flags[40:42] = True  # too short: not a man
    flags[57:] = True  # at the wall: a man partly hidden by it
    assert runs(flags) == [(10, 20), (21, 24), (40, 42), (57, 60)]
    assert runs(flags, max_gap=3) == [(10, 24), (40, 42), (57, 60)]
    profile = load_profile("eutaft")
    band = rod_bands(
        WorldModel(reference_pose(2, profile), profile.ratios, profile.ball_radius_dw, profile.layout),
        ["keeper"],
    )[0]
    ys = men_from_flags(flags, band, man_width_dw=0.05)
    assert ys == pytest.approx([0.5 * (band.y_dw[10] + band.y_dw[23]), 0.5 * (band.y_dw[57] + band.y_dw[59])])
