"""Pictures of what the world model believes: camera overlays, a top view, MP4 writing.

Everything here except :class:`VideoWriter` is a pure function of arrays and the world
model: it returns a new BGR image and never opens a window or touches a file.

* :func:`draw_overlay` — the camera image with the model projected on it: the eight rod
  axes (lens distortion bends them, so they are sampled along Y), the eleven controlled
  foosmen predicted at the tick's α's, every workspace (eq. 25) on the ball-centre plane,
  the ball with its state, track and ROI, the rod commands and an info box.
* :func:`top_view` — a schematic plan of the table in table coordinates (d_w), oriented
  like the camera view so the two read side by side (:func:`side_by_side`).
* :class:`VideoWriter` — BGR frames → H.264 MP4 through imageio-ffmpeg's bundled ffmpeg,
  falling back to an MJPG ``.avi`` through OpenCV (with a warning) if that fails.

Pixels: OpenCV's convention, full-frame distorted pixels ``uv_px`` as the camera model
returns them. Line widths and fonts scale with the output image, so a frame reads at
540 × 720 as well as at 1080 × 1440.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from foosworld.lifetime import Closing
from foosworld.topology import ROLES, Workspace, rod_men_xy, rod_x
from foosworld.world import WorldModel

if TYPE_CHECKING:
    from foosworld.control.response import RodCommand
    from foosworld.runtime.tick import Tick

log = logging.getLogger(__name__)

# -- palette (BGR) ---------------------------------------------------------------------
BGR = tuple[int, int, int]
"""A colour as OpenCV draws it: (blue, green, red), 0–255."""

ROLE_COLOURS_BGR: dict[str, tuple[int, int, int]] = {
    "keeper": (255, 200, 0),  # sky blue
    "defence": (0, 150, 255),  # orange
    "midfield": (255, 60, 220),  # violet
    "attack": (60, 60, 255),  # red-pink
}
ROLE_SHORT: dict[str, str] = {"keeper": "keep", "defence": "def", "midfield": "mid", "attack": "att"}
OPPONENT_BGR = (150, 150, 150)
BALL_STATE_BGR: dict[str, tuple[int, int, int]] = {
    "tracking": (0, 255, 0),
    "found": (0, 255, 0),
    "occluded": (0, 230, 255),
    "lost": (0, 0, 255),
}
TEXT_BGR = (255, 255, 255)
PANEL_BGR = (30, 30, 30)
ROI_BGR = (255, 255, 0)
FIELD_BGR = (60, 120, 40)

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_SHIFT = 4  # sub-pixel bits for cv2 drawing calls
_ONE = 1 << _SHIFT

ROD_Y_RANGE = (-0.05, 1.05)
"""Y extent (d_w) over which rod axes are drawn: a little past both walls."""


@dataclass(frozen=True)
class _Style:
    """Line widths (px) and font scale for one output size."""

    unit: float  # 1 at a 540-px short side

    @classmethod
    def for_shape(cls, shape: Sequence[float]) -> _Style:
        return cls(unit=min(shape[0], shape[1]) / 540.0)

    def px(self, n: float) -> int:
        return max(1, round(n * self.unit))

    @property
    def font_scale(self) -> float:
        return 0.42 * self.unit

    @property
    def font_thickness(self) -> int:
        return max(1, round(self.unit))


# -- low-level drawing helpers ------------------------------------------------------------
def _fix(pts_px: np.ndarray) -> np.ndarray:
    """Float pixels (N, 2) → int32 sub-pixel coordinates for ``shift=_SHIFT``."""
    return np.round(np.asarray(pts_px, dtype=float).reshape(-1, 2) * _ONE).astype(np.int32)


def _pt(uv_px: np.ndarray) -> tuple[int, int]:
    p = _fix(uv_px)[0]
    return int(p[0]), int(p[1])


def _finite(pts_px: np.ndarray) -> np.ndarray:
    pts = np.asarray(pts_px, dtype=float).reshape(-1, 2)
    # far outside the image cv2's fixed-point maths overflows; those points are never useful
    ok = np.all(np.isfinite(pts), axis=1) & np.all(np.abs(pts) < 1e5, axis=1)
    return pts[ok]


def _polyline(img: np.ndarray, pts_px: np.ndarray, colour: BGR, thickness: int, closed: bool = False) -> None:
    pts = _finite(pts_px)
    if len(pts) >= 2:
        cv2.polylines(img, [_fix(pts)], closed, colour, thickness, cv2.LINE_AA, _SHIFT)


def _circle(img: np.ndarray, uv_px: np.ndarray, radius_px: float, colour: BGR, thickness: int) -> None:
    pts = _finite(uv_px)
    if len(pts):
        r = max(1, round(radius_px * _ONE))
        cv2.circle(img, _pt(pts[0]), r, colour, thickness, cv2.LINE_AA, _SHIFT)


def _dashed_circle(img: np.ndarray, uv_px: np.ndarray, radius_px: float, colour: BGR, thickness: int) -> None:
    n_dashes = 12
    theta = np.linspace(0.0, 2 * math.pi, 4 * n_dashes + 1)
    ring = np.asarray(uv_px, float).reshape(2) + radius_px * np.column_stack([np.cos(theta), np.sin(theta)])
    for k in range(n_dashes):
        _polyline(img, ring[4 * k : 4 * k + 3], colour, thickness)


def _blend(img: np.ndarray, layer: np.ndarray, mask: np.ndarray, opacity: float) -> None:
    """``img ← (1 − opacity) img + opacity layer`` where ``mask``; in place."""
    if not mask.any():
        return
    sel = mask.astype(bool)
    mixed = cv2.addWeighted(img, 1.0 - opacity, layer, opacity, 0.0)
    img[sel] = mixed[sel]


def _text_panel(
    img: np.ndarray,
    lines: Sequence[str],
    origin_px: tuple[int, int],
    style: _Style,
    colours: Sequence[tuple[int, int, int]] | None = None,
    anchor: str = "tl",
) -> None:
    """Lines of text on a translucent dark box; ``anchor`` 'tl' or 'tr' of ``origin_px``."""
    if not lines:
        return
    fs, ft = style.font_scale, style.font_thickness
    sizes = [cv2.getTextSize(s, _FONT, fs, ft) for s in lines]
    line_h = max(h + b for (_, h), b in sizes) + style.px(3)
    pad = style.px(4)
    box_w = max(w for (w, _), _ in sizes) + 2 * pad
    box_h = line_h * len(lines) + pad
    x0, y0 = origin_px
    if anchor == "tr":
        x0 -= box_w
    h_img, w_img = img.shape[:2]
    x0 = int(np.clip(x0, 0, max(0, w_img - box_w)))
    y0 = int(np.clip(y0, 0, max(0, h_img - box_h)))
    x1, y1 = min(w_img, x0 + box_w), min(h_img, y0 + box_h)
    roi = img[y0:y1, x0:x1]
    roi[:] = (0.35 * roi + 0.65 * np.array(PANEL_BGR)).astype(img.dtype)
    for i, s in enumerate(lines):
        c = TEXT_BGR if colours is None else colours[i]
        base = (x0 + pad, y0 + pad + line_h * (i + 1) - sizes[i][1] - style.px(2))
        cv2.putText(img, s, base, _FONT, fs, c, ft, cv2.LINE_AA)


def _label(img: np.ndarray, text: str, uv_px: np.ndarray, colour: BGR, style: _Style, right: bool) -> None:
    """Short text beside ``uv_px`` (to its right or left) on a dark backing, kept in the image."""
    fs, ft = style.font_scale, style.font_thickness
    (w, h), b = cv2.getTextSize(text, _FONT, fs, ft)
    pad = style.px(3)
    u, v = (float(x) for x in np.asarray(uv_px, float).reshape(2))
    x0 = u + pad if right else u - pad - w - 2 * pad
    h_img, w_img = img.shape[:2]
    x0 = int(np.clip(x0, 0, max(0, w_img - w - 2 * pad)))
    y0 = int(np.clip(v - (h + b) / 2 - pad, 0, max(0, h_img - h - b - 2 * pad)))
    roi = img[y0 : y0 + h + b + 2 * pad, x0 : x0 + w + 2 * pad]
    roi[:] = (0.35 * roi + 0.65 * np.array(PANEL_BGR)).astype(img.dtype)
    cv2.putText(img, text, (x0 + pad, y0 + pad + h), _FONT, fs, colour, ft, cv2.LINE_AA)


def _as_bgr(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise TypeError(f"expected a uint8 image, got dtype {img.dtype}")
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if img.ndim == 3 and img.shape[2] == 3:
        return img.copy()
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    raise ValueError(f"expected an (h, w) or (h, w, 3) image, got shape {img.shape}")


# -- model geometry in pixels ------------------------------------------------------------
def _project(world: WorldModel, xyz_dw: np.ndarray) -> np.ndarray:
    """Project table points (N, 3), with points behind the camera set to NaN, (N, 2) px."""
    xyz = np.atleast_2d(np.asarray(xyz_dw, dtype=float))
    uv = world.camera.project(xyz)
    behind = world.camera.to_cam(xyz)[:, 2] <= 1e-9
    uv[behind] = np.nan
    return uv


def rod_axis_px(world: WorldModel, index: int, n: int = 20) -> np.ndarray:
    """Distorted pixels of rod ``index``'s axis (Z = 0), sampled over :data:`ROD_Y_RANGE`, (n, 2)."""
    y = np.linspace(*ROD_Y_RANGE, n)
    x = np.full(n, rod_x(index, world.ratios))
    return _project(world, np.column_stack([x, y, np.zeros(n)]))


