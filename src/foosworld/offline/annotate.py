"""Annotated frames of ``foosworld track``: rods, both teams, the ball and its track, and a top view.

Pure functions of arrays (METHOD-free drawing, as :mod:`foosworld.viz`). With a world
model the model (rod axes, workspaces, our foosmen predicted at the α's read from the
image) is drawn by :func:`foosworld.viz.draw_overlay`; without one, the rod lines and
field outline the rods-first reading found (:class:`~foosworld.offline.segmodel.SegmentView`).
On top: a cross on every foosman found in this frame (in its team's colour), the ball
and its recent track, and an inset top view so a person can check at a glance that 8
rods, 11 + 11 men and the ball sit where a table has them.

Top view: with a model, table coordinates (X in rod spacings d_r, Y in d_w, METHOD §3);
without one, the rod plane mapped by the field's four corners (X in rod spacings, Y in
field widths) — no d_l is needed for it. The ball is shown on the rod plane there (its
height above it shifts it slightly in an oblique view).
"""

from __future__ import annotations

from collections import deque

import cv2
import numpy as np

from foosworld.offline.track import FrameTrack
from foosworld.runtime.tick import Tick
from foosworld.vision.ball.tracker import BallObservation, BallState
from foosworld.viz import OPPONENT_BGR, draw_overlay
from foosworld.world import WorldModel

OURS_BGR = (255, 255, 255)
BALL_BGR = (0, 215, 255)
ROD_BGR = (200, 200, 200)
TRACK_FRAMES = 25
"""Frames of the ball's track drawn (about a second at 25 fps)."""

INSET_WIDTH = 0.34
"""The top view's width over the frame's."""

END_SPACINGS = 0.6
"""The end walls beyond the keeper rods, in rod spacings (as :mod:`.scene`)."""


def _tick(ft: FrameTrack) -> Tick:
    ball = ft.ball
    if ball is None:  # before the ball was first found
        ball = BallObservation(
            BallState.LOST, None, False, False, 0.0, np.zeros(2), None, ft.time_s, (0, 0, 0, 0)
        )
    alphas = {k: v for k, v in ft.alphas.items() if v is not None}
    return Tick(ft.time_s, ball, ft.ball_xy_dw, None, alphas, {}, 0)


def _text(out: np.ndarray, text: str, org: tuple[int, int], unit: int, size: float = 0.6) -> None:
    # a dark outline from shifted copies: a thicker stroke also widens every glyph's advance
    for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, 1)):
        at = (org[0] + dx * unit, org[1] + dy * unit)
        cv2.putText(out, text, at, cv2.FONT_HERSHEY_SIMPLEX, size * unit, (0, 0, 0), unit, cv2.LINE_AA)
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, size * unit, (255, 255, 255), unit, cv2.LINE_AA)


def _pt(uv: np.ndarray) -> tuple[int, int]:
    return round(float(uv[0])), round(float(uv[1]))


def top_view_points(
    ft: FrameTrack, world: WorldModel | None
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, str]:
    """Both teams' men (11, 2) and the ball (2,) in top-view coordinates, and what the axes are.

    Top view: X in rod spacings (rod i at X = i), Y across the field (0 to 1). None where
    there is nothing to map them with.
    """
    if world is not None:
        d_r = world.ratios.d_r

        def to_top(px: np.ndarray | None) -> np.ndarray | None:
            if px is None:
                return None
            xy = world.camera.backproject_to_plane(np.asarray(px, float), world.blob_z_dw)[:, :2]
            return np.column_stack([xy[:, 0] / d_r, xy[:, 1]])

        ball = None if ft.ball_xy_dw is None else np.array([ft.ball_xy_dw[0] / d_r, ft.ball_xy_dw[1]])
        return to_top(ft.controlled_px), to_top(ft.opponent_px), ball, "table: X / d_r, Y / d_w"
    if ft.view is None:
        return None, None, None, ""
    view = ft.view
    men = [None if px is None else view.top_xy(px) for px in (ft.controlled_px, ft.opponent_px)]
    ball = None if ft.ball_px is None else view.top_xy(np.asarray(ft.ball_px, float))[0]
    return men[0], men[1], ball, "rod plane: X in rod spacings, Y in field widths"


class Annotator:
    """Draws each frame of a video in turn, keeping the ball's recent track (image and top view)."""

    def __init__(self, scale: float = 1.0, track_frames: int = TRACK_FRAMES) -> None:
        self.scale = scale
        self._track_px: deque[np.ndarray] = deque(maxlen=track_frames)
        self._track_top: deque[np.ndarray] = deque(maxlen=track_frames)
        self._segment: int | None = None

    def __call__(self, image_bgr: np.ndarray, ft: FrameTrack, world: WorldModel | None) -> np.ndarray:
        if ft.segment != self._segment:  # a new shot: the old track is in other pixels
            self._track_px.clear()
            self._track_top.clear()
            self._segment = ft.segment
        ours, theirs, ball_top, axes = top_view_points(ft, world)
        if ft.ball_px is not None:
            self._track_px.append(np.asarray(ft.ball_px, float))
            if ball_top is not None and np.all(np.isfinite(ball_top)):
                self._track_top.append(ball_top)
        out = annotate_frame(image_bgr, ft, world, self.scale, np.array(self._track_px))
        if ours is not None or theirs is not None:
            team_bgr = ft.view.team_bgr if ft.view is not None and world is None else (OURS_BGR, OPPONENT_BGR)
            _draw_top_view(out, ours, theirs, ball_top, np.array(self._track_top), team_bgr, axes)
        return out


