import math

import numpy as np
import pytest

from foosworld.camera import Camera
from foosworld.control.strike import (
    StrikeSettings,
    contact_y,
    goal_gaps,
    goal_line_x,
    plan_strike,
    scoring_mouth_dw,
    slack_dw,
    strike_window,
    striking_rod,
)
from foosworld.topology import TopologyRatios, men_y
from foosworld.world import WorldModel

RATIOS = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
R_B = 1.5 / 64
WORLD = WorldModel(Camera(1152.0, (540.0, 720.0), 0.0), RATIOS, ball_radius_dw=R_B)
MID = dict.fromkeys(("keeper", "defence", "midfield", "attack"), 0.5)
ATTACK = next(rod for rod in WORLD.layout.controlled if rod.role == "attack")
X_BALL = 5 * RATIOS.d_r + 0.2 * RATIOS.d_r  # in our attack's strike window


def test_contact_on_the_foot_edge_gives_the_angle():
    """sin θ = e / r_b with e how far the ball's centre lies beyond the foot's edge (module doc, 2)."""
    foot = 2 / 3 * 2 * R_B
    for deg in (5.0, 20.0, -30.0):
        th = math.radians(deg)
        y_man = contact_y(0.4, th, R_B, foot)
        e = abs(0.4 - y_man) - 0.5 * foot  # ball centre beyond the edge
        assert e == pytest.approx(R_B * math.sin(abs(th)))
        assert math.copysign(1, 0.4 - y_man) == math.copysign(1, deg)  # man on the side away from the aim
    assert contact_y(0.4, 0.0, R_B, foot) == 0.4  # a straight shot: the face's middle


def test_strike_window_is_in_front_of_the_rod_within_reach():
    lo, hi = strike_window(WORLD, ATTACK)
    x = 5 * RATIOS.d_r
    assert x < lo < hi == pytest.approx(WORLD.workspaces_by_role["attack"][0].x_front)
    assert striking_rod(WORLD, (X_BALL, 0.5)).role == "attack"
    assert striking_rod(WORLD, (x - 0.01, 0.5)) is None  # behind the axis
    assert striking_rod(WORLD, (x + 0.5 * RATIOS.d_r, 0.5)) is None  # out of reach


def test_a_man_on_the_line_closes_it_and_one_beside_it_does_not():
    mouth = scoring_mouth_dw(WORLD)
    cfg = StrikeSettings()
    # nobody in front: the whole mouth is open, the slack is the distance to the nearer post
    assert goal_gaps(WORLD, (X_BALL, 0.5), {}) == [mouth]
    assert slack_dw(WORLD, (X_BALL, 0.5), 0.5, {}, cfg) == pytest.approx(0.5 - mouth[0])
    # the keeper standing on the straight line: negative slack, and a gap on either side
    on_line = {"keeper": [0.5]}
    assert slack_dw(WORLD, (X_BALL, 0.5), 0.5, on_line, cfg) < 0
    gaps = goal_gaps(WORLD, (X_BALL, 0.5), on_line)
    assert len(gaps) == 2 and all(not (a < 0.5 < b) for a, b in gaps)
    # a man behind the ball casts no shadow
    assert goal_gaps(WORLD, (X_BALL, 0.5), {"midfield": [0.5]}) == [mouth]


def test_slack_counts_how_far_a_man_can_slide_before_the_ball_passes():
    cfg = StrikeSettings()
    slow = StrikeSettings(shot_speed_m_s=1.0)
    men = {"keeper": [0.42]}
    # the slower the ball, the further the keeper gets: less slack on the same line
    assert slack_dw(WORLD, (X_BALL, 0.5), 0.55, men, slow) < slack_dw(WORLD, (X_BALL, 0.5), 0.55, men, cfg)


def test_the_plan_aims_away_from_the_men_and_puts_a_foot_at_the_contact():
    # defence on the ball's line, keeper covering the low half: the high side is open
    ball = (X_BALL, 0.45)
    men = {"defence": [0.45, 0.45 + RATIOS.delta_d], "keeper": [0.43]}
    plan = plan_strike(WORLD, ball, MID, men)
    assert plan is not None and plan.role == "attack"
    assert plan.target_y_dw > 0.5 and plan.angle_rad > 0 and plan.slack_dw > 0
    # the rod's α puts the chosen man at the contact Y (METHOD §3: Y = α s + j δ)
    ys = men_y(plan.alpha, RATIOS.stroke("attack"), RATIOS.spacing("attack"), 3)
    assert ys[plan.man] == pytest.approx(plan.y_man_dw)
    expect = math.atan2(plan.target_y_dw - ball[1], goal_line_x(WORLD) - ball[0])
    assert plan.angle_rad == pytest.approx(expect)
    # mirrored men, mirrored aim
    mirror = {k: [1 - y for y in v] for k, v in men.items()}
    plan_m = plan_strike(WORLD, (X_BALL, 0.55), MID, mirror)
    assert plan_m.target_y_dw == pytest.approx(1 - plan.target_y_dw, abs=1e-9)


def test_no_view_of_the_opponent_aims_at_the_middle_and_no_window_no_plan():
    plan = plan_strike(WORLD, (X_BALL, 0.4), MID, None)
    assert plan.target_y_dw == 0.5 and plan.slack_dw == 0.0
    assert plan_strike(WORLD, (5.6 * RATIOS.d_r, 0.4), MID, {}) is None


def test_too_steep_a_shot_is_not_planned():
    # from the wall the goal's near post is beyond max_angle_rad: no target can be struck
    tight = StrikeSettings(max_angle_rad=0.1)
    assert plan_strike(WORLD, (X_BALL, 0.05), MID, {}, tight) is None
    assert plan_strike(WORLD, (X_BALL, 0.05), MID, {}) is not None
    rng = np.random.default_rng(0)
    for y in rng.uniform(0.1, 0.9, 20):
        p = plan_strike(WORLD, (X_BALL, float(y)), MID, {})
        assert p is None or abs(p.angle_rad) <= StrikeSettings().max_angle_rad


def test_from_behind_the_attack_a_blocked_goal_line_becomes_an_advance_past_the_nearest_rod():
    x_mid = 3 * RATIOS.d_r + 0.2 * RATIOS.d_r  # in our midfield's strike window
    mid_men = list(men_y(0.5, RATIOS.stroke("midfield"), RATIOS.spacing("midfield"), 5))
    # a wall of men in front of the goal: no line to it is clear
    men = {"midfield": mid_men, "defence": [0.4, 0.75], "keeper": [0.5]}
    plan = plan_strike(WORLD, (x_mid, 0.45), MID, men)
    assert plan is not None and plan.aim == "advance" and plan.slack_dw > 0
    # its line passes between two of the opponent's midfielders at their rod
    x_m = 4 * RATIOS.d_r
    y_at = 0.45 + math.tan(plan.angle_rad) * (x_m - x_mid)
    assert min(abs(y_at - y) for y in mid_men) > 2 * R_B
    # with the goal open the goal is shot at, and our attack always shoots at the goal
    assert plan_strike(WORLD, (x_mid, 0.45), MID, {}).aim == "goal"
    assert plan_strike(WORLD, (X_BALL, 0.45), MID, men).aim == "goal"