def _ws_corners_xy(ws: Workspace) -> np.ndarray:
    """Corners (X, Y) d_w of an eq. 25 workspace, (4, 2), going round."""
    return np.array(
        [[ws.x_back, ws.y_left], [ws.x_front, ws.y_left], [ws.x_front, ws.y_right], [ws.x_back, ws.y_right]]
    )


def workspace_outline_px(world: WorldModel, ws: Workspace, n_edge: int = 8) -> np.ndarray:
    """Eq. 25 workspace on the ball-centre plane, its outline sampled along each edge, (4 n_edge, 2)."""
    corners = _ws_corners_xy(ws)
    t = np.linspace(0.0, 1.0, n_edge, endpoint=False)[:, None]
    edges = [corners[i] + t * (corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    xy = np.vstack(edges)
    return _project(world, np.column_stack([xy, np.full(len(xy), world.ball_z_dw)]))


def _alphas_of(world: WorldModel, tick: Tick | None) -> dict[str, float] | None:
    if tick is None or not tick.alphas:
        return None
    roles = [r.role for r in world.layout.controlled]
    if not all(r in tick.alphas for r in roles):
        return None
    return {r: float(tick.alphas[r]) for r in roles}


def _command_xy(world: WorldModel, cmd: RodCommand) -> np.ndarray:
    """(X, Y) d_w of the commanded foosman (all of the rod's men if none chosen), (k, 2)."""
    rod = world.layout.rod("controlled", cmd.role)
    xy = rod_men_xy(rod, float(np.clip(cmd.alpha, 0.0, 1.0)), world.ratios)
    if cmd.man is not None and 0 <= cmd.man < len(xy):
        return xy[cmd.man : cmd.man + 1]
    return xy


# -- the camera overlay -------------------------------------------------------------------
def draw_overlay(
    image_bgr: np.ndarray,
    world: WorldModel,
    tick: Tick | None = None,
    *,
    track_px: np.ndarray | None = None,
    fps: float | None = None,
    title: str | None = None,
    scale: float = 1.0,
) -> np.ndarray:
    """The camera image with the world model and one play-loop tick drawn on it.

    Parameters
    ----------
    image_bgr : (h, w, 3) uint8 (or (h, w) grey)
        The full camera frame, in the pixels ``world.camera`` projects to. Not modified.
    world : WorldModel
        Camera, ratios and workspaces to project.
    tick : runtime.tick.Tick, optional
        What the loop saw and did: ball observation (state, centre, radius, ROI), α's,
        commands, table position of the ball. Without it only the static model is drawn
        (rod axes and workspaces).
    track_px : (N, 2) float, optional
        Recent ball centres, oldest first, in full-frame px; drawn fading into the past.
    fps : float, optional
        Shown in the info box (the rate the frames are being produced or shown at).
    title : str, optional
        First line of the info box.
    scale : float
        Output size over input size (0.5 turns a 1080 × 1440 frame into 540 × 720).
        The image is resized first and the drawing done at the output resolution.

    Returns
    -------
    (round(h·scale), round(w·scale), 3) uint8
        A new image.
    """
    if not scale > 0:
        raise ValueError(f"scale must be positive, got {scale}")
    img = _as_bgr(image_bgr)
    if scale != 1.0:
        h, w = img.shape[:2]
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        interp = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
        img = cv2.resize(img, size, interpolation=interp)
    st = _Style.for_shape(img.shape)
    s = float(scale)
    alphas = _alphas_of(world, tick)

    # workspaces (eq. 25), translucent fill + outline, one colour per rod
    layer = np.zeros_like(img)
    mask = np.zeros(img.shape[:2], np.uint8)
    for ws in world.workspaces:
        pts = _finite(workspace_outline_px(world, ws) * s)
        if len(pts) < 3:
            continue
        c = ROLE_COLOURS_BGR.get(ws.role, TEXT_BGR)
        cv2.fillPoly(layer, [_fix(pts)], c, cv2.LINE_AA, _SHIFT)
        cv2.fillPoly(mask, [_fix(pts)], 255, cv2.LINE_8, _SHIFT)
    _blend(img, layer, mask, 0.28)
    for ws in world.workspaces:
        c = ROLE_COLOURS_BGR.get(ws.role, TEXT_BGR)
        _polyline(img, workspace_outline_px(world, ws) * s, c, st.px(1), closed=True)

    # rod axes: opponents thin grey, ours thicker in their role colour
    for rod in world.layout.rods:
        axis = rod_axis_px(world, rod.index) * s
        if rod.team == "controlled":
            _polyline(img, axis, (0, 0, 0), st.px(3.5))
            _polyline(img, axis, ROLE_COLOURS_BGR.get(rod.role, TEXT_BGR), st.px(2))
        else:
            _polyline(img, axis, OPPONENT_BGR, st.px(1))

    # predicted foosmen at the measured α's (blob-centroid depth, METHOD §8 Beyond)
    if alphas is not None:
        men_px = world.predict_foosmen_px(alphas) * s
        roles = [rod.role for rod in world.layout.controlled for _ in range(rod.n_men)]
        for uv, role in zip(men_px, roles, strict=True):
            _circle(img, uv, st.px(5), (0, 0, 0), st.px(3))
            _circle(img, uv, st.px(5), ROLE_COLOURS_BGR.get(role, TEXT_BGR), st.px(1.5))

    # rod commands: a diamond where the chosen foosman is told to go, and a label
    if tick is not None and tick.commands:
        for role in ROLES:
            cmd = tick.commands.get(role)
            if cmd is None:
                continue
            c = ROLE_COLOURS_BGR.get(role, TEXT_BGR)
            xy = _command_xy(world, cmd)
            target = _project(world, np.column_stack([xy, np.full(len(xy), world.blob_z_dw)])) * s
            for uv in _finite(target):
                p = (round(float(uv[0])), round(float(uv[1])))
                cv2.drawMarker(img, p, (0, 0, 0), cv2.MARKER_DIAMOND, st.px(14), st.px(3.5), cv2.LINE_AA)
                cv2.drawMarker(img, p, c, cv2.MARKER_DIAMOND, st.px(14), st.px(1.5), cv2.LINE_AA)
            text = f"{ROLE_SHORT.get(role, role)} a={cmd.alpha:.2f} {cmd.action}"
            axis = _finite(rod_axis_px(world, world.layout.rod("controlled", role).index) * s)
            if len(axis):
                # outside whichever end of the rod leaves the text more room
                # (the built-in fonts have no Greek glyphs, hence "a=" for α)
                w_img = img.shape[1]
                left, right = sorted((axis[0], axis[-1]), key=lambda e: e[0])
                if left[0] >= w_img - right[0]:
                    _label(img, text, left, c, st, right=False)
                else:
                    _label(img, text, right, c, st, right=True)

    # ROI of the tracker
    if tick is not None:
        x0, y0, w, h = (float(v) for v in tick.ball.roi_px)
        if w > 0 and h > 0:
            p0 = _pt(np.array([x0, y0]) * s)
            p1 = _pt(np.array([x0 + w - 1, y0 + h - 1]) * s)
            cv2.rectangle(img, p0, p1, ROI_BGR, st.px(1), cv2.LINE_AA, _SHIFT)

    # ball track, oldest faint and thin
    if track_px is not None:
        tr = _finite(np.asarray(track_px, float) * s)
        n = len(tr)
        state = str(tick.ball.state) if tick is not None else "tracking"
        c_new = np.array(BALL_STATE_BGR.get(state, BALL_STATE_BGR["tracking"]), float)
        for i in range(n - 1):
            f = (i + 1) / (n - 1)
            cb, cg, cr = (int(v) for v in (0.25 + 0.75 * f) * c_new)
            c_seg = (cb, cg, cr)
            _polyline(img, tr[i : i + 2], c_seg, max(1, round(st.px(2.5) * (0.4 + 0.6 * f))))

    # the ball
    if tick is not None and tick.ball.uv_px is not None:
        obs = tick.ball
        state = str(obs.state)
        c = BALL_STATE_BGR.get(state, TEXT_BGR)
        uv = np.asarray(obs.uv_px, float).reshape(2) * s
        r = max(float(obs.radius_px) * s, st.px(4))
        if obs.partial or not obs.visible:
            _dashed_circle(img, uv, r + st.px(1), (0, 0, 0), st.px(3))
            _dashed_circle(img, uv, r + st.px(1), c, st.px(1.5))
        else:
            _circle(img, uv, r + st.px(1), (0, 0, 0), st.px(3.5))
            _circle(img, uv, r + st.px(1), c, st.px(2))
        p = (round(float(uv[0])), round(float(uv[1])))
        cv2.drawMarker(img, p, c, cv2.MARKER_CROSS, st.px(6), st.px(1), cv2.LINE_AA)

    # info box
    lines: list[str] = []
    colours: list[tuple[int, int, int]] = []
    if title:
        lines.append(title)
        colours.append(TEXT_BGR)
    t_parts = []
    if tick is not None:
        t_parts.append(f"t {tick.time_s:7.3f} s")
    if fps is not None:
        t_parts.append(f"{fps:5.1f} fps")
    if t_parts:
        lines.append("  ".join(t_parts))
        colours.append(TEXT_BGR)
    if tick is not None:
        state = str(tick.ball.state) + (" partial" if tick.ball.partial else "")
        lines.append(f"ball {state}")
        colours.append(BALL_STATE_BGR.get(str(tick.ball.state), TEXT_BGR))
        if tick.ball_xy_dw is not None:
            x, y = (float(v) for v in tick.ball_xy_dw)
            lines.append(f"X {x:.3f}  Y {y:.3f} d_w")
        else:
            lines.append("X -  Y -")
        colours.append(TEXT_BGR)
        if tick.ball_v_dw_s is not None:
            vx, vy = (float(v) for v in tick.ball_v_dw_s)
            lines.append(f"v {math.hypot(vx, vy):.2f} d_w/s")
            colours.append(TEXT_BGR)
    version = tick.model_version if tick is not None else world.version
    lines.append(f"model v{version}")
    colours.append(TEXT_BGR)
    _text_panel(img, lines, (st.px(6), st.px(6)), st, colours)
    return img


# -- the top view -------------------------------------------------------------------------
@dataclass(frozen=True)
class _TopFrame:
    """Table (X, Y) d_w → top-view pixels: X along v, Y along u, signs as in the camera."""

    origin_px: np.ndarray  # pixel of (X, Y) = (0, 0)
    px_per_dw: float
    sign_x: float  # +1: X grows downwards
    sign_y: float  # +1: Y grows to the right

    def __call__(self, xy_dw: np.ndarray) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy_dw, float))
        u = self.origin_px[0] + self.sign_y * self.px_per_dw * xy[:, 1]
        v = self.origin_px[1] + self.sign_x * self.px_per_dw * xy[:, 0]
        return np.column_stack([u, v])


