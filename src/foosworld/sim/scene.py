"""The MuJoCo scene of a football table, generated from a :class:`TableProfile`.

Frames. The table frame of METHOD §3 (X across the rods, Y along them, Z from the rod
plane towards the field, lengths in ``d_w``) maps to MuJoCo's world (metres, z up) by
the proper rotation of 180° about X::

    p_mj = TABLE2MJ @ p_table * d_w_m,   TABLE2MJ = diag(1, −1, −1)

so gravity (−z) points to the table's +Z and a camera above the table has table Z < 0.

Per-pixel labels (:attr:`Scene.geom_label`): 0 table/background, 1..11 the controlled
foosmen in METHOD §3 order (keeper, 2 defenders, 5 midfielders, 3 attackers), 12..22
the opponent foosmen (rods in X order, men in their α order), 23 the ball, 24 + i rod i,
:data:`LABEL_MARKER0` + k test marker k. (For a custom layout the counts shift; use the
attributes, not the numbers.)
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import numpy as np

from foosworld.jsonio import fields_dict
from foosworld.sim.profiles import TableProfile, hex_to_rgb
from foosworld.topology import ROLES, RodSpec, men_y

TABLE2MJ = np.diag([1.0, -1.0, -1.0])
"""Rotation table frame → MuJoCo world (apply, then multiply by ``d_w_m``)."""

LABEL_BACKGROUND = 0
LABEL_ROD0 = 24
LABEL_MARKER0 = 40

LIGHTS = ("bright", "dim", "uneven", "warm", "cool", "spot", "shadows")
"""Named lights: ``bright`` (even, from above) and ``dim`` (one weak off-centre lamp) as
always; ``uneven`` (two unequal lamps), ``warm``/``cool`` (tinted), ``spot`` (one narrow
spot) and ``shadows`` (a low sun whose shadows fall on the field). Any other light is a
:class:`LightSpec`."""

# Geometry not fixed by the invariants, in units of d_w (scaled from a 64 cm table).
WALL_THICKNESS_DW = 0.03
WALL_TOP_Z_DW = -0.035  # wall tops a little above the rod plane
ROD_RADIUS_DW = 0.0125  # a 16 mm rod on a 64 cm table
ROD_OVERHANG_DW = 0.08  # rod length beyond each side wall at either end of its stroke
FOOT_CLEARANCE_DW = 0.004  # an upright foosman just clears the field (invariant 7)
CABINET_DEPTH_DW = 0.28
FLOOR_BELOW_FIELD_M = 0.8
MARKER_RADIUS_DW = 0.01


@dataclass(frozen=True)
class Lamp:
    """One light, placed relative to the table centre (table frame, d_w; above the table Z < 0)."""

    offset_dw: tuple[float, float, float]
    diffuse: tuple[float, float, float]
    cutoff_deg: float | None = None  # None: directional, shining at the table centre
    exponent: float = 2.0
    castshadow: bool = False


@dataclass(frozen=True)
class LightSpec:
    """Ambient light and lamps; see :data:`LIGHTS` for the named ones."""

    ambient: tuple[float, float, float]
    lamps: tuple[Lamp, ...]
    name: str = "custom"

    @property
    def shadows(self) -> bool:
        return any(lamp.castshadow for lamp in self.lamps)

    def as_dict(self) -> dict[str, object]:
        return fields_dict(self)


NAMED_LIGHTS: dict[str, LightSpec] = {
    "uneven": LightSpec(
        (0.2, 0.2, 0.2),
        (
            Lamp((0.5, -0.6, -2.2), (0.65, 0.65, 0.62), 70.0, 3.0),
            Lamp((-0.9, 0.9, -1.8), (0.25, 0.25, 0.25), 60.0),
        ),
        "uneven",
    ),
    "warm": LightSpec((0.32, 0.27, 0.2), (Lamp((0.0, 0.0, -3.0), (0.7, 0.58, 0.4)),), "warm"),
    "cool": LightSpec((0.26, 0.3, 0.36), (Lamp((0.0, 0.0, -3.0), (0.5, 0.58, 0.7)),), "cool"),
    "spot": LightSpec((0.1, 0.1, 0.1), (Lamp((0.3, 0.2, -2.4), (0.9, 0.9, 0.85), 32.0, 8.0),), "spot"),
    "shadows": LightSpec(
        (0.3, 0.3, 0.3), (Lamp((0.9, 0.7, -2.2), (0.65, 0.65, 0.62), 50.0, 1.0, castshadow=True),), "shadows"
    ),
}


@dataclass(frozen=True)
class People:
    """Players' hands and arms: on the handles of some rods, and one arm reaching over the table.

    Arms move: a held hand follows its rod, a reaching arm sways over the field
    (:meth:`foosworld.sim.table.SimTable.render` places them at every frame).
    """

    skin: str  # '#rrggbb'
    sleeve: str
    held_rods: tuple[int, ...] = ()  # rod indices whose handle a hand holds
    reach: bool = False
    reach_from: str = "near"  # "near" (Y < 0 side) or "far"
    sway_hz: float = 0.4

    def as_dict(self) -> dict[str, object]:
        return fields_dict(self)


def light_spec(light: str | LightSpec) -> LightSpec | None:
    """The :class:`LightSpec` of a light (None for ``bright`` and ``dim``, built as before)."""
    if isinstance(light, LightSpec):
        return light
    if light not in LIGHTS:
        raise ValueError(f"unknown light {light!r}: use one of {', '.join(LIGHTS)}")
    return NAMED_LIGHTS.get(light)


def table_to_mj(xyz_dw: np.ndarray, d_w_m: float) -> np.ndarray:
    """Table points (..., 3) in d_w → MuJoCo world (..., 3) in m."""
    return np.asarray(xyz_dw, dtype=float) @ TABLE2MJ.T * d_w_m


def mj_to_table(xyz_m: np.ndarray, d_w_m: float) -> np.ndarray:
    """MuJoCo world (..., 3) in m → table points (..., 3) in d_w."""
    return np.asarray(xyz_m, dtype=float) @ TABLE2MJ / d_w_m


@dataclass(frozen=True)
class RodInfo:
    """One rod in the built scene: joint ranges in metres and radians."""

    spec: RodSpec
    x_dw: float
    stroke_dw: float
    spacing_dw: float
    slide_joint: str
    hinge_joint: str
    first_label: int  # label of its foosman 0


@dataclass(frozen=True)
class Scene:
    """An MJCF model of one table plus what is needed to read labels and joints back."""

    xml: str
    assets: dict[str, bytes]
    profile: TableProfile
    rods: tuple[RodInfo, ...]
    geom_names_labels: dict[str, int]
    n_controlled_men: int
    n_opponent_men: int
    n_markers: int
    light: str | LightSpec
    table_corners_dw: np.ndarray = field(repr=False)  # (8, 3): cabinet top and field corners
    people: People | None = None
    arm_bodies: tuple[tuple[str, int, float, float, float], ...] = ()  # (body, rod or -1, X, Y, sign)
    shadows: bool = False

    @property
    def label_ball(self) -> int:
        return self.n_controlled_men + self.n_opponent_men + 1

    @property
    def n_labels(self) -> int:
        return LABEL_MARKER0 + max(self.n_markers, 1)


def table_corners_dw(profile: TableProfile) -> np.ndarray:
    """Corners of the table, (8, 3) in d_w: the outer wall tops, then the field's corners."""
    r = profile.ratios
    foot, t = profile.foot_width_dw, WALL_THICKNESS_DW
    fx0, fx1 = -r.d_r / 2, r.d_l + r.d_r / 2
    fy0, fy1 = -foot / 2, 1 + foot / 2
    return np.array(
        [[xx, yy, WALL_TOP_Z_DW] for xx in (fx0 - t, fx1 + t) for yy in (fy0 - t, fy1 + t)]
        + [[xx, yy, r.d_h] for xx in (fx0, fx1) for yy in (fy0, fy1)]
    )


