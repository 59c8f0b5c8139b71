"""The lost-ball scan covers the field from end wall to end wall, behind the keepers too.

The topology plane's corners span the rods only (X = 0 to d_l); a ball resting between a
keeper and its end wall (11 % of a match's ticks on seed 1, nearly all of them without a
ball estimate) lay outside every scan tile and was never found again.
"""

from __future__ import annotations

import numpy as np
import pytest
from ball_synthetic import ListFrameSource, SyntheticRenderer, SyntheticTable, default_camera

from foosworld.runtime.play import ball_field_px
from foosworld.vision.ball.identify import BallIdentification, identify_ball
from foosworld.vision.ball.tracker import BallState, BallTracker, BallTrackerConfig
from foosworld.world import WorldModel

FIRST = np.array([0.8, 0.6])
"""Where the ball is first identified, before each test puts it elsewhere."""


def _identified(r: SyntheticRenderer) -> BallIdentification:
    return identify_ball(r.render(FIRST), r.field_polygon_px(), 1.1 * r.ball_radius_px(FIRST))


def _white_ball_table(seed: int) -> tuple[SyntheticTable, SyntheticRenderer, WorldModel, BallIdentification]:
    """A white ball's table seen from the top, its world model, and the ball identified at :data:`FIRST`."""
    table = SyntheticTable(ball_color="#fafafa")
    r = SyntheticRenderer(default_camera("top", (1280, 960)), table, seed=seed)
    return table, r, WorldModel(r.camera, table.ratios, table.ball_radius_dw), _identified(r)


def _found_within(field_px: np.ndarray, r: SyntheticRenderer, ball: np.ndarray, frames: int) -> bool:
    ident = _identified(r)
    tr = BallTracker(
        ident.colour,
        r.ball_radius_px(ball),
        field_px,
        r.camera.image_size_px,
        config=BallTrackerConfig(full_area_ratio=0.65),
    )  # no position: lost, scanning
    src = ListFrameSource([r.render(ball)], period_s=0.01)
    for _ in range(frames):
        ob = tr.step(src)
        if ob.state == BallState.FOUND:
            return bool(np.linalg.norm(ob.uv_px - r.ball_px(ball)) < 0.5 * r.ball_radius_px(ball))
    return False


def test_a_ball_behind_the_keeper_is_found_by_the_scan():
    table = SyntheticTable(ball_color="#fafafa")
    r = SyntheticRenderer(default_camera("top", (1280, 960)), table, seed=4)
    world = WorldModel(r.camera, table.ratios, table.ball_radius_dw)
    ball = np.array([-0.07, 0.45])  # between our keeper (X = 0) and the end wall (-d_r / 2)
    rods_only = world.field_corners_px(margin_dw=0.02)
    assert not _found_within(rods_only, r, ball, 200)
    assert _found_within(ball_field_px(world), r, ball, 200)


def test_a_served_ball_is_looked_for_where_it_was_put_down():
    # after a goal the ball is served from the centre spot; a scan starting from the goal
    # it went into (the last position) took up to 2 s to reach it in a match (scan tiles
    # of 12 ball radii, as here: a big camera image holds many)
    from foosworld.vision.ball.tracker import BallTrackerConfig

    table, r, world, ident = _white_ball_table(seed=6)
    served = np.array([0.5 * table.ratios.d_l + 0.04, 0.52])
    src = ListFrameSource([r.render(served)], period_s=0.01)

    def frames_to_find(near: np.ndarray | None) -> int:
        last = world.ball_px(np.array([-0.05, 0.1]))[0]  # the ball went out by our goal
        rb = r.ball_radius_px(served)
        tr = BallTracker(
            ident.colour,
            rb,
            ball_field_px(world),
            r.camera.image_size_px,
            uv_px=last,
            config=BallTrackerConfig(scan_tile_px=int(12 * rb)),
        )
        tr.lose(near)
        for i in range(200):
            if tr.step(src).state == BallState.FOUND:
                assert np.linalg.norm(tr.uv_px - r.ball_px(served)) < 0.5 * r.ball_radius_px(served)
                return i + 1
        return 200

    spot = world.ball_px(np.array([0.5 * table.ratios.d_l, 0.5]))[0]
    assert frames_to_find(spot) <= 2
    assert frames_to_find(None) > 10


