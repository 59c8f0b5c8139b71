"""A piece of a rod is not the ball: the tracker takes no whole blob centred on a rod's axis.

In the simulator a white ball's colour model takes in the steel rod's highlight where a
side wall and the first foosman leave a ball-sized piece of it; the tracker followed such
a piece for 45 s of a match (seed 1) while the real ball was in plain view.
"""

from __future__ import annotations

import cv2
import numpy as np
from ball_synthetic import ListFrameSource, SyntheticRenderer, SyntheticTable, default_camera

from foosworld.runtime.play import rod_axes_px
from foosworld.vision.ball.identify import identify_ball
from foosworld.vision.ball.measure import RodAxes
from foosworld.vision.ball.tracker import BallState, BallTracker, BallTrackerConfig
from foosworld.world import WorldModel


def test_rod_axes_near_a_polyline():
    axes = RodAxes.from_polylines([np.array([[0.0, 10.0], [100.0, 10.0], [200.0, 20.0]])])
    assert axes.near(50.0, 13.0, 3.5) and not axes.near(50.0, 14.0, 3.5)
    assert axes.near(150.0, 15.0, 0.1)  # on the second segment
    assert not axes.near(-5.0, 10.0, 3.0) and axes.near(-2.0, 10.0, 3.0)  # past the end


def test_a_whole_blob_on_a_rods_axis_is_left_for_the_real_ball():
    table = SyntheticTable(ball_color="#fafafa")
    r = SyntheticRenderer(default_camera("top", (640, 480)), table, seed=3)
    ball = np.array([1.29, 0.6])  # in plain view
    image = r.render(ball)
    world = WorldModel(r.camera, table.ratios, table.ball_radius_dw)
    # a ball-sized white piece of our midfield's rod, next to the side wall
    x_rod = 3 * table.ratios.d_r
    fake = world.camera.project(np.array([[x_rod, 0.03, 0.0]]))[0]
    radius = r.ball_radius_px(np.array([x_rod, 0.03]))
    cv2.circle(image, (round(fake[0]), round(fake[1])), round(radius), (250, 250, 250), -1)
    ident = identify_ball(r.render(ball), r.field_polygon_px(), 1.1 * r.ball_radius_px(ball))

    def follow(axes: RodAxes | None) -> np.ndarray:
        tr = BallTracker(
            ident.colour,
            radius,
            r.field_polygon_px(),
            r.camera.image_size_px,
            uv_px=fake,  # locked on the piece of rod
            timestamp_s=0.0,
            config=BallTrackerConfig(full_area_ratio=0.65),
            rod_axes=axes,
        )
        src = ListFrameSource([image], period_s=0.01)
        for _ in range(120):
            ob = tr.step(src)
            if ob.state == BallState.FOUND:
                break
        assert ob.uv_px is not None
        return ob.uv_px

    assert np.linalg.norm(follow(None) - fake) < 2.0  # without the rods: the piece is followed
    assert np.linalg.norm(follow(rod_axes_px(world)) - r.ball_px(ball)) < 1.0


def test_a_piece_of_rod_fitted_as_a_partly_seen_ball_is_left_for_the_real_ball():
    # A rod's highlight between two foosmen, a ball diameter long and narrower than the ball,
    # fits a circle of the ball's radius centred on the rod's axis (its two ends on the
    # circle): a partly seen ball, which the tracker followed (seed 1 of a match).
    table = SyntheticTable(ball_color="#fafafa")
    r = SyntheticRenderer(default_camera("top", (640, 480)), table, seed=5)
    ball = np.array([1.29, 0.6])  # in plain view
    image = r.render(ball)
    world = WorldModel(r.camera, table.ratios, table.ball_radius_dw)
    x_rod = 3 * table.ratios.d_r
    piece = world.camera.project(np.array([[x_rod, 0.3, 0.0]]))[0]
    radius = r.ball_radius_px(np.array([x_rod, 0.3]))
    along = world.camera.project(np.array([[x_rod, 0.31, 0.0]]))[0] - piece
    along = along / np.linalg.norm(along) * radius  # half the piece's length: r, along the rod
    across = np.array([-along[1], along[0]]) * 0.3  # half its width: 0.3 r
    corners = np.array(
        [piece - along - across, piece + along - across, piece + along + across, piece - along + across]
    )
    cv2.fillConvexPoly(image, np.round(corners).astype(np.int32), (250, 250, 250))
    ident = identify_ball(r.render(ball), r.field_polygon_px(), 1.1 * r.ball_radius_px(ball))

    def follow(axes: RodAxes | None) -> np.ndarray:
        tr = BallTracker(
            ident.colour,
            radius,
            r.field_polygon_px(),
            r.camera.image_size_px,
            uv_px=piece,  # locked on the piece of rod
            timestamp_s=0.0,
            config=BallTrackerConfig(full_area_ratio=0.65),
            rod_axes=axes,
        )
        src = ListFrameSource([image], period_s=0.01)
        for _ in range(120):
            ob = tr.step(src)
            if ob.state == BallState.FOUND:
                break
        assert ob.uv_px is not None
        return ob.uv_px

    assert np.linalg.norm(follow(None) - piece) < 2.0  # without the rods: the piece is followed
    assert np.linalg.norm(follow(rod_axes_px(world)) - r.ball_px(ball)) < 1.0
