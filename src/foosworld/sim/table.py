"""The simulated table: MuJoCo physics and rendering behind ``FrameSource``, ``Rods``, ``Clock``.

:class:`SimTable` owns the model and data, the renderer, the seeded generator and the
simulated clock. Nothing here ever sleeps in wall time: ``clock.sleep(dt)`` advances the
physics by ``dt``.

Rod drives. Each rod has a slide joint (along table Y; its range is the stroke, so the
joint limits are the wall stops: α = slide / (s_i d_w) ∈ [0, 1]) and a hinge about the rod
axis. A trajectory generator per axis moves a reference with bounded speed and
acceleration (:data:`SLIDE_SPEED_MAX_M_S`, …) and a PD servo with acceleration
feed-forward makes the joint follow it.

Encoders (METHOD §4, eq. 2) report ``offset + scale · slide_m + noise`` in integer counts;
offset and scale are drawn from the seed and are not visible through :class:`SimRods`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import mujoco
import numpy as np

from foosworld.camera import Camera
from foosworld.interfaces import Frame
from foosworld.sim.effects import CameraEffects
from foosworld.sim.lens import LensCamera
from foosworld.sim.profiles import TableProfile, load_profile
from foosworld.sim.render import CameraRenderer, SceneRenderer, label_centroids
from foosworld.sim.scene import LightSpec, People, RodInfo, Scene, build_scene, mj_to_table, table_to_mj
from foosworld.topology import ROLES

SLIDE_SPEED_MAX_M_S = 2.0
SLIDE_ACCEL_MAX_M_S2 = 30.0
HINGE_SPEED_MAX_RAD_S = 40.0
HINGE_ACCEL_MAX_RAD_S2 = 2000.0
SERVO_BANDWIDTH_SLIDE_RAD_S = 150.0
SERVO_BANDWIDTH_HINGE_RAD_S = 150.0
ENCODER_NOISE_COUNTS = 0.3
TIMESTEP_S = 0.001


class SimFrames:
    """:class:`foosworld.interfaces.FrameSource` of a :class:`SimTable`; timestamps are sim time."""

    def __init__(self, table: SimTable) -> None:
        self._t = table
        self._index = 0

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self._t.camera.image_size_px

    def grab(self) -> Frame:
        img, roi = self._t.render()
        self._index += 1
        return Frame(img, self._t.time_s, roi, self._index)

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        img, roi = self._t.render(roi_px=(x0, y0, w, h))
        self._index += 1
        return Frame(img, self._t.time_s, roi, self._index)


class SimRods:
    """:class:`foosworld.interfaces.Rods` of a :class:`SimTable`'s controlled rods (raw counts)."""

    def __init__(self, table: SimTable) -> None:
        self._t = table

    @property
    def roles(self) -> tuple[str, ...]:
        return self._t.controlled_roles

    def read_encoders(self) -> dict[str, float]:
        return self._t._read_encoders()

    def drive(self, role: str, velocity: float) -> None:
        self._t._drive(role, velocity)

    def move_to(self, role: str, counts: float) -> None:
        self._t._move_to_counts(role, counts)

    def set_angle(self, role: str, angle_rad: float) -> None:
        self._t._set_angle_target(role, angle_rad)

    def stop(self) -> None:
        self._t._stop_controlled()


class SimClock:
    """:class:`foosworld.interfaces.Clock` in simulated time."""

    def __init__(self, table: SimTable) -> None:
        self._t = table

    def now(self) -> float:
        return self._t.time_s

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            self._t.step(dt_s)


