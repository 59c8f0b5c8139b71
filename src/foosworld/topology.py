"""The invariant topology of a football table (METHOD §2–3), as data.

Every length in this module is in units of the topology-plane width ``d_w``. The
table frame: X across the rods (rod 0, the controlled keeper, at X = 0; rod i at
``X = i d_r``), Y along the rods (α = 0 puts a rod at its left wall, Y = 0), Z from
the rod plane towards the field (the field lies at ``Z = d_h``).

The rod layout is data (:class:`Layout`), so tables with other invariant sets
(a three-man goalie, other counts) can be described; the default is the
1-2-3-5-5-3-2-1 layout of METHOD §2.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

ROLES: tuple[str, ...] = ("keeper", "defence", "midfield", "attack")
"""Rod roles, in the order the controlled foosmen are numbered (METHOD §3)."""

ROLE_KEYS: dict[str, str] = {"keeper": "k", "defence": "d", "midfield": "m", "attack": "a"}


class TableLayoutError(ValueError):
    """A table (or what the camera sees of it) breaks a topology invariant."""


class Eq12Warning(UserWarning):
    """A table's measured stroke and spacing break eq. 12 slightly (as real tables do)."""


EQ12_REFUSE = 0.05
"""|s + (n − 1) δ − 1| beyond which a table is refused: no real table is 5 % off eq. 12."""


@dataclass(frozen=True)
class RodSpec:
    """One rod: its place along X, whose it is, what it does, how many foosmen."""

    index: int
    team: str  # "controlled" or "opponent"
    role: str  # one of ROLES
    n_men: int


def _default_rods() -> tuple[RodSpec, ...]:
    # METHOD §2 invariant 2: keeper T1, defence T1, attack T2, midfield T1,
    # midfield T2, attack T1, defence T2, keeper T2.
    spec = [
        ("controlled", "keeper", 1),
        ("controlled", "defence", 2),
        ("opponent", "attack", 3),
        ("controlled", "midfield", 5),
        ("opponent", "midfield", 5),
        ("controlled", "attack", 3),
        ("opponent", "defence", 2),
        ("opponent", "keeper", 1),
    ]
    return tuple(RodSpec(i, team, role, n) for i, (team, role, n) in enumerate(spec))


@dataclass(frozen=True)
class Layout:
    """The rods of a table, ordered along X (METHOD §2, invariants 1–2)."""

    rods: tuple[RodSpec, ...] = field(default_factory=_default_rods)

    def __post_init__(self) -> None:
        if len(self.rods) < 2:
            raise TableLayoutError("a table needs at least two rods")
        for i, rod in enumerate(self.rods):
            if rod.index != i:
                raise TableLayoutError(f"rod {i} has index {rod.index}; list rods in X order")
            if rod.role not in ROLES:
                raise TableLayoutError(f"rod {i} has unknown role {rod.role!r}; use one of {ROLES}")
            if rod.n_men < 1:
                raise TableLayoutError(f"rod {i} ({rod.role}) has {rod.n_men} foosmen")
        roles = [r.role for r in self.controlled]
        if len(set(roles)) != len(roles):
            raise TableLayoutError(f"controlled rods repeat a role: {roles}")

    @property
    def n_rods(self) -> int:
        return len(self.rods)

    @functools.cached_property
    def controlled(self) -> tuple[RodSpec, ...]:
        """Controlled rods, in the numbering order of METHOD §3 (keeper first)."""
        rods = [r for r in self.rods if r.team == "controlled"]
        return tuple(sorted(rods, key=lambda r: ROLES.index(r.role)))

    @property
    def opponent(self) -> tuple[RodSpec, ...]:
        return tuple(r for r in self.rods if r.team == "opponent")

    def rod(self, team: str, role: str) -> RodSpec:
        for r in self.rods:
            if r.team == team and r.role == role:
                return r
        raise KeyError(f"no {team} {role} rod in this layout")

    @property
    def n_controlled_men(self) -> int:
        return sum(r.n_men for r in self.controlled)


DEFAULT_LAYOUT = Layout()


