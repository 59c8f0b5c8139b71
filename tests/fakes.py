"""Fakes of the seam (``foosworld.interfaces``) for tests that need neither MuJoCo nor hardware.

Importable from any test module (``tests/conftest.py`` puts this folder on ``sys.path``).

* :class:`ManualClock` — a :class:`~foosworld.interfaces.Clock` that moves only when slept on.
* :class:`FakeTable` — the truth of a painted table: camera, rod positions, ball; it paints
  the frame a camera would see (a flat field, the controlled team's foosmen as ellipses at
  their blob depth, a white ball) with no physics and no renderer.
* :class:`FakeFrames` — a :class:`~foosworld.interfaces.FrameSource` over a FakeTable that
  can be told to fail (unreadable frames).
* :class:`FakeRods` — :class:`~foosworld.interfaces.Rods`: motors that reach their target at
  a finite speed on the clock, encoders that can stall.

Everything is deterministic: the same calls give the same frames and readings.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import cv2
import numpy as np

from foosworld.camera import Camera, look_at, rotation_matrix, rotation_vector
from foosworld.interfaces import Frame, FrameError, clip_roi_px, crop_frame
from foosworld.topology import DEFAULT_LAYOUT, TopologyRatios, controlled_men_xy
from foosworld.vision.colour import ColourModel
from foosworld.world import EncoderCalibration, WorldModel


class ManualClock:
    """Simulated time: moves only when slept on."""

    def __init__(self, t0: float = 0.0) -> None:
        self.t = t0

    def now(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.t += max(dt_s, 0.0)


EUTAFT = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
TEAM_BGR = (200, 90, 30)  # blue: a hue far from the wrap at 0/180
FIELD_BGR = (50, 125, 45)
BALL_BGR = (240, 240, 240)
BACKGROUND_BGR = (60, 70, 80)
COUNTS_LEFT, COUNTS_RIGHT = 1000.0, 9000.0  # every rod's walls in raw counts
BALL_RADIUS_DW = 0.025  # a 34 mm ball on a 68 cm wide table
MAN_RADIUS_DW = 0.021


def overhead_camera(image_size_px: tuple[int, int] = (640, 480)) -> Camera:
    """A camera above the table's centre, the rods across the image, no distortion."""
    W, H = image_size_px
    rvec, tvec = look_at(np.array([0.82, 0.5, -2.3]), np.array([0.82, 0.5, 0.0]), np.array([0.0, -1.0, 0.0]))
    return Camera(0.9 * W, (W / 2, H / 2), 0.0, rvec, tvec, image_size_px)


def bumped(camera: Camera, angle_deg: float, axis: tuple[float, float, float] = (0.3, 1.0, 0.2)) -> Camera:
    """The camera turned by ``angle_deg`` about ``axis`` (its own frame) in place: a knock."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    dR = rotation_matrix(np.deg2rad(angle_deg) * a)
    centre = camera.position
    R = dR @ camera.R
    return camera.with_pose(rotation_vector(R), -R @ centre)


def _ellipse(x: float, y: float, z: float, ax: float, ay: float, n: int = 32) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([x + ax * np.cos(t), y + ay * np.sin(t), np.full(n, z)])


def _fill(image: np.ndarray, uv_px: np.ndarray, bgr: tuple[int, int, int]) -> None:
    pts = np.round(uv_px * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(image, [pts], bgr, lineType=cv2.LINE_AA, shift=4)


@dataclass
class FakeTable:
    """What is really there: the camera, each rod's α, the ball (None: off the table)."""

    camera: Camera = field(default_factory=overhead_camera)
    ratios: TopologyRatios = EUTAFT
    alphas: dict[str, float] = field(default_factory=lambda: {r.role: 0.5 for r in DEFAULT_LAYOUT.controlled})
    ball_xy_dw: tuple[float, float] | None = (0.5 * EUTAFT.d_l, 0.3)  # between rods 3 and 4
    ball_radius_dw: float = BALL_RADIUS_DW
    layout = DEFAULT_LAYOUT

    @property
    def world(self) -> WorldModel:
        """The world model a perfect calibration would give (for truth and for the fakes)."""
        return WorldModel(self.camera, self.ratios, self.ball_radius_dw, self.layout)

    def men_px(self, alphas: dict[str, float] | None = None) -> np.ndarray:
        """Where the controlled foosmen's blobs image now (11, 2) px."""
        return self.world.predict_foosmen_px(alphas or self.alphas)

    def man_y_dw(self, role: str) -> np.ndarray:
        """Y of the rod's foosmen now (d_w)."""
        xy = controlled_men_xy(self.ratios, self.alphas, self.layout)
        start = 0
        for rod in self.layout.controlled:
            if rod.role == role:
                return xy[start : start + rod.n_men, 1]
            start += rod.n_men
        raise KeyError(role)

    def paint(self) -> np.ndarray:
        """The full frame the camera sees now (H, W, 3) BGR."""
        cam, r = self.camera, self.ratios
        W, H = cam.image_size_px
        image = np.full((H, W, 3), BACKGROUND_BGR, np.uint8)
        t = np.linspace(0.0, 1.0, 24)[:, None]
        outline = []
        for a, b in (((-0.3, 0), (r.d_l + 0.3, 0)), ((r.d_l + 0.3, 0), (r.d_l + 0.3, 1))):
            outline.append((1 - t) * np.array(a) + t * np.array(b))
        for a, b in (((r.d_l + 0.3, 1), (-0.3, 1)), ((-0.3, 1), (-0.3, 0))):
            outline.append((1 - t) * np.array(a) + t * np.array(b))
        xy = np.vstack(outline)
        _fill(image, cam.project(np.column_stack([xy, np.full(len(xy), r.d_h)])), FIELD_BGR)
        if self.ball_xy_dw is not None:
            w = self.world
            bx, by = self.ball_xy_dw
            _fill(
                image,
                cam.project(_ellipse(bx, by, w.ball_z_dw, self.ball_radius_dw, self.ball_radius_dw)),
                BALL_BGR,
            )
        z = self.world.blob_z_dw
        for x, y in controlled_men_xy(r, self.alphas, self.layout):
            _fill(image, cam.project(_ellipse(x, y, z, 1.15 * MAN_RADIUS_DW, MAN_RADIUS_DW)), TEAM_BGR)
        return image