class SimTable:
    """A simulated table, camera and rods.

    Parameters
    ----------
    profile
        A :class:`TableProfile` or the name/path :func:`load_profile` accepts.
    camera
        The camera (default: reference pose 1 of the original camera).
    light
        A name of :data:`foosworld.sim.scene.LIGHTS` (``"bright"``: even, from above;
        ``"dim"``: weak, one off-centre lamp; ...) or a :class:`LightSpec`.
    seed
        Seeds the sensor noise and the encoders' offsets and scales.
    n_markers
        Small test spheres (label ``LABEL_MARKER0 + k``), placed with :meth:`set_marker`.
    noise_sigma
        Gaussian image noise, 8-bit grey levels.
    effects
        Exposure blur, vignetting, white balance, JPEG (:mod:`foosworld.sim.effects`).
    people
        Hands and arms at the handles and reaching over the table (:class:`People`).
    """

    def __init__(
        self,
        profile: TableProfile | str = "eutaft",
        camera: Camera | None = None,
        light: str | LightSpec = "bright",
        seed: int = 0,
        n_markers: int = 0,
        noise_sigma: float = 2.0,
        effects: CameraEffects | None = None,
        people: People | None = None,
    ) -> None:
        from foosworld.sim.poses import reference_pose

        self.profile = profile if isinstance(profile, TableProfile) else load_profile(profile)
        self.rng = np.random.default_rng(seed)
        self.noise_sigma = float(noise_sigma)
        self.effects = effects or CameraEffects()
        self._render_cpu_done_s = 0.0  # CPU time of finished renders (this process; GL threads included)
        self._render_t0: float | None = None  # process time the render in progress began at
        self._render_thread_done_s = 0.0  # the same, on the rendering thread's own clock only
        self._render_thread_t0: tuple[int, float] | None = None  # (that clock, its time at the start)
        cam = camera if camera is not None else reference_pose(1, self.profile)
        self._camera = cam
        canvas = CameraRenderer._build_maps(cam).window_px
        self.scene: Scene = build_scene(
            self.profile,
            light,
            n_markers,
            offscreen_px=(max(canvas[2] + 64, 512), max(canvas[3] + 64, 512)),
            people=people,
        )
        self.model = mujoco.MjModel.from_xml_string(self.scene.xml, self.scene.assets)
        self.model.opt.timestep = TIMESTEP_S
        self.data = mujoco.MjData(self.model)
        self.d_w_m = self.profile.d_w_m
        self._label_of_geom = np.array(
            [self.scene.geom_names_labels.get(self.model.geom(g).name, 0) for g in range(self.model.ngeom)],
            dtype=np.int32,
        )
        self._renderer: SceneRenderer | None = None
        self._view: CameraRenderer | None = None
        self._noise_rng = np.random.default_rng(self.rng.integers(2**63))
        self._setup_axes()
        self._setup_encoders()
        mujoco.mj_forward(self.model, self.data)
        self.frames = SimFrames(self)
        self.rods = SimRods(self)
        self.clock = SimClock(self)

    # -- set-up ---------------------------------------------------------------------
    def _setup_axes(self) -> None:
        m = self.model
        self.rod_infos: tuple[RodInfo, ...] = self.scene.rods
        qadr, dadr, act, lo, hi, vmax, amax, mass, kp, kv = ([] for _ in range(10))
        for rod in self.rod_infos:
            body = m.body(f"rod{rod.spec.index}")
            for joint, is_slide in ((rod.slide_joint, True), (rod.hinge_joint, False)):
                j = m.joint(joint)
                qadr.append(int(j.qposadr[0]))
                dadr.append(int(j.dofadr[0]))
                act.append(int(m.actuator(joint + "_motor").id))
                inertia = float(body.mass[0] if is_slide else body.inertia[1]) + float(
                    m.dof_armature[j.dofadr[0]]
                )
                w = SERVO_BANDWIDTH_SLIDE_RAD_S if is_slide else SERVO_BANDWIDTH_HINGE_RAD_S
                mass.append(inertia)
                kp.append(inertia * w * w)
                kv.append(2.0 * inertia * w)
                if is_slide:
                    lo.append(0.0)
                    hi.append(rod.stroke_dw * self.d_w_m)
                    vmax.append(SLIDE_SPEED_MAX_M_S)
                    amax.append(SLIDE_ACCEL_MAX_M_S2)
                else:
                    lo.append(-np.inf)
                    hi.append(np.inf)
                    vmax.append(HINGE_SPEED_MAX_RAD_S)
                    amax.append(HINGE_ACCEL_MAX_RAD_S2)
        a = np.asarray
        self._qadr, self._dadr, self._act = a(qadr), a(dadr), a(act)
        self._lo, self._hi = a(lo, float), a(hi, float)
        self._vmax, self._amax = a(vmax, float), a(amax, float)
        self._mass, self._kp, self._kv = a(mass, float), a(kp, float), a(kv, float)
        n = len(qadr)
        self._p_ref = np.zeros(n)
        self._v_ref = np.zeros(n)
        self._v_cmd = np.zeros(n)
        self._p_target = np.zeros(n)
        self._pos_mode = np.ones(n, bool)
        self._axis = {}
        for k, rod in enumerate(self.rod_infos):
            self._axis[(rod.spec.team, rod.spec.role)] = (2 * k, 2 * k + 1)
        self.controlled_roles = tuple(r for r in ROLES if ("controlled", r) in self._axis)

    def _setup_encoders(self) -> None:
        self._enc_offset = {r: float(self.rng.uniform(-30000, 30000)) for r in self.controlled_roles}
        self._enc_scale = {
            r: float(self.rng.uniform(20000, 80000)) for r in self.controlled_roles
        }  # counts/m
        self._enc_rng = np.random.default_rng(self.rng.integers(2**63))

    def _axes(self, role: str, team: str = "controlled") -> tuple[int, int]:
        try:
            return self._axis[(team, role)]
        except KeyError:
            raise KeyError(f"no {team} {role} rod; roles are {self.controlled_roles}") from None

    def _rod(self, role: str, team: str = "controlled") -> RodInfo:
        return self.rod_infos[self._axes(role, team)[0] // 2]

    # -- physics ----------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def step(self, dt_s: float) -> None:
        """Advance the physics by ``dt_s`` (rounded to whole time steps, at least one)."""
        n = max(1, int(round(dt_s / self.model.opt.timestep)))
        for _ in range(n):
            self._step_once()

    def _step_once(self) -> None:
        dt = self.model.opt.timestep
        d = self.data
        e = self._p_target - self._p_ref
        v_brake = np.sign(e) * np.minimum(self._vmax, np.sqrt(2.0 * self._amax * np.abs(e)))
        # Velocity mode brakes at full deceleration into the wall stops (a real driver
        # hits them too, but a soft MuJoCo limit would let an undecelerated rod sink in).
        room_lo = np.sqrt(2.0 * self._amax * np.maximum(self._p_ref - self._lo, 0.0))
        room_hi = np.sqrt(2.0 * self._amax * np.maximum(self._hi - self._p_ref, 0.0))
        v_des = np.where(self._pos_mode, v_brake, np.clip(self._v_cmd, -room_lo, room_hi))
        dv = np.clip(v_des - self._v_ref, -self._amax * dt, self._amax * dt)
        v_new = self._v_ref + dv
        p_new = self._p_ref + v_new * dt
        # Position mode: land exactly on the target once within one step of it.
        land = (
            self._pos_mode
            & (np.abs(self._p_target - p_new) <= self._amax * dt * dt)
            & (np.abs(v_new) <= self._amax * dt)
        )
        p_new = np.where(land, self._p_target, p_new)
        v_new = np.where(land, 0.0, v_new)
        clamped = (p_new < self._lo) | (p_new > self._hi)
        p_new = np.clip(p_new, self._lo, self._hi)
        v_new = np.where(clamped, 0.0, v_new)
        a_ref = (v_new - self._v_ref) / dt
        self._p_ref, self._v_ref = p_new, v_new
        q = d.qpos[self._qadr]
        qd = d.qvel[self._dadr]
        force = self._mass * a_ref + self._kp * (p_new - q) + self._kv * (v_new - qd)
        d.ctrl[self._act] = force
        mujoco.mj_step(self.model, d)

    def _set_axis_now(self, k: int, value: float) -> None:
        value = float(np.clip(value, self._lo[k], self._hi[k]))
        self.data.qpos[self._qadr[k]] = value
        self.data.qvel[self._dadr[k]] = 0.0
        self._p_ref[k] = self._p_target[k] = value
        self._v_ref[k] = self._v_cmd[k] = 0.0
        self._pos_mode[k] = True

    def _target(self, k: int, value: float) -> None:
        self._p_target[k] = float(min(max(value, self._lo[k]), self._hi[k]))  # (np.clip: slow on scalars)
        self._pos_mode[k] = True

    # -- controlled rods (behind SimRods) ------------------------------------------------
    def _slide_m(self, role: str, team: str = "controlled") -> float:
        return float(self.data.qpos[self._qadr[self._axes(role, team)[0]]])

    def _read_encoders(self) -> dict[str, float]:
        out = {}
        for role in self.controlled_roles:
            raw = self._enc_offset[role] + self._enc_scale[role] * self._slide_m(role)
            out[role] = float(np.rint(raw + ENCODER_NOISE_COUNTS * self._enc_rng.standard_normal()))
        return out

    def _drive(self, role: str, velocity: float) -> None:
        k = self._axes(role)[0]
        self._pos_mode[k] = False
        self._v_cmd[k] = float(np.clip(velocity, -1.0, 1.0)) * self._vmax[k]

    def _move_to_counts(self, role: str, counts: float) -> None:
        k = self._axes(role)[0]
        self._target(k, (float(counts) - self._enc_offset[role]) / self._enc_scale[role])

    def _set_angle_target(self, role: str, angle_rad: float, team: str = "controlled") -> None:
        self._target(self._axes(role, team)[1], angle_rad)

    def _stop_controlled(self) -> None:
        for role in self.controlled_roles:
            for k in self._axes(role):
                self._pos_mode[k] = False
                self._v_cmd[k] = 0.0

    # -- sim-only helpers ---------------------------------------------------------------
    def set_alphas(self, alphas: Mapping[str, float], team: str = "controlled") -> None:
        """Teleport rods to actuator values α ∈ [0, 1] (METHOD §3), at rest."""
        for role, alpha in alphas.items():
            k = self._axes(role, team)[0]
            self._set_axis_now(k, float(alpha) * self._hi[k])
        mujoco.mj_forward(self.model, self.data)

    def set_angles(self, angles_rad: Mapping[str, float], team: str = "controlled") -> None:
        """Teleport rods' foosmen to angles (rad; 0 hangs them down, > 0 feet forward)."""
        for role, angle in angles_rad.items():
            self._set_axis_now(self._axes(role, team)[1], float(angle))
        mujoco.mj_forward(self.model, self.data)

    def set_slide_limits(self, speed_m_s: float, accel_m_s2: float, team: str | None = None) -> None:
        """Speed (m/s) and acceleration (m/s²) limits of the rods' slides: the table's motors.

        ``team`` ``"controlled"`` or ``"opponent"`` limits one team's rods, None both.
        """
        for rod in self.rod_infos:
            if team is None or rod.spec.team == team:
                k = self._axes(rod.spec.role, rod.spec.team)[0]
                self._vmax[k], self._amax[k] = float(speed_m_s), float(accel_m_s2)

    def command_opponent(self, role: str, alpha: float | None = None, angle_rad: float | None = None) -> None:
        """Drive an opponent rod to α (its own, from its left wall) and/or an angle, speed-limited."""
        ks, kh = self._axes(role, "opponent")
        if alpha is not None:
            self._target(ks, float(alpha) * self._hi[ks])
        if angle_rad is not None:
            self._target(kh, float(angle_rad))

    def command_alpha(self, role: str, alpha: float) -> None:
        """Drive a controlled rod to α (sim shortcut past the encoders), speed-limited."""
        k = self._axes(role)[0]
        self._target(k, float(alpha) * self._hi[k])

    def alphas(self, team: str = "controlled") -> dict[str, float]:
        """Current α of every rod of ``team``."""
        out = {}
        for (tm, role), (ks, _) in self._axis.items():
            if tm == team:
                out[role] = float(self.data.qpos[self._qadr[ks]] / self._hi[ks])
        return out

    def angles(self, team: str = "controlled") -> dict[str, float]:
        out = {}
        for (tm, role), (_, kh) in self._axis.items():
            if tm == team:
                out[role] = float(self.data.qpos[self._qadr[kh]])
        return out

    def place_ball(
        self, xy_dw: tuple[float, float], velocity_xy_m_s: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        """Put the ball on the field at table (X, Y) in d_w, rolling without slip at (v_X, v_Y) m/s."""
        r_b = self.profile.ball_radius_dw
        xyz = np.array([xy_dw[0], xy_dw[1], self.profile.ratios.d_h - r_b])
        j = self.model.joint("ball")
        qa, da = int(j.qposadr[0]), int(j.dofadr[0])
        self.data.qpos[qa : qa + 3] = table_to_mj(xyz, self.d_w_m)
        self.data.qpos[qa + 3 : qa + 7] = (1.0, 0.0, 0.0, 0.0)
        v_mj = table_to_mj(np.array([velocity_xy_m_s[0], velocity_xy_m_s[1], 0.0]), 1.0)
        n = np.array([0.0, 0.0, 1.0])  # field normal towards the ball
        self.data.qvel[da : da + 3] = v_mj
        self.data.qvel[da + 3 : da + 6] = np.cross(n, v_mj) / (r_b * self.d_w_m)
        mujoco.mj_forward(self.model, self.data)

    def ball_xyz_dw(self) -> np.ndarray:
        """Ball centre in the table frame, (3,) d_w."""
        j = self.model.joint("ball")
        qa = int(j.qposadr[0])
        return mj_to_table(self.data.qpos[qa : qa + 3], self.d_w_m)

    def ball_velocity_xy_m_s(self) -> np.ndarray:
        j = self.model.joint("ball")
        da = int(j.dofadr[0])
        return mj_to_table(self.data.qvel[da : da + 3], 1.0)[:2]

    def set_marker(self, k: int, xyz_dw: np.ndarray) -> None:
        """Put test marker ``k`` (a small sphere) at a table point (d_w)."""
        mocap = int(self.model.body(f"marker{k}").mocapid[0])
        self.data.mocap_pos[mocap] = table_to_mj(np.asarray(xyz_dw, float), self.d_w_m)
        mujoco.mj_kinematics(self.model, self.data)

    # -- camera and rendering -----------------------------------------------------------
    @property
    def camera(self) -> Camera:
        return self._camera

    def set_camera(self, camera: Camera) -> None:
        """Replace the camera (a bump, or new intrinsics) from the next frame on."""
        self._camera = camera
        if self._view is not None:
            self._view.camera = camera

    def _ensure_view(self) -> CameraRenderer:
        if self._view is None:
            self._renderer = SceneRenderer(self.model, self.scene, self._label_of_geom)
            self._view = CameraRenderer(self._renderer, self._camera, self._noise_rng, effects=self.effects)
        self._view.noise_sigma = self.noise_sigma
        self._place_arms()
        return self._view

    def _place_arms(self) -> None:
        """Put the people's arms where they are now: on their rods' handles, or reaching over the field."""
        if not self.scene.arm_bodies:
            return
        r = self.profile.ratios
        people = self.scene.people
        hz = people.sway_hz if people is not None else 0.4
        ph = 2.0 * np.pi * hz * self.time_s
        for name, ri, x_dw, y0_dw, sign in self.scene.arm_bodies:
            if ri >= 0:
                slide_m = float(self.data.qpos[self._qadr[2 * ri]])
                p = np.array([x_dw, y0_dw + sign * slide_m / self.d_w_m, 0.006 * np.sin(3 * ph + ri)])
            else:  # a hand over the table, swaying over the rods
                y_tip = 0.18 + 0.12 * np.sin(1.3 * ph)
                p = np.array(
                    [
                        r.d_l * (0.5 + 0.3 * np.sin(ph)),
                        y_tip if sign < 0 else 1.0 - y_tip,
                        -0.1 - 0.03 * np.sin(2 * ph),
                    ]
                )
            mocap = int(self.model.body(name).mocapid[0])
            self.data.mocap_pos[mocap] = table_to_mj(p, self.d_w_m)

    def render(
        self, roi_px: tuple[int, int, int, int] | None = None, noise: bool = True
    ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """BGR image of the frame (or an ROI, clipped) now, and its ``(x0, y0, w, h)``."""
        with self._rendering():
            view = self._ensure_view()
            mujoco.mj_kinematics(self.model, self.data)
            return view.render(self.data, roi_px, labels=False, noise=noise)

    def labels(self, roi_px: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Per-pixel labels (h, w) uint8 of the distorted frame (see :mod:`foosworld.sim.scene`)."""
        with self._rendering():
            view = self._ensure_view()
            mujoco.mj_kinematics(self.model, self.data)
            return view.render(self.data, roi_px, labels=True)[0]

    @contextmanager
    def _rendering(self) -> Iterator[None]:
        clock = time.pthread_getcpuclockid(threading.get_ident())
        t0, c0 = time.process_time(), time.clock_gettime(clock)
        self._render_t0, self._render_thread_t0 = t0, (clock, c0)
        try:
            yield
        finally:
            self._render_t0 = self._render_thread_t0 = None
            self._render_cpu_done_s += time.process_time() - t0
            self._render_thread_done_s += time.clock_gettime(clock) - c0

    @property
    def render_cpu_s(self) -> float:
        """CPU seconds spent rendering (frames and truth labels) so far, a render in progress included:
        what a camera's frames cost, not the code that looks at them."""
        t0 = self._render_t0
        return self._render_cpu_done_s + (time.process_time() - t0 if t0 is not None else 0.0)

    @property
    def render_thread_cpu_s(self) -> float:
        """The part of :attr:`render_cpu_s` on the clock of the thread that rendered (a render in
        progress included): the rasteriser's own worker threads left out, whose CPU may also fall
        outside the render calls (they finish or wait after a call returns)."""
        started = self._render_thread_t0
        now = time.clock_gettime(started[0]) - started[1] if started is not None else 0.0
        return self._render_thread_done_s + now

    def label_centroids_px(self) -> np.ndarray:
        """Centroid (u, v) px of every label in the current frame, (n_labels, 2); NaN where unseen."""
        return label_centroids(self.labels(), self.scene.n_labels)

    def _ball_disc_px(self) -> tuple[np.ndarray, float] | None:
        """The ball's image centre (2,) and radius (px) now; None when it does not project."""
        c = self.ball_xyz_dw()
        r = float(self.profile.ball_radius_dw)
        pts = self._camera.project(
            np.array([c, c + [r, 0.0, 0.0], c - [r, 0.0, 0.0], c + [0.0, r, 0.0], c - [0.0, r, 0.0]])
        )
        if not np.all(np.isfinite(pts)):
            return None
        return pts[0], float(np.mean(np.linalg.norm(pts[1:] - pts[0], axis=1)))

    def _ball_visible_frac(self, labels: np.ndarray) -> float:
        """The share of the ball's image that is seen (not hidden by a rod, a foosman, a wall):
        its label's pixels (in ``labels``, the frame's or an ROI's holding the ball) over the
        disc of its projected radius (a sphere's outline, to a few per cent off the optical
        axis); 0 when hidden."""
        disc = self._ball_disc_px()
        if disc is None or disc[1] <= 0:
            return 0.0
        seen = int(np.count_nonzero(labels == self.scene.label_ball))
        return float(min(1.0, seen / (np.pi * disc[1] ** 2)))

    def ball_visible_fraction(self) -> float:
        """The share of the ball's image the camera sees now (:meth:`_ball_visible_frac`), from the
        truth labels of a window around it only (a few ball diameters: cheap enough to sample
        during a game)."""
        disc = self._ball_disc_px()
        if disc is None:
            return 0.0
        (u, v), r = disc
        W, H = self._camera.image_size_px
        x0, y0 = max(int(u - 2 * r) - 2, 0), max(int(v - 2 * r) - 2, 0)
        x1, y1 = min(int(u + 2 * r) + 3, W), min(int(v + 2 * r) + 3, H)
        if x1 <= x0 or y1 <= y0:
            return 0.0
        return self._ball_visible_frac(self.labels((x0, y0, x1 - x0, y1 - y0)))

    def truth(self) -> dict[str, Any]:
        """Ground truth for tests and experiments (JSON-ready)."""
        cam = self._camera
        labels = self.labels()
        cent = label_centroids(labels, self.scene.n_labels)
        nc = self.scene.n_controlled_men

        def px(c: np.ndarray) -> list[float] | None:
            return None if not np.all(np.isfinite(c)) else [float(c[0]), float(c[1])]

        ball = self.ball_xyz_dw()
        return {
            "table": self.profile.name,
            "camera": {
                "focal_px": float(cam.focal_px),
                "principal_point_px": [float(v) for v in cam.principal_point_px],
                "lambda": float(cam.lam),
                "rvec": [float(v) for v in cam.rvec],
                "tvec": [float(v) for v in cam.tvec],
                "image_size_px": [int(v) for v in cam.image_size_px],
                "lens": cam.lens.as_dict()
                if isinstance(cam, LensCamera)
                else {"model": "division", "lambda": float(cam.lam)},
            },
            "ratios": self.profile.ratios.as_dict(),
            "ball_radius_dw": float(self.profile.ball_radius_dw),
            "alpha": self.alphas("controlled"),
            "angle": self.angles("controlled"),
            "opponent_alpha": self.alphas("opponent"),
            "opponent_angle": self.angles("opponent"),
            "foosmen_px": [px(cent[1 + j]) for j in range(nc)],
            "ball_px": px(cent[self.scene.label_ball]),
            "ball_visible_frac": self._ball_visible_frac(labels),
            "ball_xy_dw": [float(ball[0]), float(ball[1])],
            "ball_xyz_dw": [float(v) for v in ball],
            "time_s": self.time_s,
        }

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
            self._view = None