def _top_frame(
    world: WorldModel, size_px: tuple[int, int], margin_px: float, match_camera: bool
) -> _TopFrame:
    w, h = size_px
    d_l = world.ratios.d_l
    pad = 0.06  # d_w of border around the field
    k = min((w - 2 * margin_px) / (1.0 + 2 * pad), (h - 2 * margin_px) / (d_l + 2 * pad))
    sign_x, sign_y = 1.0, 1.0
    if match_camera:
        # which way X and Y run in the camera image, so the plan reads like the frame beside it
        p = _project(world, np.array([[d_l / 2, 0.5, 0.0], [d_l / 2 + 0.1, 0.5, 0.0], [d_l / 2, 0.6, 0.0]]))
        if np.all(np.isfinite(p)):
            dx, dy = p[1] - p[0], p[2] - p[0]
            if abs(dx[1]) >= abs(dx[0]):  # X mostly vertical in the image
                sign_x = 1.0 if dx[1] >= 0 else -1.0
                sign_y = 1.0 if dy[0] >= 0 else -1.0
    cu, cv_ = w / 2.0, h / 2.0
    origin = np.array([cu - sign_y * k * 0.5, cv_ - sign_x * k * d_l / 2])
    return _TopFrame(origin, k, sign_x, sign_y)


