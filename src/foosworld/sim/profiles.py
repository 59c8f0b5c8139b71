"""Table profiles: the physical table the simulator builds, loaded from TOML.

A profile is the only place centimetres appear. Everything downstream of the
simulator works in units of ``d_w`` (METHOD §3).

Required TOML keys: ``name``, ``width_cm`` (d_w), ``length_ratio`` (d_l/d_w),
``ball_diameter_cm``, ``foot_width_cm``, ``[strokes]`` (keeper, defence, midfield,
attack, over d_w) and ``[colors]`` (controlled, opponent, ball, field as sRGB hex).
Optional: ``[spacings]`` (same roles, over d_w; checked against eq. 12 instead of
derived from it), ``[opponent_strokes]`` (default: the same as ours) and
``[[rods]]`` (a custom layout: ``team``, ``role``, ``men`` per rod in X order; a 3-man
keeper is ``men = 3`` on both keeper rods), ``foosman_width_cm`` (default: the ball's
diameter), ``foosman_style`` (:data:`FOOSMAN_STYLES`, default ``"classic"``) and
``[hardware]`` with ``bumpers`` and ``handles`` (``"none"``, the default, ``"team"``:
the team's colour, or ``"#rrggbb"``).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from foosworld.topology import (
    DEFAULT_LAYOUT,
    ROLE_KEYS,
    ROLES,
    Layout,
    RodSpec,
    TableLayoutError,
    TopologyRatios,
)

BUILTIN_TABLES = ("eutaft", "a", "b", "c")
COLOR_KEYS = ("controlled", "opponent", "ball", "field")
FOOSMAN_STYLES = ("classic", "round", "slim")
HARDWARE_KEYS = ("bumpers", "handles")
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")


class ProfileError(TableLayoutError):
    """A table profile is malformed or physically inconsistent."""


def hex_to_rgb(color: str) -> tuple[float, float, float]:
    """'#rrggbb' → (r, g, b) in [0, 1] (sRGB)."""
    return tuple(int(color[i : i + 2], 16) / 255.0 for i in (1, 3, 5))  # type: ignore[return-value]


@dataclass(frozen=True)
class TableProfile:
    """A physical table: sizes in cm, ratios over d_w, colours as hex."""

    name: str
    width_cm: float
    ratios: TopologyRatios
    ball_diameter_cm: float
    foot_width_cm: float
    colors: dict[str, str]
    layout: Layout = field(default_factory=lambda: DEFAULT_LAYOUT)
    opponent_ratios: TopologyRatios | None = None
    foosman_width_cm: float | None = None  # None: as wide as the ball
    foosman_style: str = "classic"
    hardware: dict[str, str] = field(default_factory=dict)  # bumpers/handles: "team" or '#rrggbb'

    @property
    def d_w_m(self) -> float:
        return self.width_cm / 100.0

    @property
    def ball_radius_dw(self) -> float:
        return 0.5 * self.ball_diameter_cm / self.width_cm

    @property
    def foot_width_dw(self) -> float:
        return self.foot_width_cm / self.width_cm

    @property
    def foosman_width_dw(self) -> float:
        """Width of a foosman's body along the rod (default: the ball's diameter, invariant 8)."""
        if self.foosman_width_cm is None:
            return 2 * self.ball_radius_dw
        return self.foosman_width_cm / self.width_cm


def _need(data: dict[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise ProfileError(f"{where}: missing key {key!r}")
    return data[key]


def _positive(data: dict[str, Any], key: str, where: str) -> float:
    value = _need(data, key, where)
    if not isinstance(value, int | float) or not value > 0:
        raise ProfileError(f"{where}: {key} must be a positive number, got {value!r}")
    return float(value)


def _roles_table(data: dict[str, Any], key: str, where: str, roles: list[str]) -> dict[str, float]:
    table = _need(data, key, where)
    if not isinstance(table, dict):
        raise ProfileError(f"{where}: [{key}] must be a table")
    out = {}
    for role in roles:
        v = _need(table, role, f"{where} [{key}]")
        if not isinstance(v, int | float):
            raise ProfileError(f"{where} [{key}]: {role} must be a number, got {v!r}")
        out[role] = float(v)
    return out


def _layout(data: dict[str, Any], where: str) -> Layout:
    if "rods" not in data:
        return DEFAULT_LAYOUT
    rods = []
    for i, r in enumerate(data["rods"]):
        rods.append(
            RodSpec(
                i,
                str(_need(r, "team", f"{where} rod {i}")),
                str(_need(r, "role", f"{where} rod {i}")),
                int(_need(r, "men", f"{where} rod {i}")),
            )
        )
    return Layout(tuple(rods))


def profile_from_dict(data: dict[str, Any], where: str = "profile") -> TableProfile:
    """Validate a parsed TOML profile; raise :class:`ProfileError` naming the problem."""
    name = str(_need(data, "name", where))
    width_cm = _positive(data, "width_cm", where)
    length_ratio = _positive(data, "length_ratio", where)
    ball_cm = _positive(data, "ball_diameter_cm", where)
    foot_cm = _positive(data, "foot_width_cm", where)
    layout = _layout(data, where)
    roles = [r.role for r in layout.controlled]
    strokes = _roles_table(data, "strokes", where, roles)
    ratios = TopologyRatios.from_strokes(strokes, length_ratio, layout)
    if "spacings" in data:
        spacings = _roles_table(data, "spacings", where, roles)
        values = ratios.as_dict()
        for role, d in spacings.items():
            values[f"delta_{ROLE_KEYS[role]}"] = d
        ratios = TopologyRatios(**values)
    try:
        ratios.validate(layout, foot_width_dw=foot_cm / width_cm)
    except TableLayoutError as exc:
        raise ProfileError(f"{where}: {exc}") from exc
    opponent = None
    if "opponent_strokes" in data:
        opp_roles = [r.role for r in layout.opponent if r.role in ROLES]
        opponent = TopologyRatios.from_strokes(
            _roles_table(data, "opponent_strokes", where, opp_roles), length_ratio, layout
        )
    colors_raw = _need(data, "colors", where)
    colors = {}
    for key in COLOR_KEYS:
        c = _need(colors_raw, key, f"{where} [colors]")
        if not isinstance(c, str) or not _HEX.match(c):
            raise ProfileError(f"{where} [colors]: {key} must be '#rrggbb', got {c!r}")
        colors[key] = c.lower()
    if len(set(colors.values())) < len(colors):
        raise ProfileError(f"{where} [colors]: teams, ball and field need distinct colours (METHOD §2, 8)")
    if ball_cm / 2 >= ratios.d_h * width_cm:
        raise ProfileError(
            f"{where}: a {ball_cm} cm ball does not fit under the rods (d_h = {ratios.d_h * width_cm:.1f} cm)"
        )
    man_cm = _positive(data, "foosman_width_cm", where) if "foosman_width_cm" in data else None
    style = str(data.get("foosman_style", "classic"))
    if style not in FOOSMAN_STYLES:
        raise ProfileError(f"{where}: foosman_style {style!r}: use one of {', '.join(FOOSMAN_STYLES)}")
    hardware: dict[str, str] = {}
    hw_raw = data.get("hardware", {})
    if not isinstance(hw_raw, dict):
        raise ProfileError(f"{where}: [hardware] must be a table")
    for key, value in hw_raw.items():
        if key not in HARDWARE_KEYS:
            raise ProfileError(f"{where} [hardware]: unknown key {key!r}; use {', '.join(HARDWARE_KEYS)}")
        v = str(value).lower()
        if v not in ("none", "team") and not _HEX.match(v):
            raise ProfileError(
                f"{where} [hardware]: {key} must be 'none', 'team' or '#rrggbb', got {value!r}"
            )
        if v != "none":
            hardware[key] = v
    return TableProfile(
        name, width_cm, ratios, ball_cm, foot_cm, colors, layout, opponent, man_cm, style, hardware
    )


def load_profile(name_or_path: str | Path) -> TableProfile:
    """A built-in table (``eutaft``, ``a``, ``b``, ``c``) or a TOML file."""
    key = str(name_or_path).lower()
    if key in BUILTIN_TABLES:
        text = resources.files("foosworld.sim").joinpath("tables", f"{key}.toml").read_text()
        where = f"built-in table {key!r}"
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ProfileError(
                f"no table {str(name_or_path)!r}: use one of {', '.join(BUILTIN_TABLES)} or a TOML file"
            )
        text, where = path.read_text(), str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{where}: not valid TOML ({exc})") from exc
    return profile_from_dict(data, where)
