"""Identification of the 11 controlled foosmen by projective invariants (METHOD §5).

Synthetic round trips: project the EUTAFT topology through a camera (perspective and
barrel distortion), draw all 22 foosmen, the ball and clutter, detect the team colour,
identify, and compare with the projected truth.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from vision_synth import COLOURS_BGR, EUTAFT, OPPONENT_OF, bgr_to_hex, camera_pose, render_scene

from foosworld.topology import Layout, RodSpec, TableLayoutError, controlled_men_xy
from foosworld.vision.blobs import detect_colour_blobs
from foosworld.vision.colour import ColourModel
from foosworld.vision.foosmen import identify_foosmen, y_directions_from_sweep

POSES = ["top", "top_roll180", "top_roll90", "oblique_end", "oblique_side", "oblique_corner"]
TEAMS = list(OPPONENT_OF)


def _candidates(image: np.ndarray, team: str) -> np.ndarray:
    return detect_colour_blobs(image, ColourModel.from_hex(bgr_to_hex(COLOURS_BGR[team]))).uv_px


@pytest.mark.parametrize(("pose", "team"), list(itertools.product(POSES, TEAMS)))
def test_identifies_all_foosmen_in_method_order(pose: str, team: str) -> None:
    rng = np.random.default_rng(10 * POSES.index(pose) + TEAMS.index(team))
    cam = camera_pose(pose)
    scene = render_scene(cam, team, rng)
    uv = _candidates(scene.image, team)
    assert len(uv) > 11  # clutter of the team colour got through: the invariants must sort it
    ident = identify_foosmen(uv, undistort=cam.undistort)
    err = np.linalg.norm(ident.uv_px - scene.truth_uv_px, axis=1)
    assert err.max() < 2.0, err
    assert ident.quality > 0.8
    assert set(ident.rods) == {"keeper", "defence", "midfield", "attack"}


@pytest.mark.parametrize("pose", POSES)
def test_works_without_undistortion(pose: str) -> None:
    """The first identification runs before λ is estimated (METHOD §7.1)."""
    cam = camera_pose(pose)
    scene = render_scene(cam, "red", np.random.default_rng(5))
    ident = identify_foosmen(_candidates(scene.image, "red"))
    assert np.linalg.norm(ident.uv_px - scene.truth_uv_px, axis=1).max() < 2.0


def test_same_seed_same_identification() -> None:
    cam = camera_pose("oblique_corner")
    a, b = (render_scene(cam, "teal", np.random.default_rng(9)) for _ in range(2))
    ia, ib = (identify_foosmen(_candidates(s.image, "teal")) for s in (a, b))
    np.testing.assert_array_equal(ia.uv_px, ib.uv_px)


def test_order_follows_handedness_and_a_mirrored_image_flips_it() -> None:
    """Default Y order: an unmirrored camera above the table (Z < 0) keeps orientation."""
    cam = camera_pose("oblique_side")
    scene = render_scene(cam, "blue", np.random.default_rng(2))
    uv = _candidates(scene.image, "blue")
    plain = identify_foosmen(uv)
    assert np.linalg.norm(plain.uv_px - scene.truth_uv_px, axis=1).max() < 2.0
    flipped = identify_foosmen(uv, mirrored=True)
    assert np.linalg.norm(flipped.uv_px[3:8] - scene.truth_uv_px[3:8][::-1], axis=1).max() < 2.0
    np.testing.assert_allclose(flipped.uv_px[0], plain.uv_px[0])  # a keeper has no order


def test_y_order_from_the_sweep_resolves_a_mirror() -> None:
    """Motion fixes Y: the men's displacement from the L (α = 0) to the R (α = 1) image."""
    cam = camera_pose("top_roll90")
    w = cam.image_size_px[0]
    idents, truths = [], []
    for a in (0.0, 1.0):
        s = render_scene(cam, "purple", np.random.default_rng(4), alphas=dict.fromkeys(EUTAFT_ROLES, a))
        mirror = s.image[:, ::-1].copy()  # a camera driver that flips the image
        uv = _candidates(mirror, "purple")
        idents.append(identify_foosmen(uv))
        truths.append(np.column_stack([w - 1 - s.truth_uv_px[:, 0], s.truth_uv_px[:, 1]]))
    ydirs = y_directions_from_sweep(*idents)
    for ident, truth in zip(idents, truths, strict=True):
        fixed = ident.with_y_direction(ydirs)
        assert np.linalg.norm(fixed.uv_px - truth, axis=1).max() < 2.0


EUTAFT_ROLES = ("keeper", "defence", "midfield", "attack")