def test_a_scan_goes_on_past_what_the_player_rules_out():
    """The player rules out what no ball can be (a centre beyond a wall): a long thing of the
    ball's colour there (a wall's dark inner face for a black ball) offers a new piece at every
    look. A scan restarted beside each ruled-out piece took up the next one for ever (seed 0
    draw 0 of the randomized grid: the still ball not found at three of six places)."""
    import cv2

    from foosworld.vision.first_ball import px_per_dw

    table, r, world, ident = _white_ball_table(seed=4)
    ball = np.array([table.ratios.d_l - 0.1, 0.85])
    base = r.render(ball)
    rb = r.ball_radius_px(ball)
    # pieces near our end, one at a time, a new one (never where one was) for each ruled out
    step = 0.9 * rb / px_per_dw(world, np.array([0.3, 0.3]))  # apart by more than a distractor's reach
    gx, gy = np.meshgrid(0.05 + step * np.arange(12), 0.04 + step * np.arange(6))
    pieces = world.ball_px(np.column_stack([gx.ravel(), gy.ravel()]))
    src = ListFrameSource([base.copy()], period_s=0.01)
    colour = tuple(int(c) for c in base[tuple(np.round(r.ball_px(ball)).astype(int)[::-1])])

    def show(k: int) -> None:
        im = base.copy()
        u, v = pieces[k % len(pieces)]
        cv2.circle(im, (int(round(u)), int(round(v))), int(round(rb)), colour, -1, cv2.LINE_AA)
        src.images[0] = im

    tr = BallTracker(ident.colour, rb, ball_field_px(world), r.camera.image_size_px)
    ruled, shown = 0, 0
    show(shown)
    for _ in range(400):
        ob = tr.step(src)
        if ob.state != BallState.FOUND:
            continue
        if np.linalg.norm(ob.uv_px - r.ball_px(ball)) < 0.5 * rb:
            break
        tr.rule_out(ob.uv_px, ob.radius_px)  # as the play loop does with a centre beyond a wall
        ruled += 1
        shown += 1
        if shown == len(pieces):
            raise AssertionError(f"every one of the {len(pieces)} pieces was taken up before the ball")
        show(shown)
    else:
        raise AssertionError(f"the ball was not found in 400 frames; {ruled} pieces ruled out")
    assert ruled <= 3  # once as the scan passes the pieces, not piece after piece beside them (12)


def test_the_frame_period_is_frame_to_frame_also_while_the_ball_is_lost():
    """While the ball is lost the filter's time stands still; a period measured from it grew to
    0.1 s over the scan, and the ROI of a ball just found was 400 px wide (the largest allowed),
    wide enough to take up a line piece or a foosman's highlight a table's width away."""
    table, r, world, ident = _white_ball_table(seed=4)
    ball = np.array([table.ratios.d_l - 0.1, 0.85])
    rb = r.ball_radius_px(ball)
    # the ball seen, then gone for 0.6 s (lost: the scan runs), then down elsewhere
    frames = [r.render(FIRST)] * 10 + [r.render(None)] * 60 + [r.render(ball)] * 400
    tr = BallTracker(ident.colour, rb, ball_field_px(world), r.camera.image_size_px, uv_px=r.ball_px(FIRST))
    src = ListFrameSource(frames, period_s=0.01)
    for i in range(len(frames)):
        if tr.step(src).state == BallState.FOUND and i > 10:
            break
    assert tr.state == BallState.FOUND and np.linalg.norm(tr.uv_px - r.ball_px(ball)) < 0.5 * rb
    assert tr.period_s == pytest.approx(0.01, rel=1e-6)
    x0, y0, w, h = tr.next_roi()
    assert max(w, h) <= 2 * (tr.config.roi_radius_factor * tr.radius_px + 0.01 * tr.max_speed_px_s) + 2
