"""Annotated frames of ``foosworld track``: the estimated model, the foosmen seen, the ball.

Pure functions of arrays (METHOD-free drawing, as :mod:`foosworld.viz`): the world model
(rod axes, workspaces, our foosmen predicted at the α's read from the image) is drawn by
:func:`foosworld.viz.draw_overlay`; on top, a cross on every foosman detected in this
frame (ours white, the opponent's grey).
"""

from __future__ import annotations

import cv2
import numpy as np

from foosworld.offline.track import FrameTrack
from foosworld.runtime.tick import Tick
from foosworld.vision.ball.tracker import BallObservation, BallState
from foosworld.viz import OPPONENT_BGR, draw_overlay
from foosworld.world import WorldModel

OURS_BGR = (255, 255, 255)


def _tick(ft: FrameTrack) -> Tick:
    ball = ft.ball
    if ball is None:  # before the ball was first found
        ball = BallObservation(
            BallState.LOST, None, False, False, 0.0, np.zeros(2), None, ft.time_s, (0, 0, 0, 0)
        )
    alphas = {k: v for k, v in ft.alphas.items() if v is not None}
    return Tick(ft.time_s, ball, ft.ball_xy_dw, None, alphas, {}, 0)


def annotate_frame(
    image_bgr: np.ndarray, ft: FrameTrack, world: WorldModel | None, scale: float = 1.0
) -> np.ndarray:
    """The frame (H, W, 3) with the model and this frame's detections; a new image, ``scale``× size.

    Without a model (``world`` None): this frame's men of both teams and what the
    rods-first reading says (segment, rods, teams, whether the field is in view).
    """
    title = f"foosworld track  frame {ft.index}  segment {ft.segment}"
    title += f"  rods {ft.rods_found}  teams {ft.teams_found}"
    if not ft.in_view:
        title += "  (field not wholly in view)"
    if world is not None:
        out = draw_overlay(image_bgr, world, _tick(ft), title=title, scale=scale)
    else:
        out = cv2.resize(image_bgr, None, fx=scale, fy=scale) if scale != 1.0 else image_bgr.copy()
        unit0 = max(1, round(min(out.shape[:2]) / 540))
        cv2.putText(
            out, title, (10 * unit0, 24 * unit0), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * unit0, (0, 0, 0), 4 * unit0
        )
        cv2.putText(
            out,
            title,
            (10 * unit0, 24 * unit0),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.6 * unit0,
            (255, 255, 255),
            unit0,
        )
    unit = max(1, round(min(out.shape[:2]) / 540))
    for px, colour in ((ft.controlled_px, OURS_BGR), (ft.opponent_px, OPPONENT_BGR)):
        if px is None:
            continue
        for uv in px[np.all(np.isfinite(px), axis=1)] * scale:
            p = (round(float(uv[0])), round(float(uv[1])))
            cv2.drawMarker(out, p, (0, 0, 0), cv2.MARKER_CROSS, 8 * unit, 3 * unit, cv2.LINE_AA)
            cv2.drawMarker(out, p, colour, cv2.MARKER_CROSS, 8 * unit, unit, cv2.LINE_AA)
    return out
