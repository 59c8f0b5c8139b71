"""The world model: camera + topology ratios + workspaces, in units of d_w (METHOD §6–7).

It answers the two questions the runtime asks: where should the controlled foosmen be
in the image for the current α's (to notice a camera that moved), and where on the
table is the ball (eq. 18–21).

**Beyond (METHOD §8, last paragraph).** A foosman's detected blob centroid is not the
image of a point on the rod axis: the body hangs below the rod. The model therefore
places foosman detections at an effective depth ``blob_depth_dw`` below the rod plane.
Derived from invariant 7 (shoulder to feet is 0.5 d_r), the centroid of a hanging
foosman's silhouette sits about half-way down, ``0.25 d_r``. Calibration runs PnP on
points at that depth, so the pose it returns is the true rod-plane pose; the ball's
centre is then at ``Z = d_h − r_b`` (METHOD §3, Beyond).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from foosworld.camera import Camera
from foosworld.topology import (
    DEFAULT_LAYOUT,
    Layout,
    TopologyRatios,
    Workspace,
    controlled_men_xy,
    swing_reach,
    workspaces,
)

BLOB_DEPTH_OF_D_R = 0.25
"""Effective depth of a foosman blob centroid below the rod axis, in units of d_r."""


@dataclass(frozen=True)
class EncoderCalibration:
    """Wall positions in raw counts per role; maps counts ↔ α (eq. 2)."""

    p_left: dict[str, float]
    p_right: dict[str, float]

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(self.p_left)

    def alpha(self, role: str, counts: float) -> float:
        """eq. 2: ``α = (P − P_L) / (P_R − P_L)``."""
        return (counts - self.p_left[role]) / (self.p_right[role] - self.p_left[role])

    def alphas(self, counts: dict[str, float]) -> dict[str, float]:
        return {role: self.alpha(role, c) for role, c in counts.items() if role in self.p_left}

    def counts(self, role: str, alpha: float) -> float:
        """Inverse of eq. 2, with α clipped to [0, 1] so no command pushes into a wall."""
        a = min(max(float(alpha), 0.0), 1.0)
        return self.p_left[role] + a * (self.p_right[role] - self.p_left[role])


def default_blob_depth(ratios: TopologyRatios) -> float:
    """Half the shoulder-to-feet length 0.5 d_r (invariant 7), in d_w."""
    return BLOB_DEPTH_OF_D_R * ratios.d_r


@dataclass(frozen=True)
class WorldModel:
    """Everything estimated about camera and table; immutable, swapped whole on update."""

    camera: Camera
    ratios: TopologyRatios
    ball_radius_dw: float
    layout: Layout = field(default_factory=lambda: DEFAULT_LAYOUT)
    encoders: EncoderCalibration | None = None
    focal_observable: bool = True
    blob_depth_dw: float | None = None
    version: int = 0

    @property
    def blob_z_dw(self) -> float:
        return default_blob_depth(self.ratios) if self.blob_depth_dw is None else self.blob_depth_dw

    @property
    def ball_z_dw(self) -> float:
        """Height of the ball's centre: on the field, one radius above it (METHOD §3)."""
        return self.ratios.d_h - self.ball_radius_dw

    @cached_property
    def swing_reach_dw(self) -> float:
        """How far behind a rod's axis its men turned up backwards meet the ball (:func:`swing_reach`)."""
        return swing_reach(self.ratios, self.ball_radius_dw)

    @cached_property
    def workspaces(self) -> list[Workspace]:
        return workspaces(self.ratios, self.ball_radius_dw, self.layout)

    @cached_property
    def workspaces_by_role(self) -> dict[str, list[Workspace]]:
        """:attr:`workspaces` of each controlled rod, by role."""
        roles = [rod.role for rod in self.layout.controlled]
        return {role: [w for w in self.workspaces if w.role == role] for role in roles}

    def foosmen_xyz(
        self, alphas: Mapping[str, float], angles_rad: Mapping[str, float] | None = None
    ) -> np.ndarray:
        """Where the controlled foosmen's blob centroids are in 3-D, (11, 3), d_w.

        The centroid hangs ``blob_z_dw`` below the rod axis; a rod turned by θ (positive
        swings the feet forward, +X) carries it to ``(X + z sin θ, Y, z cos θ)``.
        """
        xy = controlled_men_xy(self.ratios, alphas, self.layout)
        theta = np.concatenate(
            [
                np.full(rod.n_men, float((angles_rad or {}).get(rod.role, 0.0)))
                for rod in self.layout.controlled
            ]
        )
        z = self.blob_z_dw
        return np.column_stack([xy[:, 0] + z * np.sin(theta), xy[:, 1], z * np.cos(theta)])

    def predict_foosmen_px(
        self, alphas: Mapping[str, float], angles_rad: Mapping[str, float] | None = None
    ) -> np.ndarray:
        """Distorted pixels where the controlled foosmen should be seen, (11, 2)."""
        return self.camera.project(self.foosmen_xyz(alphas, angles_rad))

    def ball_xy(self, uv_px: np.ndarray) -> np.ndarray:
        """Ball pixel(s) (N, 2) → table (X, Y) (N, 2) on the ball-centre plane (eq. 18–21)."""
        return self.camera.backproject_to_plane(uv_px, self.ball_z_dw)

    def ball_px(self, xy_dw: np.ndarray) -> np.ndarray:
        """Table (X, Y) of the ball (N, 2) → distorted pixels (N, 2)."""
        xy = np.atleast_2d(xy_dw)
        return self.camera.project(np.column_stack([xy, np.full(len(xy), self.ball_z_dw)]))

    def field_corners_px(self, margin_dw: float = 0.0) -> np.ndarray:
        """The topology plane's corners projected on the field plane, (4, 2), for ROI bounds."""
        d_l, z = self.ratios.d_l, self.ratios.d_h
        m = margin_dw
        pts = np.array([[-m, -m, z], [d_l + m, -m, z], [d_l + m, 1 + m, z], [-m, 1 + m, z]])
        return self.camera.project(pts)
