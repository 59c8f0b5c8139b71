"""The ball's Kalman filter on exact trajectories with measurement noise of the vision's size."""

import numpy as np
import pytest

from foosworld.control.kalman import BallKalman


def _track(kf, rng, p0, v, t0=0.0, n=20, dt=0.01, sigma=0.003):
    for k in range(n):
        t = t0 + k * dt
        kf.update(np.asarray(p0) + np.asarray(v) * (t - t0) + rng.normal(0, sigma, 2), t)
    return t0 + (n - 1) * dt


def test_velocity_converges_and_prediction_compensates_latency():
    rng = np.random.default_rng(0)
    kf = BallKalman()
    t = _track(kf, rng, (1.0, 0.3), (-4.0, 1.0))
    xy, v = kf.predict(t)
    assert np.linalg.norm(v - [-4.0, 1.0]) < 0.5  # d_w/s, from 20 frames of 2 mm noise
    ahead, _ = kf.predict(t + 0.03)  # 30 ms of latency
    truth = np.array([1.0, 0.3]) + np.array([-4.0, 1.0]) * (t + 0.03)
    assert np.linalg.norm(ahead - truth) < 0.012  # < 8 mm, where the stale position is 13 cm off


def test_prediction_bounces_off_a_side_wall():
    rng = np.random.default_rng(1)
    kf = BallKalman()
    t = _track(kf, rng, (1.0, 0.8), (-1.0, 2.0), n=10)  # Y 0.8 → 0.98 at t = 0.09
    xy, v = kf.predict(t + 0.1)  # would be Y 1.18 without the wall
    assert xy[1] == pytest.approx(0.82, abs=0.03) and v[1] < -1.5


def test_coasts_while_hidden_then_forgets():
    rng = np.random.default_rng(2)
    kf = BallKalman(coast_s=0.5)
    t = _track(kf, rng, (0.5, 0.5), (1.0, 0.0))
    assert kf.predict(t + 0.2)[0][0] == pytest.approx(0.5 + 1.0 * (t + 0.2), abs=0.02)
    assert kf.predict(t + 0.6) is None


def test_a_kick_restarts_the_velocity():
    rng = np.random.default_rng(3)
    kf = BallKalman()
    t = _track(kf, rng, (0.5, 0.5), (0.0, 0.0))
    t2 = _track(kf, rng, (0.5, 0.5), (5.0, 0.0), t0=t + 0.01, n=5)  # struck at 5 d_w/s
    _, v = kf.predict(t2)
    assert kf.restarts >= 1 and v[0] > 3.5
