"""The referee and the attacking opponent on the simulator's physics (no player, no rendering)."""

import numpy as np
import pytest

from foosworld.control.limits import REAL_TABLE
from foosworld.sim.opponent import LEVELS, Opponent


@pytest.fixture(scope="module")
def sim():
    from foosworld.experiments.play_sim import new_sim

    s = new_sim("eutaft", 2, 0, rod_limits=REAL_TABLE)
    yield s
    s.close()


def test_referee_counts_a_goal_and_serves_towards_the_team_that_conceded(sim):
    from foosworld.control.response import ANGLE_UP_RAD
    from foosworld.experiments.match import Referee

    sim.set_angles(dict.fromkeys(sim.controlled_roles, ANGLE_UP_RAD))
    ref = Referee(sim, np.random.default_rng(0), {"ours": 0, "opponent": 0}, [], t0_s=sim.time_s)
    sim.place_ball((0.5 * sim.profile.ratios.d_r, 0.5), (-2.0, 0.0))  # into our goal
    events = []
    for _ in range(100):
        sim.step(0.01)
        ev = ref.check()
        if ev:
            events.append(ev)
            break
    assert events == ["goal"] and ref.score == {"ours": 0, "opponent": 1}
    x, _, _ = sim.ball_xyz_dw()
    assert x == pytest.approx(0.5 * sim.profile.ratios.d_l, abs=0.01)  # on the centre spot
    assert sim.ball_velocity_xy_m_s()[0] < 0  # rolling towards us, who conceded


def test_a_dead_ball_is_served_again(sim):
    from foosworld.experiments.match import DEAD_BALL_S, Referee

    ref = Referee(sim, np.random.default_rng(1), {"ours": 0, "opponent": 0}, [], t0_s=sim.time_s)
    sim.place_ball((0.5 * sim.profile.ratios.d_l, 0.2))  # between the midfields, out of reach
    evs = []
    for _ in range(int((DEAD_BALL_S + 0.5) / 0.01)):
        sim.step(0.01)
        evs.append(ref.check())
    assert "serve" in evs and ref.serves == 1


def test_the_opponent_strikes_a_slow_ball_in_reach_at_its_level_speed(sim):
    from foosworld.control.response import ANGLE_UP_RAD

    sim.set_angles(dict.fromkeys(sim.controlled_roles, ANGLE_UP_RAD))
    opp = Opponent(sim, LEVELS[2], attacks=True, rng=np.random.default_rng(0))
    r = sim.profile.ratios
    sim.place_ball((2 * r.d_r - 0.3 * r.d_r, 0.45))  # in front of its attack, within its reach
    speeds = []
    for _ in range(150):
        opp.act()
        sim.step(0.01)
        speeds.append(float(np.hypot(*sim.ball_velocity_xy_m_s())))
    assert opp.shots_taken >= 1 and opp.strike_s is not None
    assert 2.5 < max(speeds) < 6.5
