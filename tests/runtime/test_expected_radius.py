"""The ball's expected image radius the tracker asks for at every ROI (runtime.session)."""

from __future__ import annotations

import numpy as np
import pytest

from fakes import FakeTable, bumped
from foosworld.camera import Camera, look_at
from foosworld.runtime.model_ref import ModelRef
from foosworld.runtime.session import ExpectedBallRadius
from foosworld.vision.first_ball import tracked_ball_radius_px as ball_radius_px


def _oblique_world():  # type: ignore[no-untyped-def]
    # about twice the ball's size near the camera as at the far end
    rvec, tvec = look_at(np.array([-0.6, -0.3, -1.4]), np.array([0.82, 0.5, 0.1]), np.array([-1.0, 0, 0]))
    return FakeTable(camera=Camera(1152.0, (540.0, 720.0), -153e-9, rvec, tvec)).world


@pytest.mark.parametrize("world", [FakeTable().world, _oblique_world()], ids=["overhead", "oblique"])
def test_interpolated_radius_is_the_exact_one(world):
    ref = ModelRef(world)
    radius = ExpectedBallRadius(ref)
    rng = np.random.default_rng(0)
    xy = rng.uniform([0.0, 0.0], [world.ratios.d_l, 1.0], size=(200, 2))
    uv = world.ball_px(xy)
    exact = np.array([ball_radius_px(world, p) for p in uv])
    fast = np.array([radius(p) for p in uv])
    assert exact.max() > (1.5 if world.camera.lam else 1.0) * exact.min()
    np.testing.assert_allclose(fast, exact, rtol=1e-3)


def test_a_swapped_model_is_used_at_once():
    world = _oblique_world()
    ref = ModelRef(world)
    radius = ExpectedBallRadius(ref)
    uv = world.ball_px(np.array([[0.8, 0.5]]))[0]
    before = radius(uv)
    moved = ref.swap(type(world)(bumped(world.camera, 4.0), world.ratios, world.ball_radius_dw, world.layout))
    assert radius(uv) == pytest.approx(ball_radius_px(moved, uv), rel=1e-3)
    assert abs(radius(uv) - before) > 1e-3 * before