def top_view(
    world: WorldModel,
    tick: Tick | None = None,
    size_px: tuple[int, int] = (360, 600),
    *,
    match_camera: bool = True,
) -> np.ndarray:
    """A schematic plan of the table in table coordinates (d_w): rods, foosmen, workspaces, ball.

    ``size_px`` is (width, height), like ``Camera.image_size_px``. X runs along the image's
    height and Y along its width; with ``match_camera`` their directions follow the camera
    image so the plan can sit beside :func:`draw_overlay`'s output. Controlled foosmen are
    drawn at the tick's α's (hollow at α = 0.5 without a tick); opponents' α's are unknown,
    so only their rods are shown. Returns a new (height, width, 3) uint8 BGR image.
    """
    w, h = int(size_px[0]), int(size_px[1])
    if w < 16 or h < 16:
        raise ValueError(f"top view of {w}x{h} px is too small to draw")
    img = np.full((h, w, 3), 25, np.uint8)
    st = _Style.for_shape((h * 1.5, w * 1.5))  # a plan is usually shown small; keep lines fine
    tf = _top_frame(world, (w, h), margin_px=st.px(8), match_camera=match_camera)
    d_l = world.ratios.d_l
    k = tf.px_per_dw

    field = tf(np.array([[0.0, 0.0], [d_l, 0.0], [d_l, 1.0], [0.0, 1.0]]))
    cv2.fillPoly(img, [_fix(field)], FIELD_BGR, cv2.LINE_AA, _SHIFT)
    _polyline(img, field, (230, 230, 230), st.px(1), closed=True)
    _polyline(img, tf(np.array([[d_l / 2, 0.0], [d_l / 2, 1.0]])), (200, 200, 200), 1)

    layer = img.copy()
    for ws in world.workspaces:
        c = ROLE_COLOURS_BGR.get(ws.role, TEXT_BGR)
        quad = tf(_ws_corners_xy(ws))
        cv2.fillPoly(layer, [_fix(quad)], c, cv2.LINE_AA, _SHIFT)
    img[:] = cv2.addWeighted(img, 0.6, layer, 0.4, 0.0)

    for rod in world.layout.rods:
        x = rod_x(rod.index, world.ratios)
        axis = tf(np.array([[x, ROD_Y_RANGE[0]], [x, ROD_Y_RANGE[1]]]))
        if rod.team == "controlled":
            _polyline(img, axis, ROLE_COLOURS_BGR.get(rod.role, TEXT_BGR), st.px(2))
        else:
            _polyline(img, axis, OPPONENT_BGR, st.px(1))

    alphas = _alphas_of(world, tick)
    hollow = alphas is None
    if hollow:
        alphas = {rod.role: 0.5 for rod in world.layout.controlled}
    assert alphas is not None
    man_r = max(2.0, 0.25 * world.ratios.d_r * k * 0.35)
    for rod in world.layout.controlled:
        c = ROLE_COLOURS_BGR.get(rod.role, TEXT_BGR)
        for uv in tf(rod_men_xy(rod, alphas[rod.role], world.ratios)):
            _circle(img, uv, man_r, c, st.px(1) if hollow else -1)
            _circle(img, uv, man_r, (0, 0, 0), 1)

    if tick is not None:
        for role, cmd in tick.commands.items():
            if role not in ROLE_COLOURS_BGR:
                continue
            for uv in tf(_command_xy(world, cmd)):
                p = (round(float(uv[0])), round(float(uv[1])))
                cv2.drawMarker(img, p, (255, 255, 255), cv2.MARKER_DIAMOND, st.px(10), 1, cv2.LINE_AA)
        if tick.ball_xy_dw is not None:
            xy = np.asarray(tick.ball_xy_dw, float).reshape(1, 2)
            uv = tf(xy)[0]
            c = BALL_STATE_BGR.get(str(tick.ball.state), TEXT_BGR)
            r = max(3.0, world.ball_radius_dw * k)
            if tick.ball_v_dw_s is not None:
                # where the ball will be in 0.2 s, as an arrow
                end = tf(xy + 0.2 * np.asarray(tick.ball_v_dw_s, float).reshape(1, 2))[0]
                if np.all(np.isfinite(end)):
                    cv2.arrowedLine(img, _pt(uv), _pt(end), c, st.px(1), cv2.LINE_AA, _SHIFT, 0.25)
            _circle(img, uv, r, c, -1)
            _circle(img, uv, r, (0, 0, 0), 1)
        lines = [f"t {tick.time_s:.3f} s  v{tick.model_version}"]
    else:
        lines = [f"model v{world.version}"]
    _text_panel(img, lines, (st.px(4), st.px(4)), st)
    return img


