"""Normal operation (METHOD §7, part 2): ROI → ball → table coordinates → rod commands.

One :meth:`PlayLoop.tick` is one iteration of the ≥ 100 Hz loop:

1. grab the region of interest the ball tracker asks for and locate the ball (METHOD §5);
2. turn its pixel into table coordinates with the *current* world model (eq. 18–21) and
   keep a smoothed velocity in d_w/s;
3. read the encoders (α, eq. 2) and decide every controlled rod's α and angle (METHOD §6);
4. every ``update_period_s``, hand a full frame to the world-model updater, which checks
   the model and swaps in a new one when the camera moved (METHOD §7, part 3) — the loop
   never waits for it.

Time comes from the injected clock: in the simulator ``clock.sleep`` advances physics, so
a run is deterministic per seed and faster than real time; on hardware it is the wall
clock. ``processing_latency_s`` models, in simulated time, the delay between exposure and
command (0 on hardware, where the computation itself takes that time).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from foosworld.control.kalman import BallKalman
from foosworld.control.response import (
    ANGLE_BLOCK_RAD,
    RodCommand,
    clear_of_ball_alpha,
    is_last_rod,
    respond,
    turn_strikes_ball_back,
)
from foosworld.control.strike import StrikeSettings
from foosworld.interfaces import Clock, FrameError, FrameSource, Rods
from foosworld.runtime.model_ref import ModelRef
from foosworld.runtime.strike import Striker
from foosworld.runtime.tick import Tick
from foosworld.vision.ball.measure import RodAxes
from foosworld.vision.ball.tracker import BallObservation, BallState, BallTracker
from foosworld.vision.opponents import OpponentMen, OpponentView
from foosworld.world import EncoderCalibration, WorldModel

if TYPE_CHECKING:
    from foosworld.camera import Camera
    from foosworld.runtime.update import ModelUpdater

log = logging.getLogger(__name__)


def rod_axes_px(world: WorldModel, n: int = 12) -> RodAxes:
    """Every rod's axis (both teams') in the image, wall to wall: ``X = i d_r``, ``Z = 0`` (METHOD §3).

    For the ball tracker, which takes no whole blob centred on one for the ball (:class:`RodAxes`).
    """
    ys = np.linspace(-0.05, 1.05, n)
    d_r = world.ratios.d_r
    lines = []
    for rod in (*world.layout.controlled, *world.layout.opponent):
        pts = np.column_stack([np.full(n, rod.index * d_r), ys, np.zeros(n)])
        lines.append(world.camera.project(pts))
    return RodAxes.from_polylines(lines)


def ball_field_px(world: WorldModel, margin_dw: float = 0.02) -> np.ndarray:
    """Where the ball can be in the image, (4, 2) px: the field from end wall to end wall.

    The topology plane's corners (:meth:`WorldModel.field_corners_px`) span the rods only,
    X = 0 to d_l; the field goes on half a rod spacing behind each keeper, to the end walls
    (the goal lines, :func:`foosworld.control.response.goal_mouth_dw`'s ``x_goal``). A ball
    there (between our keeper and the wall: 11 % of a match's ticks on seed 1) is where the
    lost-ball scan must look too. Projected on the field plane ``Z = d_h``, ``margin_dw``
    beyond it on every side, as the ROI bounds.
    """
    r = world.ratios
    x0, x1 = -0.5 * r.d_r - margin_dw, r.d_l + 0.5 * r.d_r + margin_dw
    y0, y1, z = -margin_dw, 1.0 + margin_dw, r.d_h
    return world.camera.project(np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]))


def _moved_px(old: Camera, world: WorldModel) -> Callable[[np.ndarray], np.ndarray]:
    """Where a pixel (N, 2) of the old pose's view of the field is in the new pose's (eq. 18-21
    on the field plane ``Z = d_h``, then eq. 3-5): what lies still on the field stays on it."""
    z = world.ratios.d_h

    def moved(uv: np.ndarray) -> np.ndarray:
        return world.camera.project(np.column_stack([old.backproject_to_plane(uv, z), np.full(len(uv), z)]))

    return moved


@dataclass(frozen=True)
class PlaySettings:
    """Rates and delays of the play loop."""

    rate_hz: float = 100.0
    update_period_s: float = 0.5  # world-model check at 2 Hz
    processing_latency_s: float = 0.002  # simulated exposure→command delay (0 on hardware)
    horizon_s: float = 0.6  # how far ahead a ball's crossing of a rod is predicted
    # latency compensation: the rods act on where the ball will be when the command takes
    # effect, exposure/2 + processing + command after the exposure began (per table)
    exposure_s: float = 0.0  # the simulator's frames are instantaneous
    command_latency_s: float = 0.0  # bus and driver delay until a rod starts to move (sim: 0)
    cover: bool = True  # rods behind the one playing the ball cover the open part of the goal
    guard: bool = True  # facing a shot, or with the ball behind its axis, a rod blocks instead of kicking
    # A ball the opponent holds (within its men's reach, control.response.held_by_opponent):
    # every rod in front of it covers the goal. The rule "nearer one of its rods than ours"
    # took in METHOD §8's still balls (Table VI) too, half a rod spacing in front of ours, and
    # moved every reference pose's worst aligned position from under 1 cm to 3.8-4.9 cm;
    # those balls are out of the opponent's reach.
    cover_held: bool = True
    # with no ball at all (lost: not even coasting) every rod hangs its men where it stands:
    # a hidden ball is most often under a rod, and hanging feet stop it (raised ones let it by)
    hang_when_lost: bool = True
    angle_settle_s: float = 0.1  # a rod's angle is trusted this long after it was commanded
    # offence (issue 13, point 4): a slow ball in a strike window is struck through a gap in
    # the opponent's rods (control.strike, runtime.strike); None: METHOD §6's plain kick only
    strike: StrikeSettings | None = field(default_factory=StrikeSettings)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass
class PlayLoop:
    """The play loop over a FrameSource and Rods; never imports the simulator."""

    frames: FrameSource
    rods: Rods
    clock: Clock
    model: ModelRef
    encoders: EncoderCalibration
    tracker: BallTracker
    updater: ModelUpdater | None = None
    settings: PlaySettings = field(default_factory=PlaySettings)
    ticks: int = 0
    frame_errors: int = 0
    off_field: int = 0  # tracker observations beyond a wall, dropped (see _ball_state)
    compute_s: float = 0.0  # wall time of our own work (not the grabs, the sleeps or the full frames)
    grab_s: float = 0.0  # wall time spent waiting for ROI frames (the camera, or the simulator's renderer)
    # wall time of world-model checks run in the loop's own thread (the simulator's
    # DeferredUpdater; on hardware a ThreadedUpdater checks beside the loop): not in compute_s
    update_s: float = 0.0
    kalman: BallKalman = field(default_factory=BallKalman)
    latency_s: float = 0.0  # sum of the measured exposure→command latencies (see mean_latency_s)
    latency_n: int = 0
    opponents: OpponentView | None = None  # the opponent's men in the image (None: not seen)
    striker: Striker | None = field(default=None, init=False)
    _next_update_s: float = field(default=-np.inf, init=False)
    _angles: dict[str, float] = field(default_factory=dict, init=False)  # last commanded
    _camera: Camera | None = field(default=None, init=False)
    _angle_changed_s: dict[str, float] = field(default_factory=dict, init=False)
    _t_first_s: float | None = field(default=None, init=False)  # the clock at the first tick
    # a strike that did not move the ball (Striker.missed): every rod hangs, and the world
    # model is checked at this clock time, once the angles have settled (None: no such look)
    _look_check_s: float | None = field(default=None, init=False)
    _missed: int = field(default=0, init=False)  # Striker.missed already answered
    _ball_last_xy: np.ndarray | None = field(default=None, init=False)  # the last filtered ball (d_w)

    def __post_init__(self) -> None:
        if self.settings.strike is not None:
            self.striker = Striker(self._look if self.opponents is not None else None, self.settings.strike)

    def _look(self, world: WorldModel, roles: Sequence[str]) -> OpponentMen | None:
        """The opponent's men on ``roles``' rods, in one ROI grabbed now over their rods."""
        view = self.opponents
        if view is None or not roles:
            return None
        if view.world is not world:  # a new model: the rods moved in the image
            view = self.opponents = view.with_world(world)
        try:
            w1 = time.perf_counter()
            frame = self.frames.grab_roi(*view.roi_px(roles, self.frames.image_size_px))
            self.grab_s += time.perf_counter() - w1
        except FrameError as exc:
            log.warning("opponent not looked at: %s", exc)
            return None
        return view.measure(frame.image, frame.roi_px, roles, frame.timestamp_s)

    def _ball_state(
        self, obs: BallObservation, world: WorldModel
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Filtered ball (position, velocity) at the observation's time; coasts while it is hidden."""
        kf = self.kalman
        t_meas = obs.timestamp_s + 0.5 * self.settings.exposure_s  # the image shows the exposure's middle
        if not obs.visible or obs.uv_px is None:
            if obs.state == BallState.LOST:
                kf.reset()
        else:
            # eq. 18-21 for the one pixel (world.ball_xy, in plain floats)
            x, y = world.camera.backproject_point(float(obs.uv_px[0]), float(obs.uv_px[1]), world.ball_z_dw)
            r = world.ratios
            if -0.5 * r.d_r <= x <= r.d_l + 0.5 * r.d_r and 0.0 <= y <= 1.0:  # (False for NaN)
                kf.update(np.array([x, y]), t_meas)
            elif math.isfinite(x) and math.isfinite(y):
                # No ball's centre lies beyond a wall (the end walls are half a rod spacing behind
                # the keepers): what the tracker follows there is scenery taken for a partly seen
                # ball (a pale corner of a goal mouth). Not a measurement; the tracker looks again,
                # its scan taking only a whole ball and never that one again.
                self.off_field += 1
                self.tracker.rule_out(obs.uv_px, obs.radius_px)
        est = kf.predict(t_meas)
        return (None, None) if est is None else est

    def tick(self) -> Tick:
        """One iteration of the loop (METHOD §7, part 2). Never raises on a bad frame."""
        cfg = self.settings
        w0 = time.perf_counter()
        t0 = self.clock.now()
        if self._t_first_s is None:
            self._t_first_s = t0
        world = self.model.current  # one model for the whole iteration
        if world.camera is not self._camera:  # a new pose was swapped in: the field moved in the image
            if self._camera is not None:
                axes = rod_axes_px(world) if self.tracker.rod_axes is not None else None
                self.tracker.set_field(ball_field_px(world), axes, _moved_px(self._camera, world))
            self._camera = world.camera
        roi = self.tracker.next_roi()
        try:
            w1 = time.perf_counter()
            frame = self.frames.grab_roi(*roi)
            self.grab_s += time.perf_counter() - w1
            w0 += time.perf_counter() - w1  # the camera's time, counted apart
        except FrameError as exc:  # a camera hiccup: skip this frame, keep the rods where they are
            self.frame_errors += 1
            log.warning("frame skipped %.3f s into play: %s", t0 - self._t_first_s, exc)
            frame = None
        obs = self.tracker.update(frame)
        xy, v = self._ball_state(obs, world)
        counts = self.rods.read_encoders()
        alphas = self.encoders.alphas(counts)
        commands: dict[str, RodCommand] = {}
        if cfg.processing_latency_s > 0:
            w1 = time.perf_counter()
            self.clock.sleep(cfg.processing_latency_s)
            w0 += time.perf_counter() - w1  # simulated waiting is not our compute
        if xy is not None and v is not None:
            # latency compensation: act on the ball as it will be when the rods respond
            t_act = self.clock.now() + cfg.command_latency_s
            self.latency_s += t_act - obs.timestamp_s
            self.latency_n += 1
            ahead = self.kalman.predict(t_act) if self.kalman.alive else None
            xy_act, v_act = ahead if ahead is not None else (xy, v)
            commands = respond(
                world,
                xy_act,
                alphas,
                v_act,
                cfg.horizon_s,
                cover=cfg.cover,
                guard=cfg.guard,
                cover_held=cfg.cover_held,
            )
            if self.striker is not None and self._look_check_s is None:
                aim = self.striker.step(world, xy_act, v_act, alphas, t0)
                if aim is not None:
                    commands[aim.role] = aim
            self._ball_last_xy = xy_act
            self._look_if_missed(world, t0, alphas, commands)
            for role, cmd in list(commands.items()):
                cur = self._angles.get(role, ANGLE_BLOCK_RAD)
                a_now = alphas.get(role, 0.5)
                if turn_strikes_ball_back(world, role, cur, cmd.angle_rad, a_now, xy_act):
                    if is_last_rod(world, role):  # the keeper's men stay: stepping aside opens the goal
                        cmd = commands[role] = replace(cmd, angle_rad=cur, action="spare")
                    else:  # the men step aside first; turned there, their feet pass beside the ball
                        clear = clear_of_ball_alpha(world, role, a_now, float(xy_act[1]))
                        cmd = commands[role] = replace(cmd, alpha=clear, angle_rad=cur, action="aside")
                self.rods.move_to(role, self.encoders.counts(role, cmd.alpha))
                self._turn(role, cmd.angle_rad, t0, resend=True)
        elif (
            self.striker is not None
            and self._look_check_s is None
            and (aim := self.striker.step(world, None, None, alphas, t0))
        ):
            # a strike under way goes on while the struck ball is lost from sight
            commands[aim.role] = aim
            self.rods.set_angle(aim.role, aim.angle_rad)
            self._angles[aim.role] = aim.angle_rad
        elif cfg.hang_when_lost and obs.state == BallState.LOST and not obs.skipped:
            # the slides keep their targets; only rods whose men are not hanging are told
            for role, a in alphas.items():
                cur = self._angles.get(role, ANGLE_BLOCK_RAD)
                if cur != ANGLE_BLOCK_RAD and not turn_strikes_ball_back(
                    world, role, cur, ANGLE_BLOCK_RAD, a, self._ball_last_xy
                ):
                    commands[role] = RodCommand(role, a, ANGLE_BLOCK_RAD, None, "hold")
                    self._turn(role, ANGLE_BLOCK_RAD, t0)
        if self.updater is not None:
            # again, for a tick without the rod response's commands (the ball lost): a look
            # already applied to them above changes nothing here
            self._look_if_missed(world, t0, alphas, commands)
            now = self.clock.now()
            look_due = self._look_check_s is not None and now >= self._look_check_s
            if now >= self._next_update_s or look_due:
                self._next_update_s = now + cfg.update_period_s
                if look_due:
                    self._look_check_s = None
                try:
                    w1 = time.perf_counter()
                    full = self.frames.grab()
                    w0 += time.perf_counter() - w1  # the slow full frame belongs to the update
                    # α's at the moment of the frame: the rods may be moving
                    at_grab = self.encoders.alphas(self.rods.read_encoders())
                    turning = tuple(
                        r
                        for r, t in self._angle_changed_s.items()
                        if full.timestamp_s - t < cfg.angle_settle_s
                    )
                    w1 = time.perf_counter()
                    self.updater.submit(full.image, at_grab, full.timestamp_s, dict(self._angles), turning)
                    checked_s = time.perf_counter() - w1
                    self.update_s += checked_s
                    w0 += checked_s
                except FrameError as exc:
                    log.warning("world-model check skipped: %s", exc)
            self.updater.poll(now)
        self.ticks += 1
        self.compute_s += time.perf_counter() - w0
        elapsed = self.clock.now() - t0
        self.clock.sleep(max(0.0, cfg.period_s - elapsed))
        return Tick(t0, obs, xy, v, alphas, commands, world.version)

    def _look_if_missed(
        self, world: WorldModel, t0: float, alphas: dict[str, float], commands: dict[str, RodCommand]
    ) -> None:
        """After a strike that did not move the ball, hang every rod for a world-model check.

        The check compares hanging foosmen only, and a rod that strikes again and again at
        a ball it misses (the model places the ball wrongly: the camera was bumped, and the
        tracker took up a ball-like thing) leaves too few of them hanging for it, so the
        model is never put right. The men hang from now until the check
        (``angle_settle_s`` on); the slides keep their targets."""
        if self.striker is not None and self.striker.missed > self._missed:
            self._missed = self.striker.missed
            if self._look_check_s is None:
                # once every angle is trusted again: one tick after the settling time
                self._look_check_s = t0 + self.settings.angle_settle_s + self.settings.period_s
                self.striker.reset()
                log.info("a strike did not move the ball: every rod hangs for a world-model check")
        if self._look_check_s is None:
            return
        for role, a in alphas.items():
            cmd = commands.get(role)
            cur = self._angles.get(role, ANGLE_BLOCK_RAD)
            if turn_strikes_ball_back(world, role, cur, ANGLE_BLOCK_RAD, a, self._ball_last_xy):
                continue  # lowered, they would strike the ball towards our goal: the check does without them
            commands[role] = (
                RodCommand(role, a, ANGLE_BLOCK_RAD, None, "look")
                if cmd is None
                else replace(cmd, angle_rad=ANGLE_BLOCK_RAD, action="look")
            )
            self._turn(role, ANGLE_BLOCK_RAD, t0)

    def _turn(self, role: str, angle_rad: float, t0: float, *, resend: bool = False) -> None:
        """Tell rod ``role``'s men to turn to ``angle_rad`` (told again with ``resend``, else only
        on a change). A change's time is kept: its angle is trusted ``angle_settle_s`` later."""
        changed = self._angles.get(role, ANGLE_BLOCK_RAD) != angle_rad
        if changed or resend:
            self.rods.set_angle(role, angle_rad)
        if changed:
            self._angle_changed_s[role] = t0
        self._angles[role] = angle_rad

    @property
    def mean_latency_s(self) -> float:
        """Mean time from a frame's exposure to the moment its commands act (measured, in clock time)."""
        return self.latency_s / self.latency_n if self.latency_n else 0.0

    def run(self, duration_s: float, on_tick: Callable[[Tick], None] | None = None) -> list[Tick]:
        """Run for ``duration_s`` of clock time; returns every tick (or passes each to ``on_tick``)."""
        out: list[Tick] = []
        t_end = self.clock.now() + duration_s
        while self.clock.now() < t_end:
            tk = self.tick()
            if on_tick is not None:
                on_tick(tk)
            else:
                out.append(tk)
        return out
