"""The centre spot a kick-off ball covered becomes a scan distractor (runtime.session)."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np

from foosworld.calibration.pipeline import spot_patch
from foosworld.runtime.session import _with_covered_spot
from foosworld.vision.ball.identify import BallIdentification
from foosworld.vision.colour import ColourModel

WHITE = ColourModel(0.0, 90.0, (0.0, 60.0), (170.0, 255.0))


def _calib(spot_bgr, uv=(100.0, 100.0), r=6.0):
    img = np.full((200, 200, 3), (90, 110, 95), np.uint8)  # a field
    cv2.line(img, (100, 0), (100, 199), (235, 235, 235), 2)  # the centre line
    cv2.circle(img, (int(uv[0]), int(uv[1])), int(r), spot_bgr, -1)
    return SimpleNamespace(
        centre_spot_px=(uv[0], uv[1], r), centre_spot_patch=spot_patch(img, uv[0], uv[1], r)
    )


def _ident(uv):
    return BallIdentification(np.asarray(uv, float), 7.0, WHITE, 0.9, (), np.zeros((0, 3)))


def test_a_ball_coloured_spot_the_ball_covered_is_a_distractor():
    out = _with_covered_spot(_ident((101.0, 99.5)), _calib((240, 240, 240)))
    assert out.distractors_px.shape == (1, 3)
    assert np.allclose(out.distractors_px[0], (100.0, 100.0, 7.0))


def test_a_spot_in_view_or_of_another_colour_is_left_to_the_identification():
    assert len(_with_covered_spot(_ident((150.0, 40.0)), _calib((240, 240, 240))).distractors_px) == 0
    assert len(_with_covered_spot(_ident((100.0, 100.0)), _calib((30, 30, 200))).distractors_px) == 0
    none = SimpleNamespace(centre_spot_px=None, centre_spot_patch=None)
    assert len(_with_covered_spot(_ident((100.0, 100.0)), none).distractors_px) == 0
