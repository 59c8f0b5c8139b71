"""Encoder calibration (eq. 2) against a kinematic fake of the Rods interface."""

import numpy as np
import pytest

from foosworld.calibration.acquire import SweepSettings, calibrate_encoders
from foosworld.errors import EncoderError
from foosworld.world import EncoderCalibration

ROLES = ("keeper", "defence", "midfield", "attack")


class FakeRods:
    """Rods on rails with walls at 0 and stroke_m, raw counts = offset + scale * y + noise."""

    def __init__(self, rng, broken=None, stuck=None):
        self.rng = rng
        self.stroke_m = {r: s for r, s in zip(ROLES, (0.18, 0.41, 0.16, 0.27), strict=True)}
        self.offset = {r: rng.uniform(-5000, 5000) for r in ROLES}
        self.scale = {r: rng.choice([-1, 1]) * rng.uniform(2e4, 6e4) for r in ROLES}
        self.y = {r: rng.uniform(0, self.stroke_m[r]) for r in ROLES}
        self.v = dict.fromkeys(ROLES, 0.0)
        self.broken, self.stuck, self.t = broken, stuck, 0.0
        self.roles = ROLES

    def read_encoders(self):
        out = {}
        for r in ROLES:
            c = self.offset[r] + self.scale[r] * self.y[r] + self.rng.normal(0, 2.0)
            out[r] = 1234.0 if r == self.broken else c
        return out

    def drive(self, role, velocity):
        self.v[role] = velocity * 1.0  # full speed 1 m/s

    def move_to(self, role, counts):
        raise NotImplementedError

    def set_angle(self, role, angle_rad):
        pass

    def stop(self):
        self.v = dict.fromkeys(ROLES, 0.0)

    # clock
    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += dt
        for r in ROLES:
            y = self.y[r] + self.v[r] * dt
            if r == self.stuck:  # a rod that creeps forever (slipping clutch): never settles
                y = self.y[r] + 0.02 * dt
            self.y[r] = y if r == self.stuck else min(max(y, 0.0), self.stroke_m[r])


def test_walls_found_and_alpha_exact():
    rods = FakeRods(np.random.default_rng(3))
    cal = calibrate_encoders(rods, rods)
    for r in ROLES:
        assert cal.p_left[r] == pytest.approx(rods.offset[r], abs=5)
        assert cal.p_right[r] == pytest.approx(rods.offset[r] + rods.scale[r] * rods.stroke_m[r], abs=5)
        mid = rods.offset[r] + rods.scale[r] * 0.5 * rods.stroke_m[r]
        assert cal.alpha(r, mid) == pytest.approx(0.5, abs=1e-3)
        assert cal.counts(r, 2.0) == cal.p_right[r]  # clipped, never into a wall


def test_on_poll_sees_the_sweep():
    rods = FakeRods(np.random.default_rng(4))
    seen = []
    calibrate_encoders(rods, rods, on_poll=seen.append)
    assert len(seen) > 20 and set(seen[0]) == set(ROLES)


def test_encoder_that_never_changes_is_named():
    rods = FakeRods(np.random.default_rng(5), broken="midfield")
    with pytest.raises(EncoderError, match="midfield rod's encoder did not change"):
        calibrate_encoders(rods, rods)


def test_encoder_that_never_settles_ends_in_bounded_time():
    rods = FakeRods(np.random.default_rng(6), stuck="attack")
    with pytest.raises(EncoderError, match="attack rod's encoder never settled within 3 s"):
        calibrate_encoders(rods, rods, SweepSettings(timeout_s=3.0))
    assert rods.t < 4.0


def test_round_trip_counts_alpha():
    cal = EncoderCalibration({"keeper": 100.0}, {"keeper": -900.0})
    assert cal.alpha("keeper", cal.counts("keeper", 0.3)) == pytest.approx(0.3)
