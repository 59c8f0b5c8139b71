"""Topology from many rod positions (calibration/sightings.py), on exact synthetic views.

The controlled foosmen lie on the rod plane; any camera maps that plane to the
(undistorted) image by a homography, so a homography stands in for the camera here.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from foosworld.calibration.sightings import fit_sightings, off_track, track_at
from foosworld.errors import CalibrationError
from foosworld.topology import DEFAULT_LAYOUT, TopologyRatios, controlled_slices, men_y

ALPHAS = np.array([0.0, 1.0, 0.15, 0.35, 0.5, 0.65, 0.85])
TRUE = TopologyRatios(
    s_k=0.277, s_d=0.648, s_m=0.247, s_a=0.416, delta_k=0.3615, delta_d=0.352, delta_m=0.18825,
    delta_a=0.292, d_l=1.64,
)  # fmt: skip
# an oblique view: rod index and Y (d_w) → pixels, with strong perspective
H = np.array([[0.0, 620.0, 230.0], [140.0, 30.0, 260.0], [0.05, 0.12, 1.0]])


def _views() -> np.ndarray:
    out = []
    for a in ALPHAS:
        pts = []
        for rod in DEFAULT_LAYOUT.controlled:
            ys = men_y(a, TRUE.stroke(rod.role), TRUE.spacing(rod.role), rod.n_men)
            pts += [(rod.index, y) for y in ys]
        out.append(cv2.perspectiveTransform(np.asarray(pts, float)[None], H)[0])
    return np.stack(out)  # (M, 11, 2)


def _assert_exact(fit) -> None:
    for rod in DEFAULT_LAYOUT.controlled:
        assert fit.strokes[rod.role] == pytest.approx(TRUE.stroke(rod.role), abs=1e-6), rod.role
        assert fit.spacings[rod.role] == pytest.approx(TRUE.spacing(rod.role), abs=1e-6), rod.role


def test_every_sighting_seen_gives_the_exact_ratios():
    fit = fit_sightings(ALPHAS, _views(), np.zeros((len(ALPHAS), 11), bool))
    _assert_exact(fit)
    assert fit.rms_px < 1e-4  # (OpenCV fits the homography in single precision)
    assert fit.ratios(TRUE.d_l).as_dict() == pytest.approx(TRUE.as_dict(), abs=1e-6)


def test_a_rod_never_seen_whole_still_gives_its_ratios():
    # The midfield's last man is hidden from α = 0.5 on, its first man up to α = 0.35 (a
    # wall in an oblique view): no position shows all five men, but pairs of the men seen at
    # both of two positions still give the cross-ratios (eq. 10).
    hidden = np.zeros((len(ALPHAS), 11), bool)
    mid = controlled_slices(DEFAULT_LAYOUT)["midfield"]
    hidden[ALPHAS >= 0.5, mid.stop - 1] = True
    hidden[ALPHAS <= 0.35, mid.start] = True
    _assert_exact(fit_sightings(ALPHAS, _views(), hidden))


def test_a_rod_hidden_but_for_one_man_says_which_rod():
    hidden = np.zeros((len(ALPHAS), 11), bool)
    att = controlled_slices(DEFAULT_LAYOUT)["attack"]
    hidden[:, att.start + 1 : att.stop] = True  # only one attack man ever seen
    with pytest.raises(CalibrationError, match="attack rod was never seen with two of its foosmen") as err:
        fit_sightings(ALPHAS, _views(), hidden)
    assert "seen so at α = none of 7 positions; 7 of its 21 sightings whole" in str(err.value)


@pytest.mark.parametrize("seen_once", [False, True])
def test_a_rod_never_found_says_which_rod(seen_once):
    """Issue 11: a rod whose men were never (or once) found crashed in line_fit (IndexError)."""
    uv = _views()
    defence = controlled_slices(DEFAULT_LAYOUT)["defence"]
    uv[:, defence] = np.nan  # the blobs of the team colour missed the rod at every position
    if seen_once:
        uv[2, defence.start] = _views()[2, defence.start]
    with pytest.raises(CalibrationError, match="defence rod was never seen with two of its foosmen"):
        fit_sightings(ALPHAS, uv, np.zeros((len(ALPHAS), 11), bool))


def test_a_misidentified_sighting_is_off_its_track():
    # At α = 1 the keeper and both defenders were taken from other team-coloured blobs (a
    # bumper, a handle): each lands well off where its other six sightings put it.
    uv = _views()
    noisy = uv + np.random.default_rng(0).normal(0.0, 0.3, uv.shape)
    assert not off_track(ALPHAS, noisy, np.zeros((len(ALPHAS), 11), bool)).any()
    wrong = noisy.copy()
    i_R = int(np.flatnonzero(ALPHAS == 1.0)[0])
    wrong[i_R, 0] += (130.0, 0.0)
    wrong[i_R, 1] = noisy[i_R, 2]  # the other defender taken for the first
    wrong[i_R, 2] += (0.0, -60.0)
    flagged = off_track(ALPHAS, wrong, np.zeros((len(ALPHAS), 11), bool))
    expect = np.zeros_like(flagged)
    expect[i_R, :3] = True
    assert np.array_equal(flagged, expect)
    # left out, the ratios are exact again; kept, the defence's are not
    hidden = np.zeros((len(ALPHAS), 11), bool)
    fit = fit_sightings(ALPHAS, wrong, hidden | flagged)
    for rod in DEFAULT_LAYOUT.controlled:
        assert fit.strokes[rod.role] == pytest.approx(TRUE.stroke(rod.role), abs=3e-3), rod.role
    bad = fit_sightings(ALPHAS, wrong, hidden)
    assert abs(bad.strokes["defence"] - TRUE.s_d) > 0.01


def test_a_foosman_seen_at_too_few_positions_is_not_judged():
    uv = _views()
    skip = np.zeros((len(ALPHAS), 11), bool)
    skip[3:, 0] = True  # the keeper seen at three positions only
    uv[0, 0] += 200.0
    assert not off_track(ALPHAS, uv, skip)[:, 0].any()


def test_a_foosmans_track_extrapolates_to_the_walls():
    # identified only in the middle of the stroke (α 0.35-0.65), as when the men near the
    # walls merge with them: the projective track finds the walls' positions, a line does not
    uv = _views()
    mid = np.isin(ALPHAS, [0.35, 0.5, 0.65])
    walls = np.array([0.0, 1.0])
    for m in range(11):
        pred = track_at(ALPHAS[mid], uv[mid, m], walls)
        true = uv[np.isin(ALPHAS, walls), m][np.argsort(ALPHAS[np.isin(ALPHAS, walls)])]
        assert np.abs(pred - true).max() < 1e-6
    a, b = uv[ALPHAS == 0.35][0], uv[ALPHAS == 0.65][0]
    linear = a + (1.0 - 0.35) / 0.3 * (b - a)  # what the prediction was: off by perspective
    assert np.linalg.norm(linear - uv[ALPHAS == 1.0][0], axis=1).max() > 0.5


def test_a_keeper_against_scenery_of_his_colour_everywhere_keeps_his_whole_sightings():
    """A keeper touching blanked scenery at every α would leave no stroke: his sightings that
    are as large as his largest are kept for him; a midfielder's are not (his team mates stand
    in), nor a keeper's that lost pixels, nor any while two clear sightings exist."""
    from foosworld.calibration.pipeline import _readmitted

    M = 7
    uv = np.ones((M, 11, 2))
    area = np.full((M, 11), 100.0)
    area[2, 0] = 70.0  # one keeper blob cut by the blanking
    hidden = np.zeros((M, 11), bool)
    touching = np.zeros((M, 11), bool)
    touching[:, 0] = True  # the keeper, everywhere
    touching[:, 5] = True  # a midfielder, everywhere
    alone = np.zeros(11, bool)
    alone[0] = True
    got = _readmitted(touching, hidden, uv, area, alone)
    assert got[:, 0].tolist() == [True, True, False, True, True, True, True]
    assert not got[:, 1:].any()
    touching[:2, 0] = False  # seen clear at two positions: nothing to readmit
    assert not _readmitted(touching, hidden, uv, area, alone).any()
