import numpy as np
import pytest

from foosworld.camera import Camera
from foosworld.control.response import (
    ANGLE_KICK_RAD,
    ANGLE_UP_RAD,
    BALL_CENTRE_SLACK,
    clear_of_ball_alpha,
    first_push_x,
    fold_into_width,
    intercept_y,
    respond,
    turn_strikes_ball_back,
)
from foosworld.topology import TopologyRatios, men_y, reach_offsets, swing_reach
from foosworld.world import WorldModel

RATIOS = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
WORLD = WorldModel(Camera(1152.0, (540.0, 720.0), 0.0), RATIOS, ball_radius_dw=1.5 / 64)
MID = dict.fromkeys(("keeper", "defence", "midfield", "attack"), 0.5)


@pytest.mark.parametrize("y", [0.05, 0.3, 0.5, 0.71, 0.95])
def test_without_cover_each_rod_aligns_a_foosman_with_the_ball(y):
    cmds = respond(WORLD, np.array([0.9, y]), MID, cover=False)
    for role, cmd in cmds.items():
        ys = men_y(
            cmd.alpha,
            RATIOS.stroke(role),
            RATIOS.spacing(role),
            5 if role == "midfield" else {"keeper": 1, "defence": 2, "attack": 3}[role],
        )
        if cmd.man is not None:
            assert ys[cmd.man] == pytest.approx(y, abs=1e-9)
        else:  # keeper beyond its stoppers: as close as the stroke allows
            assert role == "keeper" and cmd.alpha in (0.0, 1.0)


def test_nearest_qualifying_foosman_is_chosen():
    # at Y = 0.40 both midfielder 1 (α≈0.83) and 2 (α≈0.09) qualify; from α=0 the second is nearer
    near_left = respond(WORLD, np.array([2.0, 0.40]), {**MID, "midfield": 0.0}, cover=False)["midfield"]
    near_right = respond(WORLD, np.array([2.0, 0.40]), {**MID, "midfield": 1.0}, cover=False)["midfield"]
    assert near_left.man == 2 and near_right.man == 1


def test_actions_by_ball_x():
    x_mid = 3 * RATIOS.d_r
    assert respond(WORLD, np.array([x_mid - 0.1, 0.5]), MID)["midfield"].action == "up"
    assert respond(WORLD, np.array([x_mid + 0.01, 0.5]), MID)["midfield"].action == "kick"
    assert respond(WORLD, np.array([x_mid + 0.3, 0.5]), MID)["midfield"].action == "block"


def test_a_turn_that_would_strike_the_ball_towards_our_goal_is_told():
    # The keeper (rod 0, its one man at the ball's Y): a foot turned up backwards over a ball
    # just behind it, or lowered from a kick over a ball just in front, strikes it towards
    # our goal; beyond the arc the foot sweeps (swing_reach), or turning forwards, it does not.
    d_h, r_b = RATIOS.d_h, WORLD.ball_radius_dw
    reach = WORLD.swing_reach_dw
    assert reach == swing_reach(RATIOS, r_b)
    assert np.hypot(reach, d_h - r_b) == pytest.approx(d_h + r_b)  # the tip just meets the ball there
    _, d_f2 = reach_offsets(RATIOS, r_b)
    assert d_f2 < reach  # beyond the hanging foot's reach, within the swing: where it went wrong
    a = 0.5
    y = float(men_y(a, RATIOS.stroke("keeper"), RATIOS.spacing("keeper"), 1)[0])
    turn = lambda frm, to, x, yy=y: turn_strikes_ball_back(WORLD, "keeper", frm, to, a, np.array([x, yy]))  # noqa: E731
    behind, front = -0.7 * reach, 0.7 * reach
    assert turn(0.0, ANGLE_UP_RAD, behind)  # turned up backwards onto it
    assert turn(ANGLE_KICK_RAD, 0.0, front)  # lowered from a kick onto it
    assert not turn(0.0, ANGLE_UP_RAD, -1.1 * reach)  # out of the arc
    assert not turn(0.0, ANGLE_KICK_RAD, front)  # a kick: forwards
    assert not turn(ANGLE_UP_RAD, 0.0, behind)  # lowered from behind: the foot pushes it forwards
    assert turn(ANGLE_UP_RAD, 0.0, -0.97 * reach)  # ... but its tip, meeting it near the arc's edge, back
    # seen a little further back than it is (half hidden behind the goal's edge): told all the same
    assert turn(0.0, ANGLE_UP_RAD, -(reach + 0.5 * BALL_CENTRE_SLACK * r_b))
    assert not turn(0.0, ANGLE_UP_RAD, behind, y + 3 * r_b)  # no man at its Y
    assert not turn_strikes_ball_back(WORLD, "keeper", 0.0, ANGLE_UP_RAD, a, None)
    # a rod with one of ours behind it is asked too: its back-strike passes the keeper faster
    # than the keeper moves; stepped aside (clear_of_ball_alpha), its men turn beside the ball
    y_def = float(men_y(a, RATIOS.stroke("defence"), RATIOS.spacing("defence"), 2)[0])
    ball = np.array([RATIOS.d_r + behind, y_def])
    assert turn_strikes_ball_back(WORLD, "defence", 0.0, ANGLE_UP_RAD, a, ball)
    aside = clear_of_ball_alpha(WORLD, "defence", a, y_def)
    assert 0.0 <= aside <= 1.0 and aside != a
    assert not turn_strikes_ball_back(WORLD, "defence", 0.0, ANGLE_UP_RAD, aside, ball)
    ys = men_y(aside, RATIOS.stroke("defence"), RATIOS.spacing("defence"), 2)
    assert abs(aside - a) * RATIOS.stroke("defence") < 3 * r_b  # the nearest such place, not a wall
    assert np.min(np.abs(ys - y_def)) > 2 * r_b