def side_by_side(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a`` and ``b`` next to each other, ``b`` resized (aspect kept) to ``a``'s height.

    Grey images are turned into BGR. Returns a new (h_a, w_a + w_b', 3) uint8 image.
    """
    a3, b3 = _as_bgr(a), _as_bgr(b)
    h = a3.shape[0]
    if b3.shape[0] != h:
        w = max(1, round(b3.shape[1] * h / b3.shape[0]))
        interp = cv2.INTER_AREA if b3.shape[0] > h else cv2.INTER_LINEAR
        b3 = cv2.resize(b3, (w, h), interpolation=interp)
    return np.hstack([a3, b3])


# -- video --------------------------------------------------------------------------------
def _even(n: int) -> int:
    return max(2, n - (n % 2))


class VideoWriter(Closing):
    """BGR frames → H.264 MP4 (yuv420p) through imageio-ffmpeg's bundled ffmpeg.

    ``size`` is (width, height); without it the first frame decides. Both are rounded
    down to even numbers (yuv420p needs them), and every frame is resized to that size.
    If imageio-ffmpeg cannot start, frames go to an MJPG ``.avi`` next to ``path``
    through OpenCV instead, with a :class:`RuntimeWarning`; ``.path`` says where.

    >>> with VideoWriter("/tmp/run.mp4", fps=30) as out:   # doctest: +SKIP
    ...     out.write(frame_bgr)
    """

    def __init__(self, path: str | Path, fps: float = 30, size: tuple[int, int] | None = None) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.path = Path(path)
        self.fps = float(fps)
        self.size: tuple[int, int] | None = None if size is None else (_even(size[0]), _even(size[1]))
        self.frames = 0
        self.backend: str | None = None  # "imageio-ffmpeg" or "cv2-mjpg" once opened
        self._gen = None
        self._cv: cv2.VideoWriter | None = None
        self._closed = False

    # -- writing --------------------------------------------------------------------------
    def _open(self) -> None:
        assert self.size is not None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            import imageio_ffmpeg

            gen = imageio_ffmpeg.write_frames(
                str(self.path),
                self.size,
                fps=self.fps,
                codec="libx264",
                pix_fmt_in="rgb24",
                pix_fmt_out="yuv420p",
                quality=7,
                macro_block_size=2,
                ffmpeg_log_level="error",
            )
            gen.send(None)  # starts ffmpeg; raises here if it cannot
            self._gen = gen
            self.backend = "imageio-ffmpeg"
        except Exception as exc:  # noqa: BLE001 - any failure of the optional backend means fall back
            avi = self.path.with_suffix(".avi")
            warnings.warn(
                f"imageio-ffmpeg could not write {self.path} ({exc!r}); "
                f"writing MJPG to {avi} with OpenCV instead",
                RuntimeWarning,
                stacklevel=3,
            )
            cv = cv2.VideoWriter(str(avi), cv2.VideoWriter.fourcc(*"MJPG"), self.fps, self.size)
            if not cv.isOpened():
                raise RuntimeError(f"neither imageio-ffmpeg nor OpenCV could open a video at {avi}") from exc
            self._cv = cv
            self.path = avi
            self.backend = "cv2-mjpg"

    def write(self, image_bgr: np.ndarray) -> None:
        """Append one frame ((h, w, 3) or (h, w) uint8 BGR); resized to the video's size."""
        if self._closed:
            raise RuntimeError(f"video {self.path} is closed")
        img = _as_bgr(image_bgr)
        if self.size is None:
            self.size = (_even(img.shape[1]), _even(img.shape[0]))
        if self._gen is None and self._cv is None:
            self._open()
        w, h = self.size
        if img.shape[:2] != (h, w):
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        if self._gen is not None:
            rgb = np.ascontiguousarray(img[:, :, ::-1])
            self._gen.send(rgb.tobytes())
        else:
            assert self._cv is not None
            self._cv.write(img)
        self.frames += 1

    def close(self) -> None:
        """Finish the file; safe to call twice. A video with no frames writes nothing."""
        if self._closed:
            return
        self._closed = True
        if self._gen is not None:
            self._gen.close()
            self._gen = None
        if self._cv is not None:
            self._cv.release()
            self._cv = None
        log.debug("wrote %d frames to %s (%s)", self.frames, self.path, self.backend)


__all__ = [
    "ROLE_COLOURS_BGR",
    "BALL_STATE_BGR",
    "VideoWriter",
    "draw_overlay",
    "rod_axis_px",
    "side_by_side",
    "top_view",
    "workspace_outline_px",
]