def test_a_near_colour_opponent_is_rejected_by_geometry() -> None:
    """Opponents inside the team mask double the candidates; the 1-2-_-5-_-3 pattern still holds."""
    cam = camera_pose("top")
    scene = render_scene(cam, "red", np.random.default_rng(3), opponent="orange")
    mask_colour = ColourModel(hue_centre=5.0, hue_halfwidth=14.0, sat_range=(80, 255), val_range=(40, 255))
    blobs = detect_colour_blobs(scene.image, mask_colour)
    assert len(blobs) >= 20
    red = ColourModel.from_hex(bgr_to_hex(COLOURS_BGR["red"]))
    ident = identify_foosmen(blobs.uv_px, weights=red.score_hsv(blobs.mean_hsv))
    assert np.linalg.norm(ident.uv_px - scene.truth_uv_px, axis=1).max() < 2.0


# -- failure paths ----------------------------------------------------------------------


def test_hidden_midfielder_is_a_clear_error() -> None:
    cam = camera_pose("top")
    scene = render_scene(cam, "yellow", np.random.default_rng(6), hide=(5,))
    with pytest.raises(TableLayoutError, match="found 4 collinear candidates for the 5-man midfield rod"):
        identify_foosmen(_candidates(scene.image, "yellow"))


def test_hidden_attacker_is_a_clear_error() -> None:
    cam = camera_pose("oblique_end")
    scene = render_scene(cam, "blue", np.random.default_rng(6), hide=(9,))
    with pytest.raises(TableLayoutError, match="3-man attack rod"):
        identify_foosmen(_candidates(scene.image, "blue"))


def test_too_few_candidates() -> None:
    with pytest.raises(TableLayoutError, match="found only 10 team-colour candidates, 11"):
        identify_foosmen(np.random.default_rng(0).uniform(0, 500, (10, 2)))


def test_three_man_keeper_rod_breaks_the_layout() -> None:
    cam = camera_pose("oblique_corner")
    scene = render_scene(cam, "red", np.random.default_rng(8), extra_keeper_men=2, clutter=False)
    with pytest.raises(TableLayoutError, match="keeper rod has 3 foosmen: this table breaks"):
        identify_foosmen(_candidates(scene.image, "red"))


def test_a_described_three_man_keeper_layout_works() -> None:
    """**Beyond**: with the layout as data, a 3-man goalie table is identified too."""
    rods = [
        ("controlled", "keeper", 3),
        ("controlled", "defence", 2),
        ("opponent", "attack", 3),
        ("controlled", "midfield", 5),
        ("opponent", "midfield", 5),
        ("controlled", "attack", 3),
        ("opponent", "defence", 2),
        ("opponent", "keeper", 3),
    ]
    layout = Layout(tuple(RodSpec(i, t, r, n) for i, (t, r, n) in enumerate(rods)))
    from foosworld.topology import TopologyRatios

    ratios = TopologyRatios.from_strokes(
        {"keeper": 0.46, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64, layout
    )
    cam = camera_pose("oblique_side")
    scene = render_scene(cam, "teal", np.random.default_rng(1), ratios=ratios, layout=layout)
    ident = identify_foosmen(_candidates(scene.image, "teal"), layout=layout)
    assert ident.uv_px.shape == (13, 2)
    assert np.linalg.norm(ident.uv_px - scene.truth_uv_px, axis=1).max() < 2.0


# -- the invariant itself -----------------------------------------------------------------


def test_truth_helper_matches_topology() -> None:
    cam = camera_pose("top")
    scene = render_scene(cam, "red", np.random.default_rng(0), clutter=False)
    xy = controlled_men_xy(EUTAFT, scene.alphas)
    np.testing.assert_allclose(scene.truth_uv_px, cam.project(np.column_stack([xy, np.zeros(11)])))


@pytest.mark.parametrize("pose", ["top", "oblique_end", "oblique_corner"])
def test_team_coloured_bumpers_beside_the_attack_are_not_taken_for_its_outer_men(pose: str) -> None:
    """Bumpers outside both walls are rigid with the rod and symmetric about its middle man:
    (bumper, middle attacker, bumper) is collinear and equally spaced too, and wider. A rod's
    men are consecutive along it, and that triple passes over the two outer attackers."""
    cam = camera_pose(pose, lam=0.0)
    alphas = dict.fromkeys(EUTAFT_ROLES, 0.5)
    men = controlled_men_xy(EUTAFT, alphas)
    x_attack = men[-1, 0]
    bumpers = np.array([[x_attack, -0.12], [x_attack, 1.12]])  # 0.62 d_w either side of Y = 0.5
    xyz = np.column_stack([np.vstack([men, bumpers]), np.zeros(13)])
    uv = cam.project(xyz)
    ident = identify_foosmen(uv)
    np.testing.assert_allclose(ident.uv_px, uv[:11], atol=1e-6)