@dataclass(frozen=True)
class TopologyRatios:
    """Strokes ``s_i``, spacings ``δ_i`` and length ``d_l``, all over ``d_w`` (METHOD §3).

    For a rod with one foosman (the keeper) ``δ_k`` is the stopper distance and the
    stroke is centred: ``d_w = s_k + 2 δ_k``. For the others ``d_w = s_i + (n_i − 1) δ_i``
    (eq. 12). Construct with :meth:`from_strokes` to derive the spacings.
    """

    s_k: float
    s_d: float
    s_m: float
    s_a: float
    delta_k: float
    delta_d: float
    delta_m: float
    delta_a: float
    d_l: float

    KEYS = ("s_k", "s_d", "s_m", "s_a", "delta_k", "delta_d", "delta_m", "delta_a", "d_l")

    @classmethod
    def from_strokes(
        cls, strokes: Mapping[str, float], d_l: float, layout: Layout = DEFAULT_LAYOUT
    ) -> TopologyRatios:
        """Derive every spacing from its stroke by eq. 12 (keeper: ``d_w = s_k + 2 δ_k``)."""
        values: dict[str, float] = {"d_l": float(d_l)}
        for rod in layout.controlled:
            s = float(strokes[rod.role])
            key = ROLE_KEYS[rod.role]
            values[f"s_{key}"] = s
            values[f"delta_{key}"] = spacing_from_stroke(s, rod.n_men)
        return cls(**values)

    def stroke(self, role: str) -> float:
        return float(getattr(self, f"s_{ROLE_KEYS[role]}"))

    def spacing(self, role: str) -> float:
        return float(getattr(self, f"delta_{ROLE_KEYS[role]}"))

    @property
    def d_r(self) -> float:
        """Rod spacing (eq. 15: ``d_l = 7 d_r`` for eight rods)."""
        return self.d_l / 7.0

    @property
    def d_h(self) -> float:
        """Depth of the field plane below the rods (eq. 17: ``d_h = 0.5 d_r``)."""
        return 0.5 * self.d_r

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in self.KEYS}

    def validate(
        self, layout: Layout = DEFAULT_LAYOUT, tol: float = 1e-3, foot_width_dw: float = 0.0
    ) -> None:
        """Check eq. 12 and invariant 5; raise :class:`TableLayoutError` naming the rod.

        Eq. 12 off by more than ``tol`` but at most :data:`EQ12_REFUSE` is a measured
        table's tolerance (the original's table A is off by about 0.9 %): an
        :class:`Eq12Warning`, not an error.

        Invariant 5 says a stroke must be longer than its spacing, so that no ball
        position is out of every foosman's reach. Real tables bend it slightly (the
        original's tables A, B and C have strokes up to 2 cm short of their spacing);
        what matters is that the gap ``δ − s`` is covered by a foot, so with
        ``foot_width_dw`` given the test is ``s + foot_width > δ``.
        """
        if not self.d_l > 0:
            raise TableLayoutError(f"d_l/d_w must be positive, got {self.d_l}")
        for rod in layout.controlled:
            s, d = self.stroke(rod.role), self.spacing(rod.role)
            if not 0.0 < s < 1.0:
                raise TableLayoutError(f"{rod.role} stroke {s:.4f} d_w must lie in (0, 1)")
            if not d > 0.0:
                raise TableLayoutError(f"{rod.role} spacing {d:.4f} d_w must be positive")
            if rod.n_men == 1:
                width = s + 2.0 * d
                rule = "s_k + 2 δ_k"
            else:
                width = s + (rod.n_men - 1) * d
                rule = f"s + {rod.n_men - 1} δ"
                if s + foot_width_dw <= d:
                    raise TableLayoutError(
                        f"{rod.role} stroke {s:.4f} d_w is not longer than its spacing {d:.4f} d_w "
                        f"(less a foot of {foot_width_dw:.4f} d_w; METHOD §2 invariant 5): "
                        "some ball positions could never be reached"
                    )
            if abs(width - 1.0) > EQ12_REFUSE:
                raise TableLayoutError(
                    f"{rod.role} rod breaks eq. 12: {rule} = {width:.4f} d_w, should be 1 "
                    f"(stroke {s:.4f}, spacing {d:.4f}); a measured table is off by a few per cent "
                    f"at most (this is {abs(width - 1.0):.1%}): check the stroke and spacing"
                )
            if abs(width - 1.0) > tol:
                warnings.warn(
                    f"{rod.role} rod breaks eq. 12 by {abs(width - 1.0):.2%}: {rule} = {width:.4f} d_w "
                    f"(stroke {s:.4f}, spacing {d:.4f}); measured tables do, the estimator measures δ "
                    "where the views allow",
                    Eq12Warning,
                    stacklevel=2,
                )


def spacing_from_stroke(stroke: float, n_men: int) -> float:
    """Spacing from stroke by eq. 12; for a single foosman, the stopper distance."""
    if n_men == 1:
        return (1.0 - stroke) / 2.0
    return (1.0 - stroke) / (n_men - 1)


def rod_x(index: int, ratios: TopologyRatios) -> float:
    """X of rod ``index`` (METHOD §3: rod i at ``X = i d_r``)."""
    return index * ratios.d_r


def men_y(alpha: float, stroke: float, spacing: float, n_men: int) -> np.ndarray:
    """Y of each foosman on one rod at actuator value α (METHOD §3, Tables I–II), shape (n,)."""
    if n_men == 1:
        return np.array([alpha * stroke + spacing])
    return alpha * stroke + spacing * np.arange(n_men, dtype=float)