class FakeFrames:
    """A FrameSource painting a :class:`FakeTable` at the clock's time.

    ``fail`` decides per call whether it raises :class:`FrameError`: it gets the call's
    kind (``"grab"`` or ``"roi"``) and its number (1, 2, … per kind).
    """

    def __init__(self, table: FakeTable, clock: ManualClock) -> None:
        self.table, self.clock = table, clock
        self.fail: Callable[[str, int], bool] = lambda kind, n: False
        self.calls = {"grab": 0, "roi": 0}
        self.failed = {"grab": 0, "roi": 0}
        self._index = 0

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self.table.camera.image_size_px

    def _frame(self, kind: str) -> Frame:
        self.calls[kind] += 1
        if self.fail(kind, self.calls[kind]):
            self.failed[kind] += 1
            raise FrameError(f"fake camera: {kind} {self.calls[kind]} unreadable")
        self._index += 1
        W, H = self.image_size_px
        return Frame(self.table.paint(), self.clock.now(), (0, 0, W, H), self._index)

    def grab(self) -> Frame:
        return self._frame("grab")

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        roi = clip_roi_px(x0, y0, w, h, self.image_size_px)
        return crop_frame(self._frame("roi"), *roi)


class FakeRods:
    """Rods that move to their target at ``speed_counts_s`` on the clock; the table follows.

    ``stalled`` holds roles whose encoder no longer changes (the rod still moves: a slipping
    or broken encoder). Every command is kept in :attr:`commands` as (t, op, role, value).
    """

    def __init__(self, table: FakeTable, clock: ManualClock, speed_counts_s: float = 40000.0) -> None:
        self.table, self.clock, self.speed = table, clock, speed_counts_s
        self.counts = {r: self._to_counts(a) for r, a in table.alphas.items()}
        self.target = dict(self.counts)
        self.angles = dict.fromkeys(self.counts, 0.0)
        self.stalled: dict[str, float] = {}  # role → the reading it is stuck at
        self.commands: list[tuple[float, str, str | None, float | None]] = []
        self._t = clock.now()

    @staticmethod
    def _to_counts(alpha: float) -> float:
        return COUNTS_LEFT + alpha * (COUNTS_RIGHT - COUNTS_LEFT)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.counts)

    def _advance(self) -> None:
        t = self.clock.now()
        step = self.speed * max(t - self._t, 0.0)
        self._t = t
        for role, c in self.counts.items():
            d = self.target[role] - c
            self.counts[role] = c + float(np.clip(d, -step, step))
            self.table.alphas[role] = (self.counts[role] - COUNTS_LEFT) / (COUNTS_RIGHT - COUNTS_LEFT)

    def stall(self, role: str) -> None:
        """From now on ``role``'s encoder reports what it reports now."""
        self._advance()
        self.stalled[role] = self.counts[role]

    def read_encoders(self) -> dict[str, float]:
        self._advance()
        return {r: self.stalled.get(r, c) for r, c in self.counts.items()}

    def drive(self, role: str, velocity: float) -> None:
        self._advance()
        self.commands.append((self.clock.now(), "drive", role, float(velocity)))
        self.target[role] = (
            COUNTS_RIGHT if velocity > 0 else COUNTS_LEFT if velocity < 0 else self.counts[role]
        )

    def move_to(self, role: str, counts: float) -> None:
        self._advance()
        self.commands.append((self.clock.now(), "move_to", role, float(counts)))
        self.target[role] = float(np.clip(counts, COUNTS_LEFT, COUNTS_RIGHT))

    def set_angle(self, role: str, angle_rad: float) -> None:
        self.commands.append((self.clock.now(), "set_angle", role, float(angle_rad)))
        self.angles[role] = float(angle_rad)

    def stop(self) -> None:
        self._advance()
        self.commands.append((self.clock.now(), "stop", None, None))
        self.target = dict(self.counts)


def calibrated(table: FakeTable) -> SimpleNamespace:
    """What a perfect calibration of ``table`` would hand ``runtime.session.start_play``.

    The fields ``start_play`` reads of a :class:`~foosworld.calibration.pipeline.CalibrationResult`:
    the true world model, the walls in counts, the team's colour, no static mask or spot.
    """
    roles = tuple(table.alphas)
    return SimpleNamespace(
        world=replace(table.world, ball_radius_dw=table.ball_radius_dw),
        encoders=EncoderCalibration(dict.fromkeys(roles, COUNTS_LEFT), dict.fromkeys(roles, COUNTS_RIGHT)),
        team_colour=ColourModel.from_pixels(np.array([TEAM_BGR], np.uint8)),
        static_mask=None,
        centre_spot_px=None,
        centre_spot_patch=None,
    )
