"""The runtime on fakes of the seam: no MuJoCo, no renderer, no hardware (issue 10, point 6).

``tests/fakes.py`` paints a flat table (field, the controlled team's foosmen, a white ball)
through a known camera; its rods reach their targets at a finite speed on a manual clock.
:func:`~foosworld.runtime.session.start_play` finds the ball by shape in that frame and
builds the real play loop and world-model updater (the deferred one: deterministic), so
these tests exercise the runtime as it runs on a table, step by step: a camera bump, a
lost ball, a stalled encoder, a frame that cannot be read.

Truth is the fake table's state. One pixel at this camera is 1 / 190 d_w ≈ 3.6 mm: a
foosman counts as aligned with the ball within ``ALIGNED_DW`` (2 px), well inside the
README's 1 cm.
"""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fakes import FakeFrames, FakeRods, FakeTable, ManualClock, bumped, calibrated
from foosworld.runtime.play import PlayLoop
from foosworld.runtime.session import start_play
from foosworld.topology import reach_offsets
from foosworld.vision.ball.tracker import BallState

ALIGNED_DW = 0.011  # 2 px here, 7 mm on a 68 cm table


class Session:
    """A fake table, its camera, rods and clock, and the play loop started on them."""

    def __init__(self, table: FakeTable | None = None) -> None:
        self.clock = ManualClock()
        self.table = table or FakeTable()
        self.frames = FakeFrames(self.table, self.clock)
        self.rods = FakeRods(self.table, self.clock)
        self.loop: PlayLoop
        self.loop, self.ident = start_play(self.frames, self.rods, self.clock, calibrated(self.table))

    def run(self, seconds: float, each=None) -> list:  # type: ignore[no-untyped-def]
        """Tick for ``seconds`` of clock time; every tick must use the model current at its start."""
        ticks = []
        t_end = self.clock.now() + seconds
        while self.clock.now() < t_end - 1e-9:
            if each is not None:
                each(self)
            version = self.loop.model.current.version
            tk = self.loop.tick()
            assert tk.model_version == version  # one model for the whole iteration
            ticks.append(tk)
        return ticks

    def misalignment_dw(self, role: str) -> float:
        """|Y of the rod's foosman nearest the ball − Y of the ball| (d_w), from the table's truth."""
        assert self.table.ball_xy_dw is not None
        return float(np.min(np.abs(self.table.man_y_dw(role) - self.table.ball_xy_dw[1])))


