import math

import numpy as np
import pytest

from foosworld.topology import (
    DEFAULT_LAYOUT,
    Layout,
    RodSpec,
    TableLayoutError,
    TopologyRatios,
    controlled_men_xy,
    reach_offsets,
    workspaces,
)

EUTAFT = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)


def test_default_layout_is_1_2_3_5_5_3_2_1():
    assert [r.n_men for r in DEFAULT_LAYOUT.rods] == [1, 2, 3, 5, 5, 3, 2, 1]
    assert [r.role for r in DEFAULT_LAYOUT.controlled] == ["keeper", "defence", "midfield", "attack"]
    assert [r.index for r in DEFAULT_LAYOUT.controlled] == [0, 1, 3, 5]
    assert DEFAULT_LAYOUT.n_controlled_men == 11


def test_spacings_follow_eq_12():
    assert EUTAFT.delta_d == pytest.approx(0.352)
    assert EUTAFT.delta_m == pytest.approx(0.188, abs=5e-4)
    assert EUTAFT.delta_a == pytest.approx(0.292)
    assert EUTAFT.delta_k == pytest.approx(0.3615)
    EUTAFT.validate()
    assert EUTAFT.d_r == pytest.approx(1.64 / 7)
    assert EUTAFT.d_h == pytest.approx(0.5 * 1.64 / 7)


def test_foosmen_reach_both_walls():
    left = controlled_men_xy(EUTAFT, dict.fromkeys(("keeper", "defence", "midfield", "attack"), 0.0))
    right = controlled_men_xy(EUTAFT, dict.fromkeys(("keeper", "defence", "midfield", "attack"), 1.0))
    assert left.shape == (11, 2)
    # non-keeper rods: first man at the left wall at α=0, last man at the right wall at α=1
    for first, last in [(1, 2), (3, 7), (8, 10)]:
        assert left[first, 1] == pytest.approx(0.0)
        assert right[last, 1] == pytest.approx(1.0)
    # keeper: stoppers δ_k from each side
    assert left[0, 1] == pytest.approx(EUTAFT.delta_k)
    assert right[0, 1] == pytest.approx(1 - EUTAFT.delta_k)
    np.testing.assert_allclose(left[:, 0], EUTAFT.d_r * np.array([0, 1, 1, 3, 3, 3, 3, 3, 5, 5, 5]))


def test_workspaces_match_eq_25():
    r_b = 1.5 / 64
    ws = workspaces(EUTAFT, r_b)
    d_h = EUTAFT.d_h
    d_f1 = math.sqrt(d_h**2 - (d_h - r_b) ** 2)
    d_f2 = d_f1 - r_b
    assert reach_offsets(EUTAFT, r_b) == pytest.approx((d_f1, d_f2))
    assert len(ws) == 11
    mid2 = ws[5]  # third midfielder (index 2 on the rod)
    assert (mid2.role, mid2.man) == ("midfield", 2)
    assert mid2.y_left == pytest.approx(2 * EUTAFT.delta_m)
    assert mid2.y_right == pytest.approx(EUTAFT.s_m + 2 * EUTAFT.delta_m)
    assert mid2.x_front == pytest.approx(3 * EUTAFT.d_r + d_f1)
    assert mid2.x_back == pytest.approx(3 * EUTAFT.d_r - d_f2)
    keeper = ws[0]
    assert (keeper.y_left, keeper.y_right) == pytest.approx((EUTAFT.delta_k, EUTAFT.delta_k + EUTAFT.s_k))
    assert keeper.holds(0.0, 0.5) and not keeper.holds(0.0, 0.1)


def test_eq_12_violation_is_named():
    bad = TopologyRatios(**{**EUTAFT.as_dict(), "delta_d": 0.30})
    with pytest.raises(TableLayoutError, match="defence rod breaks eq. 12"):
        bad.validate()


def test_stroke_shorter_than_spacing_is_refused():
    short = TopologyRatios.from_strokes({"keeper": 0.3, "defence": 0.6, "midfield": 0.12, "attack": 0.4}, 1.7)
    with pytest.raises(TableLayoutError, match="midfield stroke .* not longer than its spacing"):
        short.validate(foot_width_dw=0.03)


def test_layout_rejects_nonsense():
    with pytest.raises(TableLayoutError, match="unknown role"):
        Layout((RodSpec(0, "controlled", "goalie", 1), RodSpec(1, "opponent", "keeper", 1)))
    with pytest.raises(TableLayoutError, match="repeat a role"):
        Layout((RodSpec(0, "controlled", "keeper", 1), RodSpec(1, "controlled", "keeper", 1)))
