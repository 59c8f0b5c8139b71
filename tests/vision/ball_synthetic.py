"""Synthetic camera images of a football table, for ball-vision tests and benchmarks.

Not a simulator (that is :mod:`foosworld.sim`): a fast, dependency-free painter that
projects a flat field with white markings (border, centre line, centre circle, centre
spot, goal boxes), rods, foosmen seen from above (ellipses in two team colours) and a
shaded ball through a :class:`~foosworld.camera.Camera` (pose and barrel distortion,
METHOD §4), then adds uneven light and sensor noise. Everything is seeded
(``rng: np.random.Generator``), so the same arguments give the same pixels.

The ball is drawn as the true silhouette of a sphere: the circle where the viewing cone
touches the ball, sampled in 3-D and projected through the lens, so its outline carries
perspective and distortion. The reported truth is the projection of the ball's centre,
which is what :meth:`foosworld.world.WorldModel.ball_xy` expects.

Coordinates: table frame of METHOD §3 (units of ``d_w``); pixels ``uv_px`` in OpenCV's
convention (pixel centres at integers).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from foosworld.camera import Camera, look_at
from foosworld.interfaces import Frame, FrameError
from foosworld.topology import DEFAULT_LAYOUT, Layout, TopologyRatios, rod_men_xy

EUTAFT_STROKES = {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}


def hex_bgr(color: str) -> tuple[int, int, int]:
    """'#rrggbb' → (b, g, r) uint8 values."""
    r, g, b = (int(color[i : i + 2], 16) for i in (1, 3, 5))
    return (b, g, r)


@dataclass(frozen=True)
class SyntheticTable:
    """What to paint: geometry in ``d_w``, colours as '#rrggbb'.

    ``alphas`` are the rod positions (role → α) for both teams; the opponent mirrors ours.
    """

    ratios: TopologyRatios = field(
        default_factory=lambda: TopologyRatios.from_strokes(EUTAFT_STROKES, d_l=1.64)
    )
    layout: Layout = field(default_factory=lambda: DEFAULT_LAYOUT)
    ball_radius_dw: float = 0.0234  # 3 cm ball on a 64 cm table
    field_color: str = "#2e7d32"
    line_color: str = "#f2f2f2"
    wall_color: str = "#4e342e"
    rod_color: str = "#5a5a5a"
    team_colors: tuple[str, str] = ("#c62828", "#1565c0")
    ball_color: str = "#fafafa"
    line_width_dw: float = 0.016
    centre_circle_radius_dw: float = 0.16
    centre_spot_radius_dw: float = 0.014
    field_margin_x_dw: float = 0.10  # field beyond the keeper rods (X)
    man_half_axes_dw: tuple[float, float] = (0.016, 0.024)  # (X, Y) of a foosman from above
    rod_radius_dw: float = 0.0125
    alphas: dict[str, float] = field(
        default_factory=lambda: {"keeper": 0.5, "defence": 0.3, "midfield": 0.6, "attack": 0.4}
    )
    draw_rods: bool = True

    @property
    def field_z_dw(self) -> float:
        return self.ratios.d_h

    @property
    def ball_z_dw(self) -> float:
        """Height of the ball's centre (METHOD §3, Beyond)."""
        return self.ratios.d_h - self.ball_radius_dw

    @property
    def centre_xy_dw(self) -> np.ndarray:
        return np.array([0.5 * self.ratios.d_l, 0.5])

    def field_rect_dw(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the playing field."""
        m = self.field_margin_x_dw
        return (-m, 0.0, self.ratios.d_l + m, 1.0)

    def men_xy_dw(self) -> list[tuple[int, np.ndarray]]:
        """[(team index 0/1, (n, 2) foosmen XY)] for every rod."""
        out = []
        for rod in self.layout.rods:
            team = 0 if rod.team == "controlled" else 1
            out.append((team, rod_men_xy(rod, self.alphas[rod.role], self.ratios)))
        return out


def default_camera(
    pose: str = "top", image_size_px: tuple[int, int] = (640, 480), lam_at_1440: float = -153e-9
) -> Camera:
    """A few test poses over a d_l = 1.64 table: 'top' (perpendicular), 'oblique', 'side'.

    ``lam_at_1440`` is the division-model λ for a 1440 px wide image; it is rescaled to the
    requested size so the relative barrel distortion stays the same (METHOD §4).
    """
    w, h = image_size_px
    f = 0.8 * max(w, h)
    lam = lam_at_1440 * (1440.0 / max(w, h)) ** 2
    centre = np.array([0.82, 0.5, 0.117])
    # Landscape: the table's long axis (X) across the image; portrait: along it.
    up = np.array([0.0, -1.0, 0.0]) if w >= h else np.array([1.0, 0.0, 0.0])
    if pose == "top":
        eye = centre + np.array([0.0, 0.0, -1.75])
    elif pose == "oblique":
        eye = centre + np.array([0.0, 0.75, -1.55])
    elif pose == "side":
        eye = centre + np.array([-0.55, 0.45, -1.45])
        up = up + np.array([0.3, 0.0, 0.0]) if w >= h else up + np.array([0.0, 0.3, 0.0])
    else:
        raise ValueError(f"unknown pose {pose!r}; use 'top', 'oblique' or 'side'")
    rvec, tvec = look_at(eye, centre, up)
    return Camera(f, (0.5 * (w - 1), 0.5 * (h - 1)), lam, rvec, tvec, (w, h))


def _project_poly(cam: Camera, xy_dw: np.ndarray, z_dw: float) -> np.ndarray:
    xyz = np.column_stack([xy_dw, np.full(len(xy_dw), z_dw)])
    return cam.project(xyz)


def _rect_outline(x0: float, y0: float, x1: float, y1: float, n: int = 40) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    return np.vstack(
        [
            np.column_stack([x0 + (x1 - x0) * t, np.full(n, y0)]),
            np.column_stack([np.full(n, x1), y0 + (y1 - y0) * t]),
            np.column_stack([x1 - (x1 - x0) * t, np.full(n, y1)]),
            np.column_stack([np.full(n, x0), y1 - (y1 - y0) * t]),
        ]
    )


def _circle_outline(c: np.ndarray, r: float, n: int = 96) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)])


_SS_BITS = 4  # fillPoly sub-pixel bits


def _fill(img: np.ndarray, uv_px: np.ndarray, color: Sequence[float]) -> None:
    """Anti-aliased polygon fill with sub-pixel vertices."""
    pts = np.round(uv_px[np.all(np.isfinite(uv_px), axis=1)] * (1 << _SS_BITS)).astype(np.int32)
    if len(pts) >= 3:
        cv2.fillPoly(img, [pts], tuple(float(c) for c in color), cv2.LINE_AA, _SS_BITS)


def ball_silhouette_px(cam: Camera, centre_xyz_dw: np.ndarray, radius_dw: float, n: int = 64) -> np.ndarray:
    """Outline of a sphere's image, (n, 2) distorted px: the projected tangent circle."""
    c = np.asarray(centre_xyz_dw, dtype=float)
    e = cam.position
    d_vec = c - e
    d = float(np.linalg.norm(d_vec))
    u = d_vec / d
    c_t = c - (radius_dw**2 / d) * u  # centre of the circle of tangency
    rho = radius_dw * np.sqrt(max(1.0 - (radius_dw / d) ** 2, 0.0))
    a = np.cross(u, [0.0, 0.0, 1.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(u, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    pts = c_t + rho * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)
    return cam.project(pts)


@dataclass
class SyntheticRenderer:
    """Paints a :class:`SyntheticTable` seen by a :class:`Camera`.

    The static scene (field, markings, light falloff, background noise) is painted once;
    :meth:`render` adds the ball, repaints rods and foosmen over it (they are above the
    field, so they hide the ball) and adds fresh noise near the ball.
    """

    camera: Camera
    table: SyntheticTable = field(default_factory=SyntheticTable)
    noise_sigma: float = 3.0
    light_gradient: float = 0.25  # relative brightness change across the image
    light_dir: tuple[float, float, float] = (-0.4, -0.5, -0.77)  # image axes; −z to the camera
    seed: int = 0
    extra_occluders: list[tuple[np.ndarray, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.seed)
        w, h = self.camera.image_size_px
        t, cam = self.table, self.camera
        z = t.field_z_dw
        img = np.zeros((h, w, 3), np.float32)
        img[:] = hex_bgr(t.wall_color)
        x0, y0, x1, y1 = t.field_rect_dw()
        _fill(img, _project_poly(cam, _rect_outline(x0, y0, x1, y1), z), hex_bgr(t.field_color))
        line = hex_bgr(t.line_color)
        lw = t.line_width_dw
        field_c = hex_bgr(t.field_color)
        # Border line just inside the field, as an outline band.
        band_o = _rect_outline(x0 + 0.02, y0 + 0.02, x1 - 0.02, y1 - 0.02)
        band_i = _rect_outline(x0 + 0.02 + lw, y0 + 0.02 + lw, x1 - 0.02 - lw, y1 - 0.02 - lw)
        _fill(img, _project_poly(cam, band_o, z), line)
        _fill(img, _project_poly(cam, band_i, z), field_c)
        # Goal boxes in front of both goals.
        for gx0, gx1 in ((x0 + 0.02, x0 + 0.02 + 0.18), (x1 - 0.02 - 0.18, x1 - 0.02)):
            _fill(img, _project_poly(cam, _rect_outline(gx0, 0.3, gx1, 0.7), z), line)
            _fill(
                img,
                _project_poly(
                    cam,
                    _rect_outline(
                        gx0 + (lw if gx0 > x0 + 0.05 else 0.0),
                        0.3 + lw,
                        gx1 - (lw if gx1 < x1 - 0.05 else 0.0),
                        0.7 - lw,
                    ),
                    z,
                ),
                field_c,
            )
        c = t.centre_xy_dw
        _fill(img, _project_poly(cam, _circle_outline(c, t.centre_circle_radius_dw + lw / 2), z), line)
        _fill(img, _project_poly(cam, _circle_outline(c, t.centre_circle_radius_dw - lw / 2), z), field_c)
        _fill(
            img,
            _project_poly(cam, _rect_outline(c[0] - lw / 2, y0 + 0.02, c[0] + lw / 2, y1 - 0.02), z),
            line,
        )
        _fill(img, _project_poly(cam, _circle_outline(c, t.centre_spot_radius_dw, 48), z), line)
        # Uneven light: a smooth multiplicative ramp across the image.
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        gain = 1.0 + self.light_gradient * (0.5 - (0.6 * xx / w + 0.4 * yy / h))
        self._gain = gain
        img *= gain[..., None]
        self._field = img  # float, no noise, no foreground
        # Foreground (rods, foosmen): painted on a layer with its own coverage.
        fg = np.zeros((h, w, 3), np.float32)
        cov = np.zeros((h, w), np.float32)
        self._paint_foreground(fg, cov)
        self._fg = fg * gain[..., None]
        self._cov = cov
        base = self._field * (1.0 - cov[..., None]) + self._fg
        noise = rng.normal(0.0, self.noise_sigma, size=base.shape).astype(np.float32)
        self._base_noisy = np.clip(base + noise, 0, 255).astype(np.uint8)
        self._rng = rng

    def _paint_foreground(self, fg: np.ndarray, cov: np.ndarray) -> None:
        t, cam = self.table, self.camera
        if t.draw_rods:
            for rod in t.layout.rods:
                x = rod.index * t.ratios.d_r
                r = t.rod_radius_dw
                outline = _rect_outline(x - r, -0.15, x + r, 1.15, 80)
                _fill(fg, _project_poly(cam, outline, 0.0), hex_bgr(t.rod_color))
                _fill(cov, _project_poly(cam, outline, 0.0), (1.0,))
        ax, ay = t.man_half_axes_dw
        z_blob = 0.25 * t.ratios.d_r
        for team, xy in t.men_xy_dw():
            color = hex_bgr(t.team_colors[team])
            for p in xy:
                a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
                pts = np.column_stack([p[0] + ax * np.cos(a), p[1] + ay * np.sin(a)])
                uv = _project_poly(cam, pts, z_blob)
                _fill(fg, uv, (0, 0, 0))  # replace rod colour under the man
                _fill(fg, uv, color)
                _fill(cov, uv, (1.0,))
        for outline_xyz, occluder_hex in self.extra_occluders:
            uv = cam.project(outline_xyz)
            _fill(fg, uv, (0, 0, 0))
            _fill(fg, uv, hex_bgr(occluder_hex))
            _fill(cov, uv, (1.0,))

    # -- frames ----------------------------------------------------------------------
    @property
    def background_bgr(self) -> np.ndarray:
        """The scene without a ball, (h, w, 3) uint8 (with its fixed noise)."""
        return self._base_noisy

    def ball_px(self, xy_dw: np.ndarray) -> np.ndarray:
        """Truth: the projection of the ball centre at table (X, Y), (2,) px."""
        xyz = np.array([xy_dw[0], xy_dw[1], self.table.ball_z_dw])
        return self.camera.project(xyz[None])[0]

    def ball_radius_px(self, xy_dw: np.ndarray) -> float:
        """Mean radius of the ball's silhouette at (X, Y), px."""
        xyz = np.array([xy_dw[0], xy_dw[1], self.table.ball_z_dw])
        sil = ball_silhouette_px(self.camera, xyz, self.table.ball_radius_dw)
        return float(np.mean(np.linalg.norm(sil - sil.mean(axis=0), axis=1)))

    def ball_visibility(self, xy_dw: np.ndarray) -> float:
        """Fraction of the ball's silhouette at (X, Y) not hidden by rods or foosmen."""
        xyz = np.array([xy_dw[0], xy_dw[1], self.table.ball_z_dw])
        sil = ball_silhouette_px(self.camera, xyz, self.table.ball_radius_dw)
        h, w = self._cov.shape
        m = np.zeros((h, w), np.float32)
        _fill(m, sil, (1.0,))
        total = float(m.sum())
        return 0.0 if total == 0 else float((m * (1.0 - self._cov)).sum() / total)

    def team_colour_hex(self) -> tuple[str, str]:
        return self.table.team_colors

    def field_polygon_px(self) -> np.ndarray:
        """Outline of the playing field on the image, (N, 2) px."""
        x0, y0, x1, y1 = self.table.field_rect_dw()
        return _project_poly(self.camera, _rect_outline(x0, y0, x1, y1, 10), self.table.field_z_dw)

    def render(self, ball_xy_dw: np.ndarray | None) -> np.ndarray:
        """Full frame (h, w, 3) uint8 BGR with the ball at table (X, Y) (None: no ball)."""
        img = self._base_noisy.copy()
        if ball_xy_dw is None:
            return img
        t, cam = self.table, self.camera
        xyz = np.array([ball_xy_dw[0], ball_xy_dw[1], t.ball_z_dw])
        sil = ball_silhouette_px(cam, xyz, t.ball_radius_dw)
        c_px = sil.mean(axis=0)
        r_px = float(np.mean(np.linalg.norm(sil - c_px, axis=1)))
        h, w = img.shape[:2]
        m = int(np.ceil(r_px * 2.5)) + 3
        u0, v0 = int(np.floor(c_px[0])) - m, int(np.floor(c_px[1])) - m
        u1, v1 = u0 + 2 * m + 1, v0 + 2 * m + 1
        cu0, cv0, cu1, cv1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
        if cu0 >= cu1 or cv0 >= cv1:
            return img
        ww, hh = cu1 - cu0, cv1 - cv0
        alpha = np.zeros((hh, ww), np.float32)
        _fill(alpha, sil - [cu0, cv0], (1.0,))
        yy, xx = np.mgrid[cv0:cv1, cu0:cu1].astype(np.float32)
        qx, qy = (xx - c_px[0]) / r_px, (yy - c_px[1]) / r_px
        q2 = np.clip(qx * qx + qy * qy, 0.0, 1.0)
        nz = -np.sqrt(1.0 - q2)
        L = np.asarray(self.light_dir, np.float32)
        L = L / np.linalg.norm(L)
        diffuse = np.clip(qx * L[0] + qy * L[1] + nz * L[2], 0.0, 1.0)  # n · L
        # Blinn highlight towards the camera (view vector (0, 0, −1)).
        H = L + np.array([0.0, 0.0, -1.0], np.float32)
        H /= np.linalg.norm(H)
        spec = np.clip(qx * H[0] + qy * H[1] + nz * H[2], 0.0, 1.0) ** 30
        shade = 0.55 + 0.45 * diffuse
        ball = np.asarray(hex_bgr(t.ball_color), np.float32)
        col = ball[None, None, :] * shade[..., None] + 60.0 * spec[..., None]
        col *= self._gain[cv0:cv1, cu0:cu1, None]
        under = self._field[cv0:cv1, cu0:cu1]
        comp = under * (1.0 - alpha[..., None]) + col * alpha[..., None]
        cov = self._cov[cv0:cv1, cu0:cu1, None]
        comp = comp * (1.0 - cov) + self._fg[cv0:cv1, cu0:cu1]
        comp += self._rng.normal(0.0, self.noise_sigma, size=comp.shape).astype(np.float32)
        img[cv0:cv1, cu0:cu1] = np.clip(comp, 0, 255).astype(np.uint8)
        return img


class ListFrameSource:
    """A :class:`~foosworld.interfaces.FrameSource` over a list of images (a fake camera).

    Each :meth:`grab` / :meth:`grab_roi` returns the next image, stamped at
    ``index × period_s``. ``None`` entries raise :class:`FrameError` (an unreadable frame).
    After the last image the source keeps returning it.
    """

    def __init__(self, images: Sequence[np.ndarray | None], period_s: float = 0.01) -> None:
        self.images = list(images)
        self.period_s = period_s
        self.index = 0
        first = next(im for im in self.images if im is not None)
        self._size = (first.shape[1], first.shape[0])
        self.rois: list[tuple[int, int, int, int]] = []

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self._size

    def _next(self) -> tuple[np.ndarray | None, int]:
        i = min(self.index, len(self.images) - 1)
        self.index += 1
        return self.images[i], i

    def grab(self) -> Frame:
        im, i = self._next()
        if im is None:
            raise FrameError(f"frame {i} unreadable")
        h, w = im.shape[:2]
        return Frame(im, i * self.period_s, (0, 0, w, h), i)

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        im, i = self._next()
        if im is None:
            raise FrameError(f"frame {i} unreadable")
        H, W = im.shape[:2]
        xa, ya = max(0, int(x0)), max(0, int(y0))
        xb, yb = min(W, int(x0) + int(w)), min(H, int(y0) + int(h))
        self.rois.append((xa, ya, xb - xa, yb - ya))
        return Frame(im[ya:yb, xa:xb], i * self.period_s, (xa, ya, xb - xa, yb - ya), i)