def test_the_first_push_of_a_turning_foot():
    """Where a foot turning about its rod first meets a ball, and which way it pushes it (eq. 25)."""
    d_h, r_b = RATIOS.d_h, WORLD.ball_radius_dw
    reach = swing_reach(RATIOS, r_b)
    # lowered forwards from up behind: the side of the leg meets a ball close behind the axis
    # and pushes it forwards; the tip meets one near the edge of the arc on top, pushing it back
    assert first_push_x(-0.5 * reach, ANGLE_UP_RAD, 0.0, d_h, r_b) > 0.5
    assert first_push_x(-0.97 * reach, ANGLE_UP_RAD, 0.0, d_h, r_b) < 0.0
    # turned up backwards over a ball behind, or lowered from a kick over a ball under the axis: back
    assert first_push_x(-0.5 * reach, 0.0, ANGLE_UP_RAD, d_h, r_b) < -0.5
    assert first_push_x(0.0, ANGLE_KICK_RAD, 0.0, d_h, r_b) < -0.9
    # a kick forwards over a ball in front: forwards; beyond the arc, or not turning: no contact
    assert first_push_x(0.5 * reach, 0.0, ANGLE_KICK_RAD, d_h, r_b) > 0.5
    assert first_push_x(1.01 * reach, 0.0, ANGLE_UP_RAD, d_h, r_b) is None
    assert first_push_x(-1.01 * reach, ANGLE_UP_RAD, 0.0, d_h, r_b) is None
    assert first_push_x(-0.5 * reach, 0.0, 0.0, d_h, r_b) is None
    # a turn that stops short of the ball: the foot turned up only a little, the ball far behind
    assert first_push_x(-0.9 * reach, 0.0, -0.2, d_h, r_b) is None


def test_intercept_reflects_off_walls():
    assert fold_into_width(1.2) == pytest.approx(0.8)
    assert fold_into_width(-0.3) == pytest.approx(0.3)
    # ball at X=1, Y=0.5 moving to -X at 2 d_w/s and +Y at 1 d_w/s reaches X=0 after 0.5 s at Y=1.0
    assert intercept_y(np.array([1.0, 0.5]), np.array([-2.0, 1.0]), 0.0, 1.0) == pytest.approx(1.0)
    assert intercept_y(np.array([1.0, 0.5]), np.array([-2.0, 1.4]), 0.0, 1.0) == pytest.approx(0.8)
    assert intercept_y(np.array([1.0, 0.5]), np.array([+2.0, 1.4]), 0.0, 1.0) == pytest.approx(0.5)


def test_world_model_ball_round_trip():
    from foosworld.camera import look_at

    rvec, tvec = look_at(np.array([0.82, -0.4, -1.5]), np.array([0.82, 0.5, 0.1]), np.array([-1.0, 0, 0]))
    world = WorldModel(Camera(1152.0, (540.0, 720.0), -153e-9, rvec, tvec), RATIOS, 1.5 / 64)
    xy = np.array([[0.3, 0.2], [1.2, 0.9]])
    np.testing.assert_allclose(world.ball_xy(world.ball_px(xy)), xy, atol=1e-9)
    assert world.predict_foosmen_px(MID).shape == (11, 2)


def _shadows(cmds, ball):
    from foosworld.control.cover import shadow_on_goal

    out = {}
    for role in ("keeper", "defence"):
        n = {"keeper": 1, "defence": 2}[role]
        ys = men_y(cmds[role].alpha, RATIOS.stroke(role), RATIOS.spacing(role), n)
        x = {"keeper": 0.0, "defence": RATIOS.d_r}[role]
        out[role] = [
            shadow_on_goal(ball, x, float(y), -0.5 * RATIOS.d_r, 2 * WORLD.ball_radius_dw) for y in ys
        ]
    return out


@pytest.mark.parametrize("y", [0.3, 0.5, 0.62])
def test_keeper_and_defence_cover_different_parts_of_the_goal(y):
    """A ball held at the opponent's attack: the defence stands on its line, the keeper beside it."""
    from foosworld.control.cover import open_gaps
    from foosworld.control.response import goal_mouth_dw

    ball = np.array([1.75 * RATIOS.d_r, y])
    goal = goal_mouth_dw(WORLD)
    cmds = respond(WORLD, ball, MID, cover_held=False)  # METHOD §6's line-up, then cover
    sh = _shadows(cmds, ball)
    naive = _shadows(respond(WORLD, ball, MID, cover=False), ball)

    def covered(shadows):
        return (goal[1] - goal[0]) - sum(b - a for a, b in open_gaps(goal, shadows))

    both = covered(sh["keeper"] + sh["defence"])
    assert both > covered(naive["keeper"] + naive["defence"]) + 0.02  # more of the mouth hidden
    assert both > covered(sh["defence"]) + 0.02  # the keeper adds to the defence's shadow
    assert both / (goal[1] - goal[0]) > 0.6


