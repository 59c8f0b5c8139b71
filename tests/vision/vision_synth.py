"""Synthetic table images for the vision tests: projected topology, coloured foosmen, clutter.

Foosmen are drawn as ellipses in the rod plane (Z = 0) centred on the rod axis and
projected vertex by vertex through :class:`foosworld.camera.Camera` (perspective and
barrel distortion included), so the truth of a foosman is the projection of its
(X, Y, 0). Everything random comes from the ``rng`` passed in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from foosworld.camera import Camera, look_at
from foosworld.topology import DEFAULT_LAYOUT, Layout, TopologyRatios, rod_men_xy

EUTAFT = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)

COLOURS_BGR: dict[str, tuple[int, int, int]] = {
    "red": (40, 40, 200),
    "yellow": (30, 210, 235),
    "blue": (200, 90, 30),
    "purple": (150, 40, 130),
    "teal": (150, 150, 20),
    "white": (235, 235, 235),
    "black": (35, 35, 35),
    "orange": (20, 120, 245),
}
OPPONENT_OF = {"red": "blue", "yellow": "black", "blue": "red", "purple": "white", "teal": "orange"}
FIELD_BGR = (50, 125, 45)
SKIN_BGR = (130, 160, 215)


def bgr_to_hex(bgr: Sequence[int]) -> str:
    b, g, r = bgr
    return f"#{r:02x}{g:02x}{b:02x}"


def camera_pose(name: str, lam: float = -153e-9) -> Camera:
    """A few poses: perpendicular, rolled 90/180°, oblique from an end and a side, rolled oblique."""
    c = np.array([0.82, 0.5, 0.0])
    poses = {
        "top": ((0.82, 0.5, -1.9), (1.0, 0.0, 0.0)),
        "top_roll180": ((0.82, 0.5, -1.9), (-1.0, 0.0, 0.0)),
        "top_roll90": ((0.82, 0.5, -2.6), (0.0, 1.0, 0.0)),
        "oblique_end": ((-0.45, 0.5, -1.5), (1.0, 0.0, 0.0)),
        "oblique_side": ((0.82, -1.0, -1.6), (0.0, 1.0, 0.0)),
        "oblique_corner": ((2.1, 1.4, -1.6), (-0.6, -1.0, 0.3)),
    }
    eye, up = poses[name]
    rvec, tvec = look_at(np.array(eye), c, np.array(up))
    return Camera(1152.0, (540.0, 720.0), lam, rvec, tvec, (1080, 1440))


def _ellipse_xy(x: float, y: float, ax: float, ay: float, n: int = 28) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([x + ax * np.cos(t), y + ay * np.sin(t), np.zeros(n)])


def _fill(img: np.ndarray, uv: np.ndarray, bgr: Sequence[int]) -> None:
    pts = np.round(uv * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(img, [pts], tuple(int(c) for c in bgr), lineType=cv2.LINE_AA, shift=4)


@dataclass
class Scene:
    image: np.ndarray  # (H, W, 3) uint8 BGR
    truth_uv_px: np.ndarray  # (11, 2) controlled foosmen, METHOD §3 order
    camera: Camera
    alphas: dict[str, float]


def render_scene(
    cam: Camera,
    team: str,
    rng: np.random.Generator,
    *,
    ratios: TopologyRatios = EUTAFT,
    layout: Layout = DEFAULT_LAYOUT,
    alphas: Mapping[str, float] | None = None,
    opponent: str | None = None,
    clutter: bool = True,
    noise_sigma: float = 3.0,
    hide: Sequence[int] = (),
    extra_keeper_men: int = 0,
    man_radius_dw: float = 0.021,
    noise_rng: np.random.Generator | None = None,
    arm_x_dw: float | None = None,
    ball_xy_dw: tuple[float, float] | None = None,
) -> Scene:
    """Render one image; ``hide`` lists controlled foosmen (METHOD §3 order) left out.

    ``rng`` draws everything static (opponents, clutter, light); ``noise_rng`` (default:
    ``rng``) the sensor noise, so a sequence can share one scene with fresh noise.
    ``arm_x_dw`` places the arm (default: random near the far end).
    """
    W, H = cam.image_size_px
    img = np.full((H, W, 3), (60, 70, 80), np.uint8)
    d_l = ratios.d_l
    field = []
    for a, b in (
        ((-0.25, 0), (d_l + 0.25, 0)),
        ((d_l + 0.25, 0), (d_l + 0.25, 1)),
        ((d_l + 0.25, 1), (-0.25, 1)),
        ((-0.25, 1), (-0.25, 0)),
    ):
        t = np.linspace(0, 1, 40)[:, None]
        field.append(np.column_stack([(1 - t) * np.array(a) + t * np.array(b), np.zeros(40)]))
    _fill(img, cam.project(np.vstack(field)), FIELD_BGR)
    # A white centre line and circle on the field (Z = d_h).
    cl = np.column_stack([np.full(40, d_l / 2), np.linspace(0, 1, 40), np.full(40, ratios.d_h)])
    cv2.polylines(img, [np.round(cam.project(cl)).astype(np.int32)], False, (220, 220, 220), 3)

    if alphas is None:
        alphas = {r.role: float(rng.uniform(0.05, 0.95)) for r in layout.controlled}
    team_bgr = COLOURS_BGR[team]
    opp_bgr = COLOURS_BGR[opponent or OPPONENT_OF[team]]
    truth = []
    k = 0
    for rod in layout.rods:
        if rod.team == "controlled":
            xy = rod_men_xy(rod, alphas[rod.role], ratios)
        else:
            xy = rod_men_xy(rod, float(rng.uniform(0, 1)), ratios)
        colour = team_bgr if rod.team == "controlled" else opp_bgr
        for x, y in xy:
            uv = cam.project(_ellipse_xy(x, y, man_radius_dw * 1.15, man_radius_dw))
            if rod.team == "controlled":
                if k not in hide:
                    _fill(img, uv, colour)
                k += 1
            else:
                _fill(img, uv, colour)
    for rod in layout.controlled:
        xy = rod_men_xy(rod, alphas[rod.role], ratios)
        truth.append(cam.project(np.column_stack([xy, np.zeros(len(xy))])))
    if extra_keeper_men:
        rod = layout.controlled[0]
        x = rod_men_xy(rod, alphas[rod.role], ratios)[0]
        for j in range(1, extra_keeper_men + 1):  # ±0.25, ±0.5, ...: equally spaced, centred
            y = x[1] + 0.25 * ((j + 1) // 2) * (1 if j % 2 else -1)
            _fill(img, cam.project(_ellipse_xy(x[0], y, man_radius_dw * 1.15, man_radius_dw)), team_bgr)

    if clutter:
        # The ball (white or orange) on the field.
        men = np.vstack([rod_men_xy(r, alphas[r.role], ratios) for r in layout.controlled])
        ball_rng = np.random.default_rng(int(rng.integers(2**32)))
        while ball_xy_dw is None:  # keep the ball clear of our foosmen: tests compare their centroids
            bx, by = ball_rng.uniform(0.2, d_l - 0.2), ball_rng.uniform(0.1, 0.9)
            if np.min(np.hypot(men[:, 0] - bx, men[:, 1] - by)) > 0.08:
                break
        else:
            bx, by = ball_xy_dw
        _fill(img, cam.project(_ellipse_xy(bx, by, 0.023, 0.023)), (240, 240, 240))
        # An arm reaching in over the far end (skin; covers some opponents).
        ax = d_l - rng.uniform(0.05, 0.2)
        if arm_x_dw is not None:
            ax = arm_x_dw
        arm = np.array(
            [[ax - 0.06, -0.5, 0], [ax + 0.06, -0.5, 0], [ax + 0.05, 0.35, 0], [ax - 0.05, 0.35, 0]]
        )
        _fill(img, cam.project(arm), SKIN_BGR)
        # Team-coloured stickers off the field, and specks of every colour.
        for _ in range(2):
            sx, sy = (
                rng.uniform(-0.2, d_l + 0.2),
                rng.choice([rng.uniform(-0.3, -0.2), rng.uniform(1.2, 1.3)]),
            )
            _fill(img, cam.project(_ellipse_xy(sx, sy, man_radius_dw, man_radius_dw)), team_bgr)
        for _ in range(40):
            u, v = rng.uniform(0, W), rng.uniform(0, H)
            col = list(COLOURS_BGR.values())[rng.integers(len(COLOURS_BGR))]
            cv2.circle(img, (int(u), int(v)), int(rng.integers(1, 3)), col, -1)
    # Uneven light: a smooth gain from 0.65 to 1.1 across the image, then sensor noise.
    yy, xx = np.mgrid[0:H, 0:W]
    gain = 0.65 + 0.45 * (0.5 + 0.5 * np.cos(xx / W * 2.5 + yy / H * 1.7 + rng.uniform(0, 6)))
    out = img.astype(np.float32) * gain[..., None].astype(np.float32)
    out += (noise_rng or rng).normal(0.0, noise_sigma, out.shape).astype(np.float32)
    return Scene(np.clip(out, 0, 255).astype(np.uint8), np.vstack(truth), cam, dict(alphas))
