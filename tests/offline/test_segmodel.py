"""Per-segment ratios, d_l and pose from the rods-first reading (offline/segmodel.py).

Truth: a camera and a table of the simulator's profiles; the men of the first team are
projected at known α's (a segment where the rods reach their walls, and one where the
defence rod stops short of its left wall), as the rods-first reading would hand them over.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import pytest

from foosworld.offline.annotate import Annotator, top_view_points
from foosworld.offline.scene import FrameScene, Scene, SegmentScene
from foosworld.offline.segmodel import segment_model
from foosworld.offline.track import FrameTrack
from foosworld.sim.poses import reference_pose
from foosworld.sim.profiles import load_profile
from foosworld.topology import DEFAULT_LAYOUT, TopologyRatios, controlled_slices
from foosworld.world import WorldModel

EUTAFT = load_profile("eutaft")
ROLES = ("keeper", "defence", "midfield", "attack")


def _scene(world: WorldModel, low: dict[str, float], reverse: bool = False, n: int = 20) -> Scene:
    """One in-view segment of ``n`` frames; each rod sweeps from ``low[role]`` (default 0) to 1."""
    rng = np.random.default_rng(1)
    frames = []
    for i in range(n):
        phase = {r: (i / (n - 1) + k * 0.25) % 1.0 for k, r in enumerate(ROLES)}
        alphas = {r: low.get(r, 0.0) + (1 - low.get(r, 0.0)) * abs(2 * phase[r] - 1) for r in ROLES}
        # every rod rests at both ends of its sweep for two frames (a lone extreme is not trusted)
        if i < 2 * len(ROLES):
            alphas[ROLES[i // 2]] = low.get(ROLES[i // 2], 0.0)
        elif i < 4 * len(ROLES):
            alphas[ROLES[i // 2 - len(ROLES)]] = 1.0
        px = world.predict_foosmen_px(alphas) + rng.normal(0.0, 0.05, (11, 2))
        opp = _opponent_px(world, {r: 1.0 - a for r, a in alphas.items()})
        if reverse:  # the reading's own order along the rod line
            for sl in controlled_slices(DEFAULT_LAYOUT).values():
                px[sl], opp[sl] = px[sl][::-1], opp[sl][::-1]
        frames.append(FrameScene(i, 0, 8, 2, True, (px, opp), (4, 4)))
    seg = SegmentScene(
        0,
        0,
        n,
        world.camera.lam,
        1e-9,
        "given",
        None,
        8,
        "",
        None,
        cast(Any, object()),
        None,
        (1.0, 1.0),
        True,
        None,
    )
    return Scene(tuple(frames), (seg,), world.camera.image_size_px, 0.5)


def _opponent_px(world: WorldModel, alphas: dict[str, float]) -> np.ndarray:
    """(11, 2) the opponent's men (its keeper first), each rod in our +Y order (it faces the other way)."""
    r = world.ratios
    rows = []
    for rod in sorted((x for x in world.layout.rods if x.team == "opponent"), key=lambda x: -x.index):
        s, d = r.stroke(rod.role), r.spacing(rod.role)
        y = (
            [1.0 - (alphas[rod.role] * s + d)]
            if rod.n_men == 1
            else [1.0 - (alphas[rod.role] * s + j * d) for j in range(rod.n_men)][::-1]
        )
        rows += [[rod.index * r.d_r, yy, world.blob_z_dw] for yy in y]
    return np.asarray(world.camera.project(np.array(rows)))


@pytest.fixture(scope="module")
def world() -> WorldModel:
    return WorldModel(reference_pose(2, EUTAFT), EUTAFT.ratios, 0.02)


@pytest.mark.parametrize("reverse", [False, True])
def test_rods_at_their_walls_give_ratios_d_l_and_pose(world: WorldModel, reverse: bool) -> None:
    scene = _scene(world, {}, reverse)
    m = segment_model(scene, scene.segments[0])
    truth: TopologyRatios = EUTAFT.ratios
    assert "d_l" not in m.not_estimated and "pose" not in m.not_estimated, m.not_estimated
    assert m.d_l == pytest.approx(truth.d_l, rel=0.02)
    assert m.d_l_std is not None and 0 < m.d_l_std < 0.1
    assert m.ratios is not None and m.ratios_std is not None
    for key in ("s_d", "s_m", "s_a", "delta_d", "delta_m", "delta_a", "s_k", "delta_k"):
        assert m.ratios[key] == pytest.approx(getattr(truth, key), abs=0.01), key
        assert 0 < m.ratios_std[key] < 0.05, key
    assert m.rvec is not None and m.rvec_std is not None and m.tvec is not None
    assert np.allclose(m.rvec, world.camera.rvec, atol=0.02)
    assert m.world is not None
    assert all(w["reached_L"] and w["reached_R"] for w in m.walls.values())


def test_a_rod_short_of_its_wall_leaves_d_l_not_estimated(world: WorldModel) -> None:
    scene = _scene(world, {"defence": 0.3})
    m = segment_model(scene, scene.segments[0])
    assert m.d_l is None and m.rvec is None and m.world is None
    assert "defence rod never reached its left wall" in m.not_estimated["d_l"]
    assert "defence rod never reached its left wall" in m.not_estimated["s_d"]
    assert m.ratios is not None and "s_m" in m.ratios and "s_d" not in m.ratios
    assert m.ratios["s_m"] == pytest.approx(EUTAFT.ratios.s_m, abs=0.01)


def test_a_lone_extreme_does_not_stand_for_a_wall(world: WorldModel) -> None:
    """One misread frame far beyond the defence rod's real extreme is not taken as its wall."""
    scene = _scene(world, {"defence": 0.3})
    frames = list(scene.frames)
    px, opp = frames[10].men_px  # type: ignore[misc]
    sl = controlled_slices(DEFAULT_LAYOUT)["defence"]
    far = px.copy()
    far[sl] = world.predict_foosmen_px(dict.fromkeys(ROLES, 0.0))[sl]  # as if at α = 0, once
    frames[10] = FrameScene(10, 0, 8, 2, True, (far, opp), (4, 4))
    m = segment_model(
        Scene(tuple(frames), scene.segments, scene.image_size_px, scene.scale), scene.segments[0]
    )
    assert "defence rod never reached its left wall" in m.not_estimated["d_l"]


def test_top_view_of_a_model_puts_the_men_on_their_rods(world: WorldModel) -> None:
    alphas = dict.fromkeys(ROLES, 0.5)
    px = world.predict_foosmen_px(alphas)
    ft = FrameTrack(0, 0.0, px, None, True, 8, None, None, None, {})
    ours, _, _, axes = top_view_points(ft, world)
    assert ours is not None and "d_r" in axes
    rods = [0, 1, 3, 5]  # our keeper, defence, midfield, attack rods (METHOD §2)
    x_expected = np.concatenate(
        [np.full(r.n_men, i) for r, i in zip(DEFAULT_LAYOUT.controlled, rods, strict=True)]
    )
    # blob centroids hang below the rods: back-projected on their own plane they sit on them
    assert np.allclose(ours[:, 0], x_expected, atol=0.05)
    image = np.zeros((*world.camera.image_size_px[::-1], 3), np.uint8)
    out = Annotator(scale=0.5)(image, ft, world)
    h, w = out.shape[:2]
    assert out[: h // 2, w // 2 :].any()  # the inset top view, top right