def test_a_shot_is_met_where_it_crosses_each_rod():
    ball, v = np.array([1.75 * RATIOS.d_r, 0.3]), np.array([-5.0, 1.0])
    cmds = respond(WORLD, ball, MID, v, horizon_s=1.0)
    for role, n, x in (("keeper", 1, 0.0), ("defence", 2, RATIOS.d_r)):
        y = intercept_y(ball, v, x, 1.0)
        ys = men_y(cmds[role].alpha, RATIOS.stroke(role), RATIOS.spacing(role), n)
        assert np.min(np.abs(ys - y)) < 1e-9


def test_guard_blocks_a_shot_and_a_ball_behind_the_axis_instead_of_kicking():
    """A kick swings the feet up: against a shot, or a ball already past the axis, they must hang."""
    x_def = RATIOS.d_r
    ws = WORLD.workspaces_by_role["defence"][0]
    in_reach = np.array([0.5 * (x_def + ws.x_front), 0.3])  # in front of the axis, within reach
    shot = np.array([-3.0, 0.0])  # d_w/s, at our goal
    assert respond(WORLD, in_reach, MID)["defence"].action == "kick"  # a still ball is played
    assert respond(WORLD, in_reach, MID, shot)["defence"].action == "block"
    assert respond(WORLD, in_reach, MID, shot, guard=False)["defence"].action == "kick"  # METHOD §6
    behind = np.array([0.5 * (x_def + ws.x_back), 0.3])  # past the axis, still within reach
    assert respond(WORLD, behind, MID)["defence"].action == "block"
    assert respond(WORLD, behind, MID, guard=False)["defence"].action == "kick"


def test_who_holds_the_ball():
    from foosworld.control.response import held_by_opponent

    d_r = RATIOS.d_r
    assert held_by_opponent(WORLD, 1.75 * d_r)  # at the feet of the opponent's attack (rod 2)
    assert held_by_opponent(WORLD, 2.1 * d_r)  # just behind its axis, still within its reach
    assert held_by_opponent(WORLD, 3.75 * d_r)  # at its midfield's feet (rod 4)
    assert not held_by_opponent(WORLD, 1.3 * d_r)  # nearer our defence (rod 1)
    assert not held_by_opponent(WORLD, -0.1)  # behind our keeper: no rod of ours in front of it
    # METHOD §8's still balls (Table VI), half a rod spacing (the midfield's 0.65) in front of
    # our rods, are nearer the opponent's rods than ours but out of its men's reach: ours to play
    for x_dw in (0.5 * d_r, 1.5 * d_r, 3.65 * d_r, 5.5 * d_r):
        assert not held_by_opponent(WORLD, x_dw)


@pytest.mark.parametrize("y", [0.2, 0.35, 0.5, 0.75, 0.9])
def test_a_held_ball_is_covered_by_every_rod_in_front_of_it(y):
    """At the opponent's attack the defence need not stand on the ball's line: with the keeper
    it hides (nearly) the whole mouth, where the line-up leaves much of it open off-centre."""
    from foosworld.control.cover import covered
    from foosworld.control.response import goal_mouth_dw

    ball = np.array([1.75 * RATIOS.d_r, y])
    goal = goal_mouth_dw(WORLD)

    def hidden(cmds):
        sh = _shadows(cmds, ball)
        return covered(goal, sh["keeper"] + sh["defence"]) / (goal[1] - goal[0])

    held = hidden(respond(WORLD, ball, MID))
    lined_up = hidden(respond(WORLD, ball, MID, cover_held=False))
    assert held > 0.99 and held >= lined_up
    if abs(y - 0.5) > 0.2:
        assert lined_up < 0.8  # off-centre the line-up wastes the defence's shadow outside the goal


def test_cover_flush_with_a_post_leaves_one_open_part():
    from foosworld.control.cover import cover_y, open_gaps, shadow_on_goal

    ball, goal, hw = np.array([0.4, 0.5]), (0.34, 0.66), 0.047
    for end, open_end in (("low", 1), ("high", 0)):
        y = cover_y(ball, RATIOS.d_r, -0.1, goal, hw, [], end)
        gaps = open_gaps(goal, [shadow_on_goal(ball, RATIOS.d_r, y, -0.1, hw)])
        assert len(gaps) == 1 and gaps[0][open_end] == pytest.approx(goal[open_end])
    y = cover_y(ball, RATIOS.d_r, -0.1, goal, hw, [])  # the middle: two open parts
    assert len(open_gaps(goal, [shadow_on_goal(ball, RATIOS.d_r, y, -0.1, hw)])) == 2
