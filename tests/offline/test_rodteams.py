"""Foosmen read along the rod lines (vision/rodteams): men apart from their shadows, a rod's men as
most of its colour's runs, and every rod sampled between the side walls."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from foosworld.vision.rodlines import RodLines
from foosworld.vision.rodteams import (
    MAN_WIDTH_SPACINGS,
    WALL_MARGIN_SPACINGS,
    FieldSpan,
    band_grid,
    colour_runs,
    men_on_rod,
    men_runs,
    rod_men,
    rod_spacing_px,
    rods_between_walls,
    stray_runs,
)

SP = 50.0  # stations per rod spacing
FIELD = FieldSpan(np.zeros(8, int), np.full(8, 400), 2)


def _bands() -> SimpleNamespace:
    return SimpleNamespace(spacing_px=np.full(8, SP), step_px=np.ones(8))


def test_a_dark_man_and_his_shadow_are_one_run_too_wide_the_man_is_its_core() -> None:
    """Lit from above, a dark man's shadow on the field beside him is his team's dark cluster on
    part of the band across the rod: with him, one run wider than a man can be."""
    labels = np.zeros((8, 400, 5), np.int32)  # cluster 0: the field
    man, shadow = (180, 196), (150, 180)  # a man 16 stations wide, his shadow 30 more
    labels[3, man[0] : man[1], :] = 1  # the whole band across is his colour
    labels[3, shadow[0] : shadow[1], :2] = 1  # two of the five samples across: his shadow
    labels[3, shadow[0] : shadow[1], 2:] = 0
    width = man[1] - shadow[0]
    assert width > MAN_WIDTH_SPACINGS[1] * SP  # too wide for one man
    assert colour_runs(_bands(), FIELD, labels, (1,))[3] == []  # type: ignore[arg-type]
    (c, length), *rest = men_runs(_bands(), FIELD, labels, (1,))[3]  # type: ignore[arg-type]
    assert not rest
    assert abs(c - 0.5 * (man[0] + man[1] - 1)) <= 1.0 and abs(length - (man[1] - man[0])) <= 2.0
    # runs of a man's width are what colour_runs gives, unchanged
    labels[5, 60:75, :] = 1
    assert men_runs(_bands(), FIELD, labels, (1,))[5] == colour_runs(_bands(), FIELD, labels, (1,))[5]  # type: ignore[arg-type]


def test_a_colour_with_more_runs_than_men_holds_no_rod() -> None:
    """Five equally spaced runs among many more (the rods' steel, the field's lines) are no 5-man rod."""
    men = [(80.0 + 60.0 * k, 10.0) for k in range(5)]
    clutter = [(c, 6.0) for c in (105.0, 170.0, 230.0, 290.0, 350.0, 370.0)]  # each a man's gap off
    runs = sorted(men + clutter)
    assert men_on_rod(runs, 5, 0, 400, SP) is not None  # equally spaced 5 of them: held
    assert rod_men(runs, 5, 0, 400, SP) is None
    # the men with a part split off by a highlight, and one run more than the men (a hand): held
    runs = sorted([*men, (90.0, 4.0), (370.0, 8.0)])
    assert rod_men(runs, 5, 0, 400, SP) == men
    assert stray_runs(runs, men, 0, 400, SP) == 1


def test_a_rods_men_are_the_subset_that_leaves_the_fewest_runs_unexplained() -> None:
    """Two men 1.5 rod spacings apart, a shadow-split part beside each: of the pairs men_on_rod accepts,
    the two men (men_on_rod takes the first pair far enough apart)."""
    runs = [(60.0, 6.0), (100.0, 12.0), (110.0, 4.0), (175.0, 12.0), (185.0, 4.0)]
    first = men_on_rod(runs, 2, 0, 400, SP)
    assert first is not None and first[0] == (60.0, 6.0)
    assert rod_men(runs, 2, 0, 400, SP) == [(100.0, 12.0), (175.0, 12.0)]


def _rods(extents: list[tuple[float, float]]) -> RodLines:
    """8 horizontal rods at v = 100, 150, … with the given visible u-extents."""
    lines = np.array([[0.0, 1.0, -(100.0 + 50.0 * i)] for i in range(8)])
    ext = np.array([[[u0, 100.0 + 50.0 * i], [u1, 100.0 + 50.0 * i]] for i, (u0, u1) in enumerate(extents)])
    return RodLines(lines, np.array([1.0, 0.0, 0.0]), np.ones(8), ext, 0.0, np.zeros(8))


def test_every_rod_is_sampled_from_one_side_wall_to_the_other() -> None:
    """What is seen of a rod stops at a hand or runs on along an arm; the field between the walls
    (u = 200 … 600 here) is every rod's."""
    seen = [(150.0, 650.0), (250.0, 650.0), (150.0, 420.0), (-300.0, 650.0)] + [(150.0, 650.0)] * 4
    rods = _rods(seen)
    grid = band_grid(rods, None, 1.0)
    n = grid.uv_px.shape[1]
    wall_st = np.zeros((8, 2))
    for i in range(8):
        u0 = grid.uv_px[i, 0, 0]
        per = (grid.uv_px[i, -1, 0] - u0) / (n - 1)
        wall_st[i] = [(200.0 - u0) / per, (600.0 - u0) / per]
    span = FieldSpan(np.zeros(8, int), np.full(8, n), 2, wall_st)
    bands = SimpleNamespace(uv_px=grid.uv_px, spacing_px=rod_spacing_px(rods), step_px=grid.step_px)
    walled = rods_between_walls(rods, bands, span)  # type: ignore[arg-type]
    assert walled is not None
    margin = WALL_MARGIN_SPACINGS * 50.0
    assert np.allclose(walled.extent_px[:, 0, 0], 200.0 - margin)
    assert np.allclose(walled.extent_px[:, 1, 0], 600.0 + margin)
    assert np.allclose(walled.lines_h, rods.lines_h)
    # the local spacing at the field's middle, the same on every rod (parallel rods)
    assert np.allclose(rod_spacing_px(walled), 50.0)
    # without both walls there is nothing to sample between
    assert rods_between_walls(rods, bands, FieldSpan(span.lo, span.hi, 1, wall_st)) is None  # type: ignore[arg-type]
    half = wall_st.copy()
    half[:, 1] = np.nan
    assert rods_between_walls(rods, bands, FieldSpan(span.lo, span.hi, 2, half)) is None  # type: ignore[arg-type]
