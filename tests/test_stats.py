"""Game statistics on exact synthetic ball tracks."""

import numpy as np
import pytest

from foosworld.stats import Field, game_stats
from foosworld.topology import TopologyRatios

RATIOS = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
FLD = Field(RATIOS, 64.0, ball_radius_dw=1.5 / 64)


def _roll(p0, v_m_s, t0, t1, dt=0.01):
    t = np.arange(t0, t1, dt)
    v = np.asarray(v_m_s) / 0.64
    return t, np.asarray(p0) + np.outer(t - t0, v)


def test_a_shot_that_scores_and_one_that_is_saved(tmp_path):
    # still at our attack, then struck at 5 m/s (18 km/h) straight at their goal: a goal
    t_a, xy_a = _roll((1.25, 0.5), (0.0, 0.0), 0.0, 0.5)
    t_b, xy_b = _roll((1.25, 0.5), (5.0, 0.0), 0.5, 0.62)
    # the ball is put back, the opponent shoots at 3 m/s and our keeper turns it back
    t_c, xy_c = _roll((0.9, 0.45), (0.0, 0.0), 0.7, 1.0)
    t_d, xy_d = _roll((0.9, 0.45), (-3.0, 0.0), 1.0, 1.18)
    t_e, xy_e = _roll(xy_d[-1], (1.0, 0.0), 1.18, 1.4)
    t = np.concatenate([t_a, t_b, [0.65], t_c, t_d, t_e])
    xy = np.vstack([xy_a, xy_b, [[np.nan, np.nan]], xy_c, xy_d, xy_e])
    st = game_stats(t, xy, FLD, out_dir=tmp_path)
    assert st["goals"] == {"ours": 1, "opponent": 0}
    shots = [s for s in st["shots"] if s["speed_kmh"] > 5]
    assert [(s["team"], s["outcome"]) for s in shots] == [("ours", "goal"), ("opponent", "saved")]
    assert shots[0]["speed_kmh"] == pytest.approx(18.0, rel=0.02)
    assert shots[1]["speed_kmh"] == pytest.approx(10.8, rel=0.02)
    assert st["saves"]["ours"] == 1
    pos = st["possession"]
    assert pos["ours"] + pos["opponent"] == pytest.approx(1.0)
    assert sum(pos["thirds"].values()) == pytest.approx(1.0)
    assert (tmp_path / "heatmap.png").is_file() and (tmp_path / "shotmap.png").is_file()


def test_possession_by_nearest_rod():
    # a still ball just in front of our midfield (rod 3), then of their midfield (rod 4)
    t = np.arange(0, 2, 0.01)
    xy = np.where((t < 0.5)[:, None], [3.1 * RATIOS.d_r, 0.3], [3.9 * RATIOS.d_r, 0.3])
    st = game_stats(t, xy, FLD)
    assert st["possession"]["ours"] == pytest.approx(0.25, abs=0.01)
    assert st["possession"]["thirds"]["middle"] == pytest.approx(1.0)
    assert st["shots"] == []


def test_bad_input_says_what_is_wrong():
    with pytest.raises(ValueError, match="3 times but 2 ball positions"):
        game_stats(np.zeros(3), np.zeros((2, 2)), FLD)
