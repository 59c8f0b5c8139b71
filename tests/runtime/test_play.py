"""The play loop on the simulator, judged by the simulator's truth (METHOD §7)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

pytest.importorskip("mujoco")

from foosworld.experiments.game import GameSettings, play_game  # noqa: E402
from foosworld.experiments.play_sim import new_session, new_sim  # noqa: E402
from foosworld.interfaces import FrameError  # noqa: E402
from foosworld.sim import scenarios  # noqa: E402


@pytest.fixture(scope="module")
def session():
    return new_session(new_sim("eutaft", pose=2, seed=0))


# Still-ball alignment on EUTAFT (every position under 1 cm, a run's mean, where the player
# puts the ball) is checked on the `--quick` report's runs: tests/experiments/test_paper.py.


def test_ball_on_the_centre_spot_is_found():
    # a kick-off: the ball covers the spot calibration measured, so the spot is no reason
    # to drop it (table A's ball is about the spot's size in the image)
    s = new_session(new_sim("a", pose=2, seed=0))
    true_px = np.asarray(s.sim.truth()["ball_px"])
    r = s.sim.profile.ratios
    assert np.hypot(*(s.sim.ball_xyz_dw()[:2] - [0.5 * r.d_l, 0.5])) < 0.5 * s.sim.profile.ball_radius_dw
    assert np.hypot(*(s.loop.tracker.uv_px - true_px)) < 2.0
    s.sim.close()


class _Flaky:
    """A camera that fails every third ROI grab."""

    def __init__(self, inner):
        self.inner, self.n = inner, 0
        self.image_size_px = inner.image_size_px

    def grab(self):
        return self.inner.grab()

    def grab_roi(self, *roi):
        self.n += 1
        if self.n % 3 == 0:
            raise FrameError("USB camera dropped a frame")
        return self.inner.grab_roi(*roi)


def test_unreadable_frames_are_skipped_with_a_warning(session, caplog):
    loop = session.loop
    sb = scenarios.static_ball_positions(session.sim)[2]
    session.sim.place_ball(sb.xy_dw)
    loop.tracker.lose()
    inner, loop.frames = loop.frames, _Flaky(loop.frames)
    try:
        with caplog.at_level(logging.WARNING):
            ticks = loop.run(1.0)
    finally:
        loop.frames = inner
    assert len(ticks) == pytest.approx(100, abs=2)  # the loop kept its rate
    assert loop.frame_errors >= 30
    assert any("dropped a frame" in r.getMessage() for r in caplog.records)
    assert scenarios.alignment_cm(session.sim, sb.role) < 1.0  # and still did its job


def test_an_exception_in_the_update_does_not_stop_play(session, caplog):
    loop = session.loop
    updater = loop.updater
    detect, calls = updater.detect, []

    def broken(image, predicted):
        calls.append(1)
        raise RuntimeError("detector crashed")

    updater.detect = broken
    errors0 = updater.errors
    try:
        with caplog.at_level(logging.ERROR):
            ticks = loop.run(1.6)
    finally:
        updater.detect = detect
    assert len(ticks) >= 150
    assert updater.errors - errors0 >= 3 and len(calls) >= 3  # retried every period
    assert any("retrying" in r.getMessage() for r in caplog.records)
    n_checks = len(updater.history)
    loop.run(1.0)  # and it works again once the detector does
    assert len(updater.history) > n_checks and updater.errors == errors0 + len(calls)


def test_camera_bump_recovers_and_no_stale_model_is_used(session):
    s = session
    sb = scenarios.static_ball_positions(s.sim)[5]
    s.sim.place_ball(sb.xy_dw)
    s.loop.tracker.lose()
    s.loop.run(0.8)
    v0 = s.loop.model.current.version
    s.sim.set_camera(scenarios.bumped(s.sim.camera, 0.02, 2.0, s.sim.d_w_m, np.random.default_rng(3)))
    t0, recovered, versions = s.sim.time_s, None, []
    while s.sim.time_s - t0 < 3.0:
        current = s.loop.model.current.version
        tk = s.loop.tick()
        versions.append(tk.model_version)
        # the iteration used the model that was current when it began, even when the
        # updater swapped a new one in during it
        assert tk.model_version == current
        if recovered is None and tk.model_version > v0 and scenarios.alignment_cm(s.sim, sb.role) < 1.0:
            recovered = s.sim.time_s - t0
    assert recovered is not None and recovered <= 0.6  # README: 0.1–0.6 s for a 2 cm, 2° bump
    assert versions == sorted(versions)  # once swapped, never an older model again
    assert versions[-1] > v0 and any(v < versions[-1] for v in versions)  # a swap happened mid-run
    assert scenarios.alignment_cm(s.sim, sb.role) < 1.0


def _blocked_by_rods_that_never_move(cfg: GameSettings) -> list[str]:
    """The same shots as ``play_game(cfg)`` at a table whose rods stay where they start."""
    from foosworld.experiments.shots import play_out
    from foosworld.sim.opponent import Opponent, level, shot_plans
    from foosworld.sim.poses import reference_pose
    from foosworld.sim.profiles import load_profile
    from foosworld.sim.table import SimTable

    profile = load_profile(cfg.table)
    sim = SimTable(profile, reference_pose(cfg.pose, profile), light=cfg.light, seed=cfg.seed)
    try:
        opp = Opponent(sim, level(cfg.opponent_level))
        out = []
        for plan in shot_plans(sim, cfg.shots, cfg.shot_speeds_m_s, np.random.default_rng(cfg.seed)):
            opp.begin_shot(plan)
            out.append(play_out(sim, opp, sim.step)[0])
        return out
    finally:
        sim.close()


def test_game_is_deterministic_and_blocks_slow_shots():
    """README: at 1–3 m/s, pose 2, the player blocks 84 % of the opponent's shots (bench_shots.py); here 4.

    Rods that never move block some of these shots too (a foosman may stand in the way), so
    the player must block more than they do, and concede at most one.
    """
    cfg = GameSettings(shots=4, shot_speeds_m_s=(1.0, 3.0), seed=2, match_s=2.0)
    a = play_game(cfg)
    b = play_game(cfg)
    keys = ("alignment_error_cm", "shot_outcomes", "bump_recovered_s", "model_swaps", "match")
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
    still = _blocked_by_rods_that_never_move(cfg)
    played = [o["outcome"] for o in a["shot_outcomes"]]
    assert "goal" in still  # the baseline concedes: these shots test the player
    assert a["blocked"] > still.count("blocked")
    assert a["shots"] - a["blocked"] <= 1, (played, still)
    # README: a 2 cm, 2° bump is re-estimated and the rod back under 1 cm in 0.1–0.6 s
    assert a["bump_recovered_s"] is not None and a["bump_recovered_s"] <= 0.6
