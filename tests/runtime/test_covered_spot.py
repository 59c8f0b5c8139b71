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


def _spot_scene(rng, ball_bgr=None, shift=0):
    """A dim purple-grey field with a pale centre line and spot (draw 11 of the grid), noisy;
    with ``ball_bgr`` a shaded ball of about that colour on the spot; ``shift``: every pixel
    brighter by that much (the light changed)."""
    img = np.full((120, 120, 3), (76, 58, 71), np.int16)
    cv2.line(img, (0, 0), (119, 119), (150, 125, 150), 4)
    cv2.circle(img, (60, 60), 7, (160, 132, 160), -1)
    if ball_bgr is not None:
        yy, xx = np.mgrid[:120, :120]
        d = np.hypot(xx - 61.0, yy - 59.0)
        shade = np.clip(1.0 - 0.5 * (d / 8.5) ** 2, 0.5, 1.0)[..., None]  # lit on top, darker at its rim
        ball = (np.array(ball_bgr, float) * shade).astype(np.int16)
        img = np.where((d <= 8.5)[..., None], ball, img)
    img = img + shift + np.rint(rng.normal(0.0, 2.0, img.shape)).astype(np.int16)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_a_ball_like_the_spot_covers_it_noise_and_light_do_not():
    from foosworld.calibration.pipeline import spot_patch_centre
    from foosworld.runtime.session import spot_covered

    rng = np.random.default_rng(0)
    before = spot_patch(_spot_scene(rng), 60.0, 60.0, 7.0)
    centre = spot_patch_centre(60.0, 60.0, 7.0)

    def covered(img):
        return spot_covered(spot_patch(img, 60.0, 60.0, 7.0), before, centre, 7.0)

    # a ball of nearly the spot's colour (it changes the disc by ~15 grey levels, less than
    # a fixed 40-level test needs): covered
    assert covered(_spot_scene(rng, ball_bgr=(172, 143, 174)))
    # the same table again, other noise; and the whole patch 25 levels brighter: not covered
    assert not covered(_spot_scene(rng))
    assert not covered(_spot_scene(rng, shift=25))