def test_the_runtime_runs_without_the_simulator():
    """Play on the fakes in a fresh interpreter: neither MuJoCo nor foosworld.sim is ever loaded."""
    tests = Path(__file__).resolve().parents[1]
    code = f"""
import sys
sys.path.insert(0, {str(tests)!r})
from fakes import FakeFrames, FakeRods, FakeTable, ManualClock, calibrated
from foosworld.runtime.session import start_play
clock = ManualClock(); table = FakeTable()
loop, _ = start_play(FakeFrames(table, clock), FakeRods(table, clock), clock, calibrated(table))
ticks = loop.run(0.6)
assert loop.updater.history, "the world model was never checked"
assert any(tk.commands for tk in ticks), "no rod was commanded"
bad = sorted(m for m in sys.modules if m == "mujoco" or m.startswith(("mujoco.", "foosworld.sim")))
print(len(ticks), bad)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["60", "[]"], out.stdout


def test_still_ball_is_found_and_played_deterministically():
    a, b = Session(), Session()
    ticks_a, ticks_b = a.run(1.0), b.run(1.0)
    assert len(ticks_a) == 100  # 100 Hz on the clock
    assert a.rods.commands == b.rods.commands  # the same frames → the same commands, to the bit
    assert [tk.ball.uv_px.tolist() for tk in ticks_a] == [tk.ball.uv_px.tolist() for tk in ticks_b]
    assert np.hypot(*(a.ident.uv_px - a.table.world.ball_px(np.array(a.table.ball_xy_dw))[0])) < 1.0
    xy = ticks_a[-1].ball_xy_dw
    assert xy is not None and np.hypot(*(xy - np.array(a.table.ball_xy_dw))) < 0.005  # ~1 px
    # the ball lies between the midfield and attack rods: both reach it, and align with it
    for role in ("midfield", "attack"):
        assert a.misalignment_dw(role) < ALIGNED_DW, role
    assert [h.message for h in a.loop.updater.history] == ["model agrees with the image"] * 2


def test_unreadable_frames_are_skipped_and_the_loop_keeps_its_rate(caplog):
    s = Session()
    s.frames.fail = lambda kind, n: kind == "grab" or n % 3 == 0  # every full frame, every 3rd ROI
    s.table.ball_xy_dw = (0.5 * s.table.ratios.d_l, 0.7)  # it rolled: the rods must follow
    with caplog.at_level(logging.WARNING):
        ticks = s.run(1.0)
    assert len(ticks) == 100
    assert s.loop.frame_errors == s.frames.failed["roi"] == 33
    assert sum(tk.ball.skipped for tk in ticks) == 33
    messages = [r.getMessage() for r in caplog.records]
    assert sum("frame skipped" in m and "unreadable" in m for m in messages) == 33
    assert any("world-model check skipped" in m for m in messages)
    assert s.loop.updater.history == []  # no full frame, no check: and no harm done
    for role in ("midfield", "attack"):
        assert s.misalignment_dw(role) < ALIGNED_DW, role


def test_a_lost_ball_holds_the_rods_hanging_and_is_found_again_where_it_is_put_down():
    s = Session()
    s.run(0.5)
    s.table.ball_xy_dw = None  # picked up
    n_occluded = s.loop.tracker.config.occluded_frames
    ticks = s.run(0.3)
    states = [tk.ball.state for tk in ticks]
    assert states[:n_occluded] == [BallState.OCCLUDED] * n_occluded
    assert set(states[n_occluded:]) == {BallState.LOST}
    lost_at = ticks[n_occluded].time_s
    assert all(tk.ball_xy_dw is None for tk in ticks[n_occluded:])
    # no ball at all: the men hang where they stand (a hidden ball is most often under a
    # rod, and hanging feet stop it), once; the slides get no command: nothing moves
    holds = [c for tk in ticks[n_occluded:] for c in tk.commands.values()]
    assert holds and all(c.action == "hold" and c.angle_rad == 0.0 for c in holds)
    assert not any(tk.commands for tk in ticks[n_occluded + 1 :])
    after = [c for c in s.rods.commands if c[0] >= lost_at]
    assert after and all(c[1] == "set_angle" and c[3] == 0.0 for c in after)
    new_xy = (0.5 * s.table.ratios.d_l, 0.75)
    s.table.ball_xy_dw = new_xy  # put down elsewhere
    ticks = s.run(1.5)
    found = [i for i, tk in enumerate(ticks) if tk.ball.state == BallState.FOUND]
    assert found and ticks[found[0]].time_s - ticks[0].time_s < 0.5  # the scan covers the field
    assert np.hypot(*(ticks[-1].ball_xy_dw - np.array(new_xy))) < 0.005
    for role in ("midfield", "attack"):
        assert s.misalignment_dw(role) < ALIGNED_DW, role


def test_nothing_beyond_an_end_wall_is_taken_for_the_ball():
    """The lost-ball scan reaches the end walls with a margin; a ball-like thing followed past
    one (a pale corner of a goal mouth) is no ball: no ball's centre lies beyond a wall."""
    s = Session()
    r = s.table.ratios
    wall_x = r.d_l + 0.5 * r.d_r
    s.run(0.3)
    ticks = []
    for x in np.linspace(s.table.ball_xy_dw[0], wall_x + 0.012, 60):  # rolled past the far wall
        s.table.ball_xy_dw = (float(x), 0.6)
        ticks += s.run(0.01)
    ticks += s.run(0.5)  # and stays there, a thing the scan can see
    # dropped, then ruled out for good: not taken up again by every scan (a distractor)
    assert 0 < s.loop.off_field <= 3
    # the filter may coast past the wall for a moment; then the player has no ball
    assert all(tk.ball_xy_dw is None for tk in ticks[-40:])


def test_a_camera_bump_is_noticed_and_the_pose_re_estimated():
    s = Session()
    s.run(0.6)
    assert s.loop.model.current.version == 0
    s.table.camera = bumped(s.table.camera, 1.5)  # knocked: ~25 px at the table's edge
    truth = s.table.world
    old = s.loop.model.current
    off_px = np.hypot(*(old.predict_foosmen_px(s.table.alphas) - s.table.men_px()).T)
    assert np.median(off_px) > 10.0  # the bump matters
    s.run(1.5)
    new = s.loop.model.current
    assert new.version >= 1 and new.camera is not old.camera
    assert any(h.message.startswith("camera moved") for h in s.loop.updater.history)
    # the re-estimated pose puts the foosmen and the ball where they image now, within a pixel
    assert np.max(np.hypot(*(new.predict_foosmen_px(s.table.alphas) - s.table.men_px()).T)) < 1.0
    ball = np.array(s.table.ball_xy_dw)
    assert np.hypot(*(new.ball_xy(truth.ball_px(ball))[0] - ball)) < 0.005
    for role in ("midfield", "attack"):
        assert s.misalignment_dw(role) < ALIGNED_DW, role