def _fmt(v: np.ndarray | list[float] | tuple[float, ...]) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _rgba(hex_color: str, alpha: float = 1.0) -> str:
    return _fmt((*hex_to_rgb(hex_color), alpha))


def field_texture(profile: TableProfile, px_per_dw: float = 900.0) -> np.ndarray:
    """The field's texture: field colour with white markings, (H, W, 3) uint8 RGB.

    Rows run along table Y (row 0 at Y = −foot/2), columns along X (column 0 at
    X = −d_r/2), matching the plane geom's texture coordinates.
    """
    r = profile.ratios
    d_r, d_l, foot = r.d_r, r.d_l, profile.foot_width_dw
    x0, x1 = -d_r / 2, d_l + d_r / 2
    y0, y1 = -foot / 2, 1 + foot / 2
    w_px = int(round((x1 - x0) * px_per_dw))
    h_px = int(round((y1 - y0) * px_per_dw))
    xs = x0 + (np.arange(w_px) + 0.5) / px_per_dw
    ys = y0 + (np.arange(h_px) + 0.5) / px_per_dw
    X, Y = np.meshgrid(xs, ys)
    lw = 0.009  # line width, d_w
    cx, cy = d_l / 2, 0.5
    m = np.zeros(X.shape, bool)
    m |= np.abs(X - cx) < lw / 2  # centre line
    rad = np.hypot(X - cx, Y - cy)
    m |= np.abs(rad - 0.16) < lw / 2  # centre circle
    m |= rad < 0.018  # centre spot
    inset = 0.025  # boundary line just inside the walls
    bx0, bx1, by0, by1 = x0 + inset, x1 - inset, y0 + inset, y1 - inset
    inside = (X > bx0 - lw / 2) & (X < bx1 + lw / 2) & (Y > by0 - lw / 2) & (Y < by1 + lw / 2)
    on_box = (np.abs(X - bx0) < lw / 2) | (np.abs(X - bx1) < lw / 2)
    on_box |= (np.abs(Y - by0) < lw / 2) | (np.abs(Y - by1) < lw / 2)
    m |= inside & on_box
    goal_w = r.s_k + foot
    for half_w, depth in ((goal_w / 2 + 0.06, 0.11), (goal_w / 2 + 0.17, 0.27)):  # goal, penalty areas
        for edge, sign in ((bx0, 1.0), (bx1, -1.0)):
            xin = edge + sign * depth
            lo, hi = min(edge, xin), max(edge, xin)
            in_x = (X >= lo - lw / 2) & (X <= hi + lw / 2)
            in_y = np.abs(Y - cy) <= half_w + lw / 2
            m |= in_x & (np.abs(np.abs(Y - cy) - half_w) < lw / 2)
            m |= in_y & (np.abs(X - xin) < lw / 2)
    for edge, sign in ((bx0, 1.0), (bx1, -1.0)):  # penalty spots
        m |= np.hypot(X - (edge + sign * 0.2), Y - cy) < 0.008
    base = np.array(hex_to_rgb(profile.colors["field"])) * 255.0
    img = np.empty(X.shape + (3,), np.float64)
    img[...] = base
    # A faint felt-like variation so the field is not a flat colour (fixed seed: part of the table).
    tex_rng = np.random.default_rng(12345)
    img *= 1.0 + 0.03 * tex_rng.standard_normal(X.shape)[..., None]
    img[m] = (235.0, 235.0, 230.0)
    return np.clip(img, 0, 255).astype(np.uint8)