def rod_men_xy(
    rod: RodSpec, alpha: float, ratios: TopologyRatios, opponent_ratios: TopologyRatios | None = None
) -> np.ndarray:
    """Table (X, Y) of the foosmen of one rod, shape (n, 2), in d_w.

    Opponent rods mirror ours: their α runs from *their* left wall, which is our
    right (Y = d_w), and by default they share our ratios.
    """
    r = ratios if rod.team == "controlled" or opponent_ratios is None else opponent_ratios
    y = men_y(alpha, r.stroke(rod.role), r.spacing(rod.role), rod.n_men)
    if rod.team == "opponent":
        y = 1.0 - y
    return np.column_stack([np.full(rod.n_men, rod_x(rod.index, ratios)), y])


def controlled_men_xy(
    ratios: TopologyRatios, alphas: Mapping[str, float], layout: Layout = DEFAULT_LAYOUT
) -> np.ndarray:
    """(X, Y) of the controlled foosmen in METHOD §3 order, shape (11, 2), in d_w.

    ``alphas`` maps role → α in [0, 1].
    """
    return np.vstack([rod_men_xy(rod, float(alphas[rod.role]), ratios) for rod in layout.controlled])


def controlled_slices(layout: Layout = DEFAULT_LAYOUT) -> dict[str, slice]:
    """Rows of each controlled rod's foosmen in the METHOD §3 numbering, role → slice."""
    out, start = {}, 0
    for rod in layout.controlled:
        out[rod.role] = slice(start, start + rod.n_men)
        start += rod.n_men
    return out


def controlled_men_roles(layout: Layout = DEFAULT_LAYOUT) -> list[tuple[str, int]]:
    """(role, index on rod) of each controlled foosman, in METHOD §3 order."""
    return [(rod.role, j) for rod in layout.controlled for j in range(rod.n_men)]


@dataclass(frozen=True)
class Workspace:
    """Where one foosman can meet the ball (eq. 25), in d_w."""

    role: str
    man: int
    x: float
    y_left: float  # Y_wl: the foosman's Y at α = 0
    y_right: float  # Y_wr: at α = 1
    x_front: float  # X_wf = X + d_f1
    x_back: float  # X_wb = X − d_f2

    def holds_y(self, y: float) -> bool:
        return self.y_left <= y <= self.y_right

    def holds(self, x: float, y: float) -> bool:
        return self.holds_y(y) and self.x_back <= x <= self.x_front


def reach_offsets(ratios: TopologyRatios, ball_radius_dw: float) -> tuple[float, float]:
    """``d_f1 = sqrt(d_h² − (d_h − r_b)²)`` and ``d_f2 = d_f1 − r_b`` (eq. 25)."""
    d_h = ratios.d_h
    if not 0.0 < ball_radius_dw < d_h:
        raise TableLayoutError(
            f"ball radius {ball_radius_dw:.4f} d_w must be positive and below d_h = {d_h:.4f} d_w"
        )
    d_f1 = math.sqrt(d_h**2 - (d_h - ball_radius_dw) ** 2)
    return d_f1, d_f1 - ball_radius_dw


def swing_reach(ratios: TopologyRatios, ball_radius_dw: float) -> float:
    """How far behind its rod's axis a foot turned up backwards meets a ball (d_w): ``2 sqrt(d_h r_b)``.

    The geometry of eq. 25: the foot's tip turns on a circle of radius ``d_h`` about the
    axis (it reaches the field), the ball's centre lies ``d_h − r_b`` below the axis, and
    they meet where the centre is within ``d_h + r_b`` of the axis:
    ``dx² < (d_h + r_b)² − (d_h − r_b)² = 4 d_h r_b``. Farther than ``d_f2`` (out of the
    foot's reach when it hangs) and nearer than this, turning the men up strikes the ball
    backwards.
    """
    return 2.0 * math.sqrt(ratios.d_h * ball_radius_dw)


def workspaces(
    ratios: TopologyRatios, ball_radius_dw: float, layout: Layout = DEFAULT_LAYOUT
) -> list[Workspace]:
    """Workspace of every controlled foosman (eq. 25), in METHOD §3 order."""
    d_f1, d_f2 = reach_offsets(ratios, ball_radius_dw)
    out = []
    for rod in layout.controlled:
        x = rod_x(rod.index, ratios)
        s, d = ratios.stroke(rod.role), ratios.spacing(rod.role)
        y0, y1 = men_y(0.0, s, d, rod.n_men), men_y(1.0, s, d, rod.n_men)
        for j in range(rod.n_men):
            out.append(Workspace(rod.role, j, x, float(y0[j]), float(y1[j]), x + d_f1, x - d_f2))
    return out
