"""Honest shot scoring: the interval, the judge, and the opponent's shots on the simulator's physics."""

import numpy as np
import pytest

from foosworld.control.limits import REAL_TABLE, RodLimits, parse_limits
from foosworld.sim import scenarios
from foosworld.sim.opponent import LEVELS, SHOT_KINDS, Opponent, shot_plans


def test_wilson_interval():
    lo, hi = scenarios.wilson_interval(8, 10)
    assert lo == pytest.approx(0.490, abs=1e-3) and hi == pytest.approx(0.943, abs=1e-3)
    assert scenarios.wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = scenarios.wilson_interval(50, 50)
    assert hi == 1.0 and 0.92 < lo < 0.94


def test_rod_limits():
    lim = RodLimits(1.0, 4.0)
    assert lim.travel_time_s(lim.reach_m(0.3)) == pytest.approx(0.3)
    assert lim.travel_time_s(lim.reach_m(1.0)) == pytest.approx(1.0)
    assert parse_limits("real") == REAL_TABLE
    assert parse_limits("0.8,3") == RodLimits(0.8, 3.0)
    with pytest.raises(ValueError, match="SPEED,ACCEL"):
        parse_limits("fast-ish")


@pytest.fixture(scope="module")
def sim():
    from foosworld.experiments.play_sim import new_sim

    s = new_sim("eutaft", 2, 0, rod_limits=REAL_TABLE)
    yield s
    s.close()


def test_shots_go_in_undefended_and_baselines_score_the_same_shots(sim):
    """Every kind of shot, our rods up: most go in; replayed from the same state, the same path."""
    from foosworld.control.response import ANGLE_UP_RAD
    from foosworld.experiments.shots import Oracle, neutral, play_out

    rng = np.random.default_rng(3)
    plans = shot_plans(sim, 10, (1.0, 3.0), rng)  # slow: the shooter's script outlasts the strike
    assert {p.kind for p in plans} == set(SHOT_KINDS)
    opp = Opponent(sim, LEVELS[2])
    free, oracle, still = [], [], []
    for plan in plans:
        neutral(sim)
        opp.begin_shot(plan)
        s0 = scenarios.snapshot(sim)
        sim.set_angles(dict.fromkeys(sim.controlled_roles, ANGLE_UP_RAD))
        out, path = play_out(sim, opp, sim.step)
        free.append(out)
        scenarios.restore(sim, s0)
        opp.rewind()
        sim.set_angles(dict.fromkeys(sim.controlled_roles, ANGLE_UP_RAD))
        again, path2 = play_out(sim, opp, sim.step)
        assert again == out and np.allclose(path, path2, atol=1e-6)  # deterministic replay
        scenarios.restore(sim, s0)
        opp.rewind()
        still.append(play_out(sim, opp, sim.step)[0])
        scenarios.restore(sim, s0)
        opp.rewind()
        oracle.append(play_out(sim, opp, sim.step, Oracle(sim, opp, path))[0])
    assert free.count("goal") >= 7
    on_target = [k for k, f in enumerate(free) if f == "goal"]
    n_oracle = sum(oracle[k] == "blocked" for k in on_target)
    n_still = sum(still[k] == "blocked" for k in on_target)
    assert n_oracle >= n_still and n_oracle >= 0.6 * len(on_target)
    assert n_still < len(on_target)  # rods that never move let some in: the shots were really taken


def test_judge_calls_a_rolling_ball_undecided_only_after_the_timeout(sim):
    sim.place_ball((0.6, 0.5), (0.0, 0.3))
    judge = scenarios.ShotJudge(sim, timeout_s=0.3)
    t0 = sim.time_s
    assert judge(None) is None
    sim.step(0.1)
    assert judge(t0) is None
    sim.step(0.3)
    assert judge(t0) == "undecided"


def test_attack_counts_its_trials():
    from foosworld.experiments.shots import attack_counts

    trials = [
        {"outcome": "goal", "found": True, "strikes": [{"aim": "goal"}]},
        {"outcome": "undecided", "found": False, "strikes": []},
        {"outcome": "conceded", "found": True, "strikes": []},
    ]
    c = attack_counts(trials)
    counts = (c["trials"], c["goal"], c["conceded"], c["undecided"], c["found"], c["aimed"])
    assert counts == (3, 1, 1, 1, 2, 1)
    assert c["ci95"] == list(scenarios.wilson_interval(1, 3))
