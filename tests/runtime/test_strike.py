import numpy as np

from foosworld.camera import Camera
from foosworld.control.strike import StrikeSettings
from foosworld.runtime.strike import COOLDOWN_S, Striker, rods_in_front
from foosworld.topology import TopologyRatios
from foosworld.vision.opponents import OpponentMen
from foosworld.world import WorldModel

RATIOS = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
WORLD = WorldModel(Camera(1152.0, (540.0, 720.0), 0.0), RATIOS, ball_radius_dw=1.5 / 64)
BALL = np.array([5.2 * RATIOS.d_r, 0.45])
STILL = np.zeros(2)
CFG = StrikeSettings()


class Look:
    """The opponent's men as a fake camera would report them; counts the looks."""

    def __init__(self, men):
        self.men, self.calls = men, []

    def __call__(self, world, roles):
        self.calls.append(tuple(roles))
        return OpponentMen({r: tuple(self.men.get(r, ())) for r in roles}, 0.0)


def test_rods_in_front_of_the_ball():
    assert rods_in_front(WORLD, BALL[0]) == ("defence", "keeper")
    assert rods_in_front(WORLD, 3.2 * RATIOS.d_r) == ("midfield", "defence", "keeper")


def test_sequence_aim_wind_up_then_strike_then_cooldown():
    look = Look({"defence": [0.45, 0.8], "keeper": [0.43]})
    st = Striker(look, CFG)
    alphas = {"attack": 0.5}
    cmd = st.step(WORLD, BALL, STILL, alphas, 0.0)
    assert st.state == "aiming" and cmd.action == "aim" and cmd.angle_rad == CFG.wind_rad
    assert look.calls == [("defence", "keeper")]
    # not there yet: keep winding and sliding
    cmd = st.step(WORLD, BALL, STILL, alphas, 0.1)
    assert cmd.action == "aim"
    # the rod arrived and the wind-up had its time: a second look, the same plan, strike
    there = {"attack": st.plan.alpha}
    cmd = st.step(WORLD, BALL, STILL, there, 0.2)
    assert st.state == "striking" and cmd.angle_rad == CFG.follow_rad and len(look.calls) == 2
    assert cmd.alpha == st.plan.alpha and len(st.strikes) == 1
    # the strike is held, even with the struck ball out of sight
    assert st.step(WORLD, None, None, there, 0.2 + 0.5 * CFG.strike_s).action == "strike"
    # then the rod response has the rods again, and no new aim during the cooldown
    assert st.step(WORLD, BALL, STILL, there, 0.2 + CFG.strike_s + 0.01) is None
    assert st.state == "cooldown"
    assert st.step(WORLD, BALL, STILL, there, 0.2 + CFG.strike_s + COOLDOWN_S + 0.02).action == "aim"


def test_a_ball_that_rolls_away_or_speeds_up_ends_the_aim():
    st = Striker(Look({}), CFG)
    assert st.step(WORLD, BALL, STILL, {"attack": 0.5}, 0.0).action == "aim"
    fast = np.array([2 * CFG.slow_dw_s, 0.0])
    assert st.step(WORLD, BALL, fast, {"attack": 0.5}, 0.01) is None and st.state == "idle"
    assert st.step(WORLD, BALL, STILL, {"attack": 0.5}, 0.02).action == "aim"
    away = BALL + np.array([0.5 * RATIOS.d_r, 0.0])
    assert st.step(WORLD, away, STILL, {"attack": 0.5}, 0.03) is None and st.state == "idle"


def test_a_hidden_ball_keeps_the_aim_and_the_aim_ends_on_time():
    st = Striker(Look({}), CFG)
    st.step(WORLD, BALL, STILL, {"attack": 0.0}, 0.0)
    # our wound-up men hide the ball: the aim goes on where it was
    assert st.step(WORLD, None, None, {"attack": 0.0}, 0.05).action == "aim"
    # never arriving (a rod held back): struck anyway after max_aim_s
    assert st.step(WORLD, None, None, {"attack": 0.0}, CFG.max_aim_s + 0.01).action == "strike"


def test_no_strike_on_a_fast_ball_or_out_of_every_window():
    st = Striker(None, CFG)
    assert st.step(WORLD, BALL, np.array([0.0, 1.0]), {"attack": 0.5}, 0.0) is None
    assert st.step(WORLD, np.array([5.6 * RATIOS.d_r, 0.5]), STILL, {"attack": 0.5}, 0.0) is None
    # without a view of the opponent it still strikes, at the goal's middle
    assert st.step(WORLD, BALL, STILL, {"attack": 0.5}, 0.0).action == "aim"
    assert st.plan.target_y_dw == 0.5


def test_a_slow_ball_rolling_out_of_the_window_before_the_aim_is_done_is_left_to_the_rod_response():
    st = Striker(Look({}), CFG)
    rolling_out = np.array([0.9 * CFG.slow_dw_s, 0.0])  # away from the rod: out of reach in stay_s
    assert st.step(WORLD, BALL, rolling_out, {"attack": 0.5}, 0.0) is None and st.state == "idle"
    rolling_in = np.array([-0.9 * CFG.slow_dw_s, 0.0])  # towards the rod's axis: under it in stay_s
    assert st.step(WORLD, BALL, rolling_in, {"attack": 0.5}, 0.0).action == "trap"
    creeping = np.array([0.05, 0.0])
    assert st.step(WORLD, BALL, creeping, {"attack": 0.5}, 0.0).action == "aim"


def test_a_ball_rolling_in_slowly_is_trapped_on_a_mans_line_then_aimed_at():
    st = Striker(Look({}), CFG)
    rolling_in = np.array([-0.5 * CFG.trap_dw_s, 0.05])
    cmd = st.step(WORLD, BALL, rolling_in, {"attack": 0.5}, 0.0)
    assert cmd.action == "trap" and cmd.angle_rad == 0.0 and st.state == "idle"
    ys = cmd.alpha * RATIOS.stroke("attack") + np.arange(3) * RATIOS.spacing("attack")
    assert abs(ys[cmd.man] - BALL[1]) < 1e-9  # a man on the ball's line
    # stopped against his foot: now it is struck
    assert st.step(WORLD, BALL, STILL, {"attack": cmd.alpha}, 0.1).action == "aim"
    # a fast shot is not trapped here: the rod response blocks it (guard)
    assert Striker(Look({}), CFG).step(WORLD, BALL, np.array([-3 * CFG.trap_dw_s, 0.0]), {}, 0.0) is None


def test_a_strike_after_which_the_ball_is_still_where_it_was_is_counted_missed():
    def strike(after_xy):
        st = Striker(None, CFG)
        st.step(WORLD, BALL, STILL, {"attack": 0.5}, 0.0)
        cmd = st.step(WORLD, BALL, STILL, {"attack": st.plan.alpha}, 0.2)
        assert cmd.action == "strike"
        t_done = 0.2 + CFG.strike_s + COOLDOWN_S + 0.02
        st.step(WORLD, BALL, STILL, {"attack": st.plan.alpha}, 0.2 + CFG.strike_s + 0.01)  # cooldown
        st.step(WORLD, after_xy, STILL, {"attack": st.plan.alpha}, t_done)
        return st.missed

    assert strike(BALL + [0.3 * WORLD.ball_radius_dw, 0.0]) == 1  # the foot never met it
    assert strike(BALL + [3.0 * WORLD.ball_radius_dw, 0.0]) == 0  # struck: it moved
    assert strike(None) == 0  # gone from sight: no judgement