def test_a_stalled_encoder_is_not_taken_for_a_camera_bump():
    """The attack rod's encoder stops counting while the rod still moves (it slips).

    Its three foosmen are then seen away from where the model puts them for the reported α;
    the other eight agree, so the model check keeps the camera where it is.
    """
    s = Session()
    s.run(0.3)
    s.rods.stall("attack")
    stuck_alpha = s.loop.encoders.alpha("attack", s.rods.stalled["attack"])

    def roll(sess: Session) -> None:  # the ball rolls slowly towards Y = 0.7
        x, y = sess.table.ball_xy_dw
        sess.table.ball_xy_dw = (x, min(y + 0.004, 0.7))

    ticks = s.run(1.5, each=roll)
    assert all(tk.alphas["attack"] == pytest.approx(stuck_alpha) for tk in ticks)
    moved = abs(s.table.alphas["attack"] - stuck_alpha) * s.table.ratios.stroke("attack")
    assert moved > 0.1  # d_w: the rod really went elsewhere (≈ 20 px)
    assert s.loop.model.current.version == 0
    assert [h.message for h in s.loop.updater.history] == ["model agrees with the image"] * 4


def test_a_strike_that_does_not_move_the_ball_hangs_every_rod_for_a_model_check():
    """The fake ball never moves: each strike at it misses (as when the model places a ball
    wrongly after a bump). The model check compares hanging foosmen only, so the loop hangs
    every rod and checks the model once their angles have settled."""
    s = Session()
    s.table.ball_xy_dw = (5.2 * s.table.ratios.d_r, 0.45)  # still, in front of our attack
    ticks = s.run(1.0)
    strikes = [tk.time_s for tk in ticks if any(c.action == "strike" for c in tk.commands.values())]
    looks = [tk for tk in ticks if any(c.action == "look" for c in tk.commands.values())]
    assert strikes and looks and s.loop.striker.missed >= 1
    first = looks[0]
    assert first.time_s > strikes[0]
    assert set(first.commands) == set(first.alphas)  # every rod hangs, but the attack: its
    # men, turned forwards by the strike over the (never moving) ball at its feet, would
    # strike it back towards our goal if lowered there; they step aside first
    rest = [c for role, c in first.commands.items() if role != "attack"]
    assert all(c.action == "look" and c.angle_rad == 0.0 for c in rest)
    attack = first.commands["attack"]
    assert attack.action == "aside" and attack.angle_rad > 0.0
    settle = s.loop.settings.angle_settle_s
    checks = [h for h in s.loop.updater.history if h.time_s > first.time_s]
    assert checks and checks[0].time_s <= first.time_s + settle + 0.03
    assert checks[0].n_seen == 8  # every foosman hanging, none turning, all compared: all but the attack's 3


def test_the_keeper_is_not_turned_up_onto_a_ball_just_behind_it():
    """A still ball between our keeper and our goal, out of its hanging foot's reach but within
    the arc its foot sweeps turned up backwards: turned up, the keeper would strike it into our
    goal (an own goal in a session-16 match). Its men stay hanging."""
    s = Session()
    reach = s.loop.model.current.swing_reach_dw
    s.table.ball_xy_dw = (-0.6 * reach, 0.5)
    ticks = s.run(0.6)
    keeper = [tk.commands["keeper"] for tk in ticks if "keeper" in tk.commands]
    assert keeper and all(c.angle_rad == 0.0 and c.action == "spare" for c in keeper)
    turned = [c for c in s.rods.commands if c[1] == "set_angle" and c[2] == "keeper" and c[3] != 0.0]
    assert not turned
    # (behind the keeper the field ends half a rod spacing on, at the goal line: every ball
    # there is within the arc, so the keeper is never turned up over one)
    r = s.table.ratios
    assert 0.5 * r.d_r - s.loop.model.current.ball_radius_dw < reach


def test_a_rod_steps_aside_before_winding_up_through_the_ball():
    """The defence's men turned forwards (a kick that missed) over a still ball just in front of
    its axis: wound up for an aimed strike there, they would strike it back past the keeper (4 m/s
    into our goal, traced in a match). They step aside first (no man at the ball's Y) and turn
    back only there; the ball is never struck backwards."""
    from foosworld.control.response import ANGLE_KICK_RAD

    s = Session()
    world = s.loop.model.current
    r, r_b = world.ratios, world.ball_radius_dw
    d_f1, _ = reach_offsets(r, r_b)
    y_ball = 0.45
    s.table.ball_xy_dw = (r.d_r + 0.5 * d_f1, y_ball)
    s.run(0.3)  # the ball found; the rods play it
    alpha = (y_ball - r.spacing("defence")) / r.stroke("defence")  # the second man on the ball
    s.table.alphas["defence"] = alpha
    s.rods.angles["defence"] = ANGLE_KICK_RAD
    s.loop._angles["defence"] = ANGLE_KICK_RAD
    ticks = s.run(0.8)
    defence = [(tk, tk.commands["defence"]) for tk in ticks if "defence" in tk.commands]
    assert any(c.action == "aside" for _, c in defence)
    for tk, c in defence:
        if c.angle_rad < ANGLE_KICK_RAD:  # turned back: only with no man at the ball's Y
            ys = r.stroke("defence") * tk.alphas["defence"] + r.spacing("defence") * np.arange(2)
            assert np.min(np.abs(ys - y_ball)) > 2 * r_b
            break
    else:
        raise AssertionError("the defence never turned back")