def _png_bytes(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover
        raise RuntimeError("could not encode the field texture")
    return io.BytesIO(buf.tobytes()).getvalue()


class _Xml:
    """A tiny accumulator for geoms in table coordinates (d_w) written in MuJoCo metres."""

    def __init__(self, d_w_m: float) -> None:
        self.d = d_w_m
        self.lines: list[str] = []

    def p(self, xyz_dw: tuple[float, float, float] | np.ndarray) -> str:
        return _fmt(table_to_mj(np.asarray(xyz_dw, float), self.d))

    def box(self, name: str, lo_dw: tuple[float, ...], hi_dw: tuple[float, ...], extra: str) -> str:
        """Axis-aligned box between two table corners."""
        lo, hi = np.asarray(lo_dw, float), np.asarray(hi_dw, float)
        centre = (lo + hi) / 2
        half = np.abs(hi - lo) / 2 * self.d
        return f'<geom name="{name}" type="box" pos="{self.p(centre)}" size="{_fmt(half)}" {extra}/>'


def build_scene(
    profile: TableProfile,
    light: str | LightSpec = "bright",
    n_markers: int = 0,
    offscreen_px: tuple[int, int] = (2048, 2048),
    people: People | None = None,
) -> Scene:
    """MJCF (metres, z up) and assets of ``profile``'s table; see the module docstring.

    ``n_markers`` adds small mocap spheres (label ``LABEL_MARKER0 + k``) that tests
    place at known table points. ``offscreen_px`` is the initial off-screen buffer.
    ``people`` adds hands and arms (label 0, scenery).
    """
    spec_light = light_spec(light)
    r = profile.ratios
    d = profile.d_w_m
    x = _Xml(d)
    d_r, d_l, d_h = r.d_r, r.d_l, r.d_h
    foot = profile.foot_width_dw
    r_b = profile.ball_radius_dw
    t = WALL_THICKNESS_DW
    fx0, fx1 = -d_r / 2, d_l + d_r / 2  # inner faces of the end walls
    fy0, fy1 = -foot / 2, 1 + foot / 2  # inner faces of the side walls
    z_top = WALL_TOP_Z_DW
    z_bottom = d_h + CABINET_DEPTH_DW
    goal_w = r.s_k + foot
    goal_h = 0.7 * d_h
    gy0, gy1 = 0.5 - goal_w / 2, 0.5 + goal_w / 2

    # Collision classes: the ball (contype 1, conaffinity 1) meets everything with
    # contype 1; field, walls and foosmen (conaffinity 0) never meet each other.
    solid = 'contype="1" conaffinity="0" group="3"'
    wall_vis = 'contype="0" conaffinity="0" material="wood"'
    bouncy = 'solref="0.004 0.15" solimp="0.95 0.99 0.001"'
    w: list[str] = []
    # Field: a textured visual plane and a collision box just under it.
    fcx, fcy = (fx0 + fx1) / 2, (fy0 + fy1) / 2
    w.append(
        f'<geom name="field" type="plane" pos="{x.p((fcx, fcy, d_h))}" '
        f'size="{(fx1 - fx0) / 2 * d:.6g} {(fy1 - fy0) / 2 * d:.6g} 0.01" material="field" '
        'contype="0" conaffinity="0"/>'
    )
    w.append(
        x.box(
            "field_collision",
            (fx0 - 0.3, fy0 - 0.1, d_h),
            (fx1 + 0.3, fy1 + 0.1, d_h + 0.05),
            f'{solid} friction="0.5 0.005 0.0001" solref="0.004 1"',
        )
    )
    w.append(
        x.box(
            "cabinet",
            (fx0 - t, fy0 - t, d_h + 0.002),
            (fx1 + t, fy1 + t, z_bottom),
            'contype="0" conaffinity="0" material="wood_dark"',
        )
    )
    # Side walls, full length.
    for name, y_lo, y_hi in (("wall_left", fy0 - t, fy0), ("wall_right", fy1, fy1 + t)):
        lo, hi = (fx0 - t, y_lo, z_top), (fx1 + t, y_hi, d_h)
        w.append(x.box(name, lo, hi, wall_vis))
        w.append(x.box(name + "_c", lo, hi, f"{solid} {bouncy}"))
    # End walls with a goal opening each, and a dark pocket behind it.
    for end, (xa, xb, xback) in {
        "near": (fx0 - t, fx0, fx0 - t - 0.1),
        "far": (fx1, fx1 + t, fx1 + t + 0.1),
    }.items():
        pieces = [
            ((xa, fy0, z_top), (xb, gy0, d_h)),
            ((xa, gy1, z_top), (xb, fy1, d_h)),
            ((xa, gy0, z_top), (xb, gy1, d_h - goal_h)),
        ]
        for k, (lo, hi) in enumerate(pieces):
            w.append(x.box(f"wall_{end}_{k}", lo, hi, wall_vis))
            w.append(x.box(f"wall_{end}_{k}_c", lo, hi, f"{solid} {bouncy}"))
        px0, px1 = min(xa, xback), max(xb, xback)
        back = (xback - 0.01, xback) if xback < xa else (xback, xback + 0.01)
        w.append(
            x.box(
                f"goal_{end}_floor",
                (px0, gy0, d_h + 0.02),
                (px1, gy1, d_h + 0.04),
                'contype="1" conaffinity="0" material="goal"',
            )
        )
        w.append(
            x.box(
                f"goal_{end}_back",
                (back[0], gy0, d_h - goal_h),
                (back[1], gy1, d_h + 0.04),
                'contype="1" conaffinity="0" material="goal"',
            )
        )
        w.append(
            x.box(
                f"goal_{end}_top",
                (px0, gy0 - 0.01, d_h - goal_h - 0.01),
                (px1, gy1 + 0.01, d_h - goal_h),
                'contype="0" conaffinity="0" material="wood"',
            )
        )
    # Legs and floor.
    for k, (lx, ly) in enumerate(((fx0, fy0), (fx1, fy0), (fx0, fy1), (fx1, fy1))):
        w.append(
            x.box(
                f"leg_{k}",
                (lx - 0.05, ly - 0.05, z_bottom),
                (lx + 0.05, ly + 0.05, d_h + FLOOR_BELOW_FIELD_M / d),
                'contype="0" conaffinity="0" material="wood_dark"',
            )
        )
    w.append(
        f'<geom name="floor" type="plane" pos="{x.p((fcx, fcy, d_h + FLOOR_BELOW_FIELD_M / d))}" '
        'size="40 40 0.5" material="floor" contype="0" conaffinity="0"/>'
    )

    # Rods and foosmen.
    rods: list[RodInfo] = []
    labels: dict[str, int] = {}
    next_label = {"controlled": 1, "opponent": profile.layout.n_controlled_men + 1}
    n_opp = sum(rr.n_men for rr in profile.layout.opponent)
    body_w = profile.foosman_width_dw  # default: as wide as the ball (invariant 8)
    style = profile.foosman_style
    thick = 0.62 * body_w
    z_foot = d_h - FOOT_CLEARANCE_DW
    foot_h = 0.22 * d_h
    rod_bodies: list[str] = []
    actuators: list[str] = []
    order = {rod.index: rod for rod in profile.layout.rods}
    for i in range(profile.layout.n_rods):
        spec = order[i]
        rr = r if spec.team == "controlled" or profile.opponent_ratios is None else profile.opponent_ratios
        s, delta = rr.stroke(spec.role), rr.spacing(spec.role)
        x_i = i * d_r
        sign = 1.0 if spec.team == "controlled" else -1.0  # opponents mirror Y and face −X
        ys0 = men_y(0.0, s, delta, spec.n_men)
        if spec.team == "opponent":
            ys0 = 1.0 - ys0
        slide, hinge = f"rod{i}_slide", f"rod{i}_hinge"
        first = next_label[spec.team]
        rods.append(RodInfo(spec, x_i, s, delta, slide, hinge, first))
        next_label[spec.team] += spec.n_men
        team_mat = "controlled" if spec.team == "controlled" else "opponent"
        g: list[str] = []
        # The rod, long enough to pass both side walls over its whole stroke.
        ya = fy0 - t - ROD_OVERHANG_DW - (s if sign > 0 else 0.0)
        yb = fy1 + t + ROD_OVERHANG_DW + (0.0 if sign > 0 else s)
        g.append(
            f'<geom name="rod{i}" type="cylinder" fromto="{x.p((0, ya, 0))} {x.p((0, yb, 0))}" '
            f'size="{ROD_RADIUS_DW * d:.6g}" material="steel" contype="0" conaffinity="0"/>'
        )
        labels[f"rod{i}"] = LABEL_ROD0 + i
        for part in _rod_hardware(x, profile, i, spec.team, s, ya, yb, fy0, fy1, team_mat):
            labels[part.split('"')[1]] = LABEL_ROD0 + i
            g.append(part)
        for j, y_j in enumerate(ys0):
            lab = first + j
            name = f"{spec.team}_{spec.role}_{j}"
            parts = []
            if style == "classic":
                head_r = 0.36 * body_w
                parts.append(
                    f'<geom name="{name}_head" type="sphere" pos="{x.p((0, y_j, -0.032))}" '
                    f'size="{head_r * d:.6g}" material="{team_mat}" contype="0" conaffinity="0"/>'
                )
                parts.append(
                    x.box(
                        f"{name}_torso",
                        (-thick / 2, y_j - body_w / 2, -0.014),
                        (thick / 2, y_j + body_w / 2, 0.45 * d_h),
                        f'material="{team_mat}" contype="1" conaffinity="0"',
                    )
                )
            else:
                parts.extend(_figure_upper(x, name, y_j, body_w, thick, d_h, team_mat, style))
            for k, dy in enumerate((-0.24 * body_w, 0.24 * body_w)):
                parts.append(
                    x.box(
                        f"{name}_leg{k}",
                        (-thick * 0.4, y_j + dy - 0.2 * body_w, 0.45 * d_h),
                        (thick * 0.4, y_j + dy + 0.2 * body_w, z_foot - foot_h),
                        f'material="{team_mat}" contype="1" conaffinity="0"',
                    )
                )
            toe, heel = sign * 0.03, -sign * 0.012
            parts.append(
                x.box(
                    f"{name}_foot",
                    (min(toe, heel), y_j - foot / 2, z_foot - foot_h),
                    (max(toe, heel), y_j + foot / 2, z_foot),
                    f'material="{team_mat}" contype="1" conaffinity="0" friction="0.6 0.005 0.0001"',
                )
            )
            for part in parts:
                labels[part.split('"')[1]] = lab
            g.extend(parts)
        # Hinge about the rod axis (table Y); positive angle swings the feet forward
        # (+X for the controlled team, −X for the opponent).
        axis = _fmt(TABLE2MJ @ np.array([0.0, sign, 0.0]))
        n = spec.n_men
        inertia_axis = 2e-4 + n * 8e-5
        body = (
            f'<body name="rod{i}" pos="{x.p((x_i, 0, 0))}">'
            f'<inertial pos="0 0 0" mass="{0.6 + 0.08 * n:.4g}" diaginertia="0.05 {inertia_axis:.4g} 0.05"/>'
            f'<joint name="{slide}" type="slide" axis="{axis}" range="0 {s * d:.6g}" limited="true" '
            f'solreflimit="0.002 1" solimplimit="0.99 0.999 0.0001" '
            f'damping="0.5" armature="0.01"/>'
            f'<joint name="{hinge}" type="hinge" axis="{axis}" damping="0.002" armature="0.0005"/>'
            + "".join(g)
            + "</body>"
        )
        rod_bodies.append(body)
        actuators.append(
            f'<motor name="{slide}_motor" joint="{slide}" ctrlrange="-400 400" ctrllimited="true"/>'
        )
        actuators.append(
            f'<motor name="{hinge}_motor" joint="{hinge}" ctrlrange="-20 20" ctrllimited="true"/>'
        )

    # the ball starts where a hand would drop it: in play, off the centre spot and the lines
    ball_pos = x.p((d_l / 2 + 0.6 * d_l / 7, 0.3, d_h - r_b))
    ball_mass = 0.024
    ball = (
        f'<body name="ball" pos="{ball_pos}"><freejoint name="ball"/>'
        f'<geom name="ball" type="sphere" size="{r_b * d:.6g}" mass="{ball_mass}" material="ball" '
        'contype="1" conaffinity="1" condim="6" friction="0.4 0.005 0.00005" '
        'solref="0.004 0.3" priority="1"/></body>'
    )
    labels["ball"] = profile.layout.n_controlled_men + n_opp + 1
    markers = []
    for k in range(n_markers):
        markers.append(
            f'<body name="marker{k}" mocap="true" pos="0 0 {-5 - k}"><geom name="marker{k}" type="sphere" '
            f'size="{MARKER_RADIUS_DW * d:.6g}" rgba="1 0 1 1" contype="0" conaffinity="0"/></body>'
        )
        labels[f"marker{k}"] = LABEL_MARKER0 + k

    centre_mj = table_to_mj(np.array([d_l / 2, 0.5, 0.0]), d)
    if spec_light is not None:
        lights = _lamps_xml(spec_light, np.array([d_l / 2, 0.5, 0.0]), d)
    elif light == "bright":
        lights = (
            f'<light name="sun" directional="true" pos="{_fmt(centre_mj + [0, 0, 3])}" dir="0 0 -1" '
            'diffuse="0.62 0.62 0.62" ambient="0.36 0.36 0.36" specular="0.15 0.15 0.15" castshadow="false"/>'
        )
    else:
        off = centre_mj + np.array([0.45 * d_l * d, 0.35 * d, 1.4])
        lights = (
            f'<light name="lamp" pos="{_fmt(off)}" dir="{_fmt(centre_mj - off)}" cutoff="55" exponent="6" '
            'diffuse="0.55 0.52 0.45" ambient="0.12 0.12 0.13" specular="0.1 0.1 0.1" '
            'attenuation="1 0 0" castshadow="false"/>'
        )
    arm_xml, arm_bodies, arm_mats = _people_xml(people, profile, rods, d) if people else ("", (), "")
    extra_mats = _hardware_materials(profile) + arm_mats
    ow, oh = offscreen_px
    xml = f"""<mujoco model="foosworld-{profile.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" cone="elliptic" impratio="1"/>
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <global offwidth="{ow}" offheight="{oh}"/>
    <quality offsamples="0" shadowsize="{4096 if spec_light is not None and spec_light.shadows else 1024}"/>
    <map znear="0.01" zfar="50"/>
    <rgba haze="0.5 0.5 0.5 1"/>
  </visual>
  <asset>
    <texture name="field" type="2d" file="field.png"/>
    <material name="field" texture="field" texrepeat="1 1" texuniform="false"
              specular="0.05" shininess="0.1"/>
    <material name="wood" rgba="0.42 0.27 0.16 1" specular="0.1" shininess="0.2"/>
    <material name="wood_dark" rgba="0.24 0.15 0.09 1" specular="0.05"/>
    <material name="goal" rgba="0.08 0.08 0.08 1"/>
    <material name="floor" rgba="0.55 0.55 0.52 1" specular="0"/>
    <material name="steel" rgba="0.72 0.74 0.76 1" specular="0.9" shininess="0.8"/>
    <material name="controlled" rgba="{_rgba(profile.colors["controlled"])}" specular="0.25" shininess="0.4"/>
    <material name="opponent" rgba="{_rgba(profile.colors["opponent"])}" specular="0.25" shininess="0.4"/>
    <material name="ball" rgba="{_rgba(profile.colors["ball"])}" specular="0.2" shininess="0.3"/>{extra_mats}
  </asset>
  <worldbody>
    {lights}
    {chr(10).join(w)}
    {chr(10).join(rod_bodies)}
    {ball}
    {chr(10).join(markers)}{arm_xml}
  </worldbody>
  <actuator>
    {chr(10).join(actuators)}
  </actuator>
</mujoco>
"""
    corners = table_corners_dw(profile)
    assets = {"field.png": _png_bytes(field_texture(profile))}
    return Scene(
        xml=xml,
        assets=assets,
        profile=profile,
        rods=tuple(rods),
        geom_names_labels=labels,
        n_controlled_men=profile.layout.n_controlled_men,
        n_opponent_men=n_opp,
        n_markers=n_markers,
        light=light,
        table_corners_dw=corners,
        people=people,
        arm_bodies=arm_bodies,
        shadows=spec_light is not None and spec_light.shadows,
    )


def controlled_rod(scene: Scene, role: str) -> RodInfo:
    """The controlled rod of ``role`` (one of ``topology.ROLES``)."""
    if role not in ROLES:
        raise KeyError(f"unknown role {role!r}; use one of {ROLES}")
    for rod in scene.rods:
        if rod.spec.team == "controlled" and rod.spec.role == role:
            return rod
    raise KeyError(f"this table has no controlled {role} rod")


# -- realism beyond the invariants: figure styles, rod hardware, lamps, people ----------
BUMPER_LENGTH_DW = 0.02
BUMPER_RADIUS_DW = 2.0 * ROD_RADIUS_DW
HANDLE_RADIUS_DW = 2.3 * ROD_RADIUS_DW
HANDLE_SPAN_DW = (0.10, 0.05)  # handle beyond / within the rod's outer end


def _figure_upper(
    x: _Xml, name: str, y_j: float, body_w: float, thick: float, d_h: float, mat: str, style: str
) -> list[str]:
    """Head, torso and arms of a ``round`` or ``slim`` foosman (the rod passes through the chest)."""
    d = x.d
    attrs = f'material="{mat}" contype="0" conaffinity="0"'
    out = []
    z0, z1 = -0.02, 0.45 * d_h  # shoulders above the rod, hips
    if style == "round":
        half = (thick / 2 * d, body_w / 2 * d, (z1 - z0) / 2 * d)
        out.append(
            f'<geom name="{name}_torso" type="ellipsoid" pos="{x.p((0, y_j, (z0 + z1) / 2))}" '
            f'size="{_fmt(half)}" material="{mat}" contype="1" conaffinity="0"/>'
        )
        head_r, head_z = 0.4 * body_w, z0 - 0.4 * body_w
        arm_r = 0.14 * body_w
        arm_y = body_w / 2 + 0.5 * arm_r
    else:  # slim: a narrow chest, shoulders across, a neck
        out.append(
            x.box(
                f"{name}_torso",
                (-0.4 * thick, y_j - 0.38 * body_w, z0),
                (0.4 * thick, y_j + 0.38 * body_w, z1),
                f'material="{mat}" contype="1" conaffinity="0"',
            )
        )
        out.append(
            f'<geom name="{name}_shoulders" type="capsule" '
            f'fromto="{x.p((0, y_j - 0.42 * body_w, z0 + 0.01))} {x.p((0, y_j + 0.42 * body_w, z0 + 0.01))}" '
            f'size="{0.12 * body_w * d:.6g}" {attrs}/>'
        )
        out.append(
            f'<geom name="{name}_neck" type="cylinder" '
            f'fromto="{x.p((0, y_j, z0))} {x.p((0, y_j, z0 - 0.25 * body_w))}" '
            f'size="{0.12 * body_w * d:.6g}" {attrs}/>'
        )
        head_r, head_z = 0.3 * body_w, z0 - 0.5 * body_w
        arm_r = 0.1 * body_w
        arm_y = 0.42 * body_w
    out.append(
        f'<geom name="{name}_head" type="sphere" pos="{x.p((0, y_j, head_z))}" '
        f'size="{head_r * d:.6g}" {attrs}/>'
    )
    for k, sgn in enumerate((-1.0, 1.0)):
        top, bottom = (0.0, y_j + sgn * arm_y, z0 + 0.01), (0.0, y_j + sgn * arm_y, 0.7 * z1)
        out.append(
            f'<geom name="{name}_arm{k}" type="capsule" fromto="{x.p(top)} {x.p(bottom)}" '
            f'size="{arm_r * d:.6g}" {attrs}/>'
        )
    return out


def _rod_hardware(
    x: _Xml,
    profile: TableProfile,
    i: int,
    team: str,
    s: float,
    ya: float,
    yb: float,
    fy0: float,
    fy1: float,
    team_mat: str,
) -> list[str]:
    """Bumpers (outside both side walls; also inside beside a keeper) and a handle, at α = 0."""
    out: list[str] = []
    t, bl = WALL_THICKNESS_DW, BUMPER_LENGTH_DW
    hw = profile.hardware
    mirror = team != "controlled"

    def y(v: float) -> float:  # controlled-side geometry, mirrored for the opponent
        return 1.0 - v if mirror else v

    def cyl(name: str, y0: float, y1: float, radius: float, mat: str) -> str:
        return (
            f'<geom name="{name}" type="cylinder" fromto="{x.p((0, y(y0), 0))} {x.p((0, y(y1), 0))}" '
            f'size="{radius * x.d:.6g}" material="{mat}" contype="0" conaffinity="0"/>'
        )

    if "bumpers" in hw:
        mat = f"bumper_{team_mat}"
        spans = [(fy0 - t - s - bl, fy0 - t - s), (fy1 + t, fy1 + t + bl)]
        rod_spec = profile.layout.rods[i]
        if rod_spec.role == "keeper" and rod_spec.n_men == 1:
            spans += [(fy0, fy0 + bl), (fy1 - s - bl, fy1 - s)]
        for k, (y0, y1) in enumerate(spans):
            out.append(cyl(f"rod{i}_bumper{k}", y0, y1, BUMPER_RADIUS_DW, mat))
    if "handles" in hw:
        end = ya if not mirror else 1.0 - yb  # the rod's outer end on the player's side
        out.append(
            cyl(
                f"rod{i}_handle",
                end - HANDLE_SPAN_DW[0],
                end + HANDLE_SPAN_DW[1],
                HANDLE_RADIUS_DW,
                f"handle_{team_mat}",
            )
        )
    return out


def _hardware_materials(profile: TableProfile) -> str:
    out = ""
    for key, kind in (("bumpers", "bumper"), ("handles", "handle")):
        colour = profile.hardware.get(key)
        if colour is None:
            continue
        for team in ("controlled", "opponent"):
            hexc = profile.colors[team] if colour == "team" else colour
            out += (
                f'\n    <material name="{kind}_{team}" rgba="{_rgba(hexc)}" specular="0.2" shininess="0.3"/>'
            )
    return out


def _lamps_xml(spec: LightSpec, centre_dw: np.ndarray, d: float) -> str:
    centre_mj = table_to_mj(centre_dw, d)
    out = []
    for k, lamp in enumerate(spec.lamps):
        pos = table_to_mj(centre_dw + np.asarray(lamp.offset_dw, float), d)
        amb = spec.ambient if k == 0 else (0.0, 0.0, 0.0)
        kind = (
            'directional="true"'
            if lamp.cutoff_deg is None
            else f'cutoff="{lamp.cutoff_deg:.4g}" exponent="{lamp.exponent:.4g}"'
        )
        out.append(
            f'<light name="lamp{k}" {kind} pos="{_fmt(pos)}" dir="{_fmt(centre_mj - pos)}" '
            f'diffuse="{_fmt(lamp.diffuse)}" ambient="{_fmt(amb)}" specular="0.1 0.1 0.1" '
            f'attenuation="1 0 0" castshadow="{str(lamp.castshadow).lower()}"/>'
        )
    return "\n    ".join(out)


def _people_xml(
    people: People, profile: TableProfile, rods: list[RodInfo], d: float
) -> tuple[str, tuple[tuple[str, int, float, float, float], ...], str]:
    """Mocap arms: (XML, (body, rod index or −1, X, Y of the grip at slide 0, slide sign), materials)."""
    mats = (
        f'\n    <material name="skin" rgba="{_rgba(people.skin)}" specular="0.1" shininess="0.2"/>'
        f'\n    <material name="sleeve" rgba="{_rgba(people.sleeve)}" specular="0.05"/>'
    )
    t = WALL_THICKNESS_DW
    fy0, fy1 = -profile.foot_width_dw / 2, 1 + profile.foot_width_dw / 2
    xml, bodies = [], []

    def local(v: tuple[float, float, float]) -> str:  # a table-frame offset (d_w) in body metres
        return _fmt(TABLE2MJ @ np.asarray(v, float) * d)

    def arm(name: str, out_y: float, reach: bool) -> str:
        # hand at the body origin; forearm and upper arm go out (∓Y) and up (−Z) from it
        hand, elbow, shoulder = (0.0, 0.0, 0.0), (0.05, out_y * 0.42, -0.14), (0.12, out_y * 0.75, -0.5)
        if reach:
            elbow, shoulder = (0.0, out_y * 0.4, -0.1), (0.05, out_y * 0.8, -0.3)
        return (
            f'<body name="{name}" mocap="true" pos="0 0 -9">'
            f'<geom name="{name}_hand" type="ellipsoid" pos="0 0 0" '
            f'size="{_fmt(np.array([0.035, 0.05, 0.02]) * d)}" '
            'material="skin" contype="0" conaffinity="0"/>'
            f'<geom name="{name}_forearm" type="capsule" fromto="{local(hand)} {local(elbow)}" '
            f'size="{0.04 * d:.6g}" material="skin" contype="0" conaffinity="0"/>'
            f'<geom name="{name}_upper" type="capsule" fromto="{local(elbow)} {local(shoulder)}" '
            f'size="{0.055 * d:.6g}" material="sleeve" contype="0" conaffinity="0"/></body>'
        )

    for ri in people.held_rods:
        rod = rods[ri]
        controlled = rod.spec.team == "controlled"
        if controlled:
            grip = fy0 - t - ROD_OVERHANG_DW - rod.stroke_dw - 0.03
        else:
            grip = fy1 + t + ROD_OVERHANG_DW + rod.stroke_dw + 0.03
        name = f"arm{ri}"
        xml.append(arm(name, -1.0 if controlled else 1.0, False))
        bodies.append((name, ri, rod.x_dw, grip, 1.0 if controlled else -1.0))
    if people.reach:
        out_y = -1.0 if people.reach_from == "near" else 1.0
        xml.append(arm("reach", out_y, True))
        bodies.append(("reach", -1, 0.0, 0.0, out_y))
    return "\n    " + "\n    ".join(xml), tuple(bodies), mats
