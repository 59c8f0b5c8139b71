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
from foosworld.vision.colour import ColourModel
from foosworld.world import WorldModel

BALL_DW = np.array([1.29, 0.6])  # the real ball, in plain view


def test_rod_axes_near_a_polyline():
    axes = RodAxes.from_polylines([np.array([[0.0, 10.0], [100.0, 10.0], [200.0, 20.0]])])
    assert axes.near(50.0, 13.0, 3.5) and not axes.near(50.0, 14.0, 3.5)
    assert axes.near(150.0, 15.0, 0.1)  # on the second segment
    assert not axes.near(-5.0, 10.0, 3.0) and axes.near(-2.0, 10.0, 3.0)  # past the end


def _followed(
    r: SyntheticRenderer,
    colour: ColourModel,
    radius_px: float,
    image: np.ndarray,
    start_px: np.ndarray,
    axes: RodAxes | None,
) -> np.ndarray:
    """Where a tracker locked on ``start_px`` in a still ``image`` ends (found again, or after 1.2 s)."""
    tr = BallTracker(
        colour,
        radius_px,
        r.field_polygon_px(),
        r.camera.image_size_px,
        uv_px=start_px,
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


def _midfield_rod_scene(
    seed: int, y_dw: float
) -> tuple[SyntheticRenderer, WorldModel, np.ndarray, np.ndarray, float]:
    """A ball in plain view, and the point of our midfield's rod axis at ``y_dw`` in the image.

    Returns the renderer, its world model, the frame (to paint a piece of rod on), that
    point of the axis (2,) px and the ball's radius there, px.
    """
    table = SyntheticTable(ball_color="#fafafa")
    r = SyntheticRenderer(default_camera("top", (640, 480)), table, seed=seed)
    world = WorldModel(r.camera, table.ratios, table.ball_radius_dw)
    x_rod = 3 * table.ratios.d_r
    at = world.camera.project(np.array([[x_rod, y_dw, 0.0]]))[0]
    return r, world, r.render(BALL_DW), at, r.ball_radius_px(np.array([x_rod, y_dw]))


def _followed_without_and_with_the_rods(
    r: SyntheticRenderer, world: WorldModel, image: np.ndarray, start_px: np.ndarray, radius_px: float
) -> None:
    """A tracker locked on ``start_px`` (a piece of rod) stays on it without the rods' axes and
    finds the real ball with them."""
    ident = identify_ball(r.render(BALL_DW), r.field_polygon_px(), 1.1 * r.ball_radius_px(BALL_DW))
    stays = _followed(r, ident.colour, radius_px, image, start_px, None)
    assert np.linalg.norm(stays - start_px) < 2.0
    found = _followed(r, ident.colour, radius_px, image, start_px, rod_axes_px(world))
    assert np.linalg.norm(found - r.ball_px(BALL_DW)) < 1.0


def test_a_whole_blob_on_a_rods_axis_is_left_for_the_real_ball():
    r, world, image, fake, radius = _midfield_rod_scene(3, 0.03)
    # a ball-sized white piece of our midfield's rod, next to the side wall
    cv2.circle(image, (round(fake[0]), round(fake[1])), round(radius), (250, 250, 250), -1)
    _followed_without_and_with_the_rods(r, world, image, fake, radius)


def test_a_piece_of_rod_fitted_as_a_partly_seen_ball_is_left_for_the_real_ball():
    # A rod's highlight between two foosmen, a ball diameter long and narrower than the ball,
    # fits a circle of the ball's radius centred on the rod's axis (its two ends on the
    # circle): a partly seen ball, which the tracker followed (seed 1 of a match).
    r, world, image, piece, radius = _midfield_rod_scene(5, 0.3)
    x_rod = 3 * world.ratios.d_r
    along = world.camera.project(np.array([[x_rod, 0.31, 0.0]]))[0] - piece
    along = along / np.linalg.norm(along) * radius  # half the piece's length: r, along the rod
    across = np.array([-along[1], along[0]]) * 0.3  # half its width: 0.3 r
    corners = np.array(
        [piece - along - across, piece + along - across, piece + along + across, piece - along + across]
    )
    cv2.fillConvexPoly(image, np.round(corners).astype(np.int32), (250, 250, 250))
    _followed_without_and_with_the_rods(r, world, image, piece, radius)