def annotate_frame(
    image_bgr: np.ndarray,
    ft: FrameTrack,
    world: WorldModel | None,
    scale: float = 1.0,
    track_px: np.ndarray | None = None,
) -> np.ndarray:
    """The frame (H, W, 3) with the model (or the rods found) and this frame's detections.

    A new image, ``scale``× size. ``track_px`` (N, 2): the ball's recent centres, oldest first.
    """
    title = f"foosworld track  frame {ft.index}  segment {ft.segment}"
    title += f"  rods {ft.rods_found}  teams {ft.teams_found}"
    if not ft.in_view:
        title += "  (field not wholly in view: nothing identified)"
    s = float(scale)
    if world is not None:
        out = draw_overlay(image_bgr, world, _tick(ft), title=title, scale=scale)
    else:
        out = (
            cv2.resize(image_bgr, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
            if s != 1.0
            else image_bgr.copy()
        )
        unit0 = max(1, round(min(out.shape[:2]) / 540))
        _text(out, title, (10 * unit0, 24 * unit0), unit0)
        if ft.view is not None and ft.in_view:
            cv2.polylines(out, [np.round(ft.view.field_px * s).astype(np.int32)], True, (0, 0, 0), 2 * unit0)
            cv2.polylines(out, [np.round(ft.view.field_px * s).astype(np.int32)], True, (0, 255, 255), unit0)
            for rod in ft.view.rods_px:
                pts = np.round(rod[np.all(np.isfinite(rod), axis=1)] * s).astype(np.int32)
                cv2.polylines(out, [pts], False, (0, 0, 0), 3 * unit0, cv2.LINE_AA)
                cv2.polylines(out, [pts], False, ROD_BGR, unit0, cv2.LINE_AA)
    unit = max(1, round(min(out.shape[:2]) / 540))
    team_bgr = ft.view.team_bgr if ft.view is not None and world is None else (OURS_BGR, OPPONENT_BGR)
    for px, colour in zip((ft.controlled_px, ft.opponent_px), team_bgr, strict=True):
        if px is None:
            continue
        for uv in px[np.all(np.isfinite(px), axis=1)] * s:
            cv2.drawMarker(out, _pt(uv), (255, 255, 255), cv2.MARKER_CROSS, 10 * unit, 3 * unit, cv2.LINE_AA)
            cv2.drawMarker(out, _pt(uv), colour, cv2.MARKER_CROSS, 10 * unit, unit, cv2.LINE_AA)
    if track_px is not None and len(track_px) > 1:
        pts = np.round(np.asarray(track_px, float) * s).astype(np.int32)
        cv2.polylines(out, [pts], False, BALL_BGR, unit, cv2.LINE_AA)
    if ft.ball_px is not None:
        cv2.circle(out, _pt(np.asarray(ft.ball_px) * s), 9 * unit, (0, 0, 0), 3 * unit, cv2.LINE_AA)
        cv2.circle(out, _pt(np.asarray(ft.ball_px) * s), 9 * unit, BALL_BGR, unit, cv2.LINE_AA)
    return out


def _draw_top_view(
    out: np.ndarray,
    ours: np.ndarray | None,
    theirs: np.ndarray | None,
    ball: np.ndarray | None,
    track: np.ndarray,
    team_bgr: tuple[tuple[int, int, int], tuple[int, int, int]],
    axes: str,
    n_rods: int = 8,
) -> None:
    """The inset top view, drawn into ``out`` (top-right corner): field, rods, men, ball, track."""
    H, W = out.shape[:2]
    unit = max(1, round(min(H, W) / 540))
    x0, x1 = -END_SPACINGS, n_rods - 1 + END_SPACINGS
    w = int(INSET_WIDTH * W)
    pad = 6 * unit
    h = int(w / 1.7)  # a table is about 1.6–1.8 times as long as wide
    ox, oy = W - w - pad, 40 * unit
    if oy + h + 20 * unit > H:
        return

    def m(xy: np.ndarray) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy, float))
        return np.column_stack([ox + (xy[:, 0] - x0) / (x1 - x0) * w, oy + xy[:, 1] * h])

    panel = out[oy - 2 * unit : oy + h + 16 * unit, ox - 2 * unit : ox + w + 2 * unit]
    panel[:] = (0.35 * panel + 0.65 * np.array([40, 90, 40])).astype(np.uint8)
    cv2.rectangle(out, (ox, oy), (ox + w, oy + h), (255, 255, 255), unit)
    for i in range(n_rods):
        a, b = m(np.array([[i, -0.05], [i, 1.05]]))
        cv2.line(out, _pt(a), _pt(b), ROD_BGR, unit, cv2.LINE_AA)
    for men, colour in zip((ours, theirs), team_bgr, strict=True):
        if men is None:
            continue
        for p in m(men[np.all(np.isfinite(men), axis=1)]):
            cv2.circle(out, _pt(p), 4 * unit, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.circle(out, _pt(p), 3 * unit, colour, -1, cv2.LINE_AA)
    if len(track) > 1:
        cv2.polylines(out, [np.round(m(track)).astype(np.int32)], False, BALL_BGR, unit, cv2.LINE_AA)
    if ball is not None and np.all(np.isfinite(ball)):
        cv2.circle(out, _pt(m(ball)[0]), 5 * unit, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(out, _pt(m(ball)[0]), 4 * unit, BALL_BGR, -1, cv2.LINE_AA)
    _text(out, f"top view ({axes})", (ox, oy + h + 12 * unit), unit, 0.38)
