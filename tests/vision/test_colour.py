"""ColourModel: hue wrap-around, robust learning, light tolerance, distances (METHOD §5)."""

from __future__ import annotations

from fractions import Fraction

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from foosworld.vision.colour import ColourModel, hex_to_bgr, hue_difference


def _hsv_image(h: float, s: float, v: float, shape: tuple[int, int] = (4, 4)) -> np.ndarray:
    return np.full((*shape, 3), (h, s, v), np.uint8)


def _bgr_of(h: float, s: float, v: float) -> np.ndarray:
    return cv2.cvtColor(_hsv_image(h, s, v, (1, 1)), cv2.COLOR_HSV2BGR)


def test_hue_difference_wraps() -> None:
    assert hue_difference(178, 2) == pytest.approx(-4)
    assert hue_difference(2, 178) == pytest.approx(4)
    assert hue_difference(90, 0) == pytest.approx(-90)


def test_red_mask_spans_the_hue_wrap() -> None:
    red = ColourModel.from_hex("#c62828")
    assert red.hue_centre < 5 or red.hue_centre > 175
    for h in (176, 179, 0, 3):
        assert red.mask_hsv(_hsv_image(h, 200, 180)).all(), h
    assert not red.mask_hsv(_hsv_image(30, 200, 180)).any()  # yellow
    assert not red.mask_hsv(_hsv_image(0, 10, 180)).any()  # grey-pink, no saturation


def test_mask_survives_shadow_but_rejects_other_hues() -> None:
    blue = ColourModel.from_hex("#1565c0")
    img = np.concatenate([_bgr_of(105, 220, 200), _bgr_of(105, 220, 80), _bgr_of(60, 220, 200)], axis=1)
    assert blue.mask(img).ravel().tolist() == [255, 255, 0]


def test_from_pixels_is_robust_to_outliers() -> None:
    rng = np.random.default_rng(0)
    hsv = np.column_stack(
        [rng.normal(120, 2.0, 2000) % 180, rng.normal(200, 15, 2000), rng.uniform(60, 240, 2000)]
    ).clip(0, 255)
    hsv[:40, 0] = 30  # 2% of another colour (a reflection, a neighbour's edge)
    m = ColourModel.from_pixels(hsv.astype(np.uint8), space="hsv")
    assert m.hue_centre == pytest.approx(120, abs=1.0)
    assert m.hue_halfwidth < 15
    assert m.contains_hsv(np.array([120, 200, 40])).item()  # darker than every example
    assert not m.contains_hsv(np.array([30, 200, 150])).item()


def test_from_pixels_near_red_wrap() -> None:
    rng = np.random.default_rng(1)
    h = rng.normal(0, 3, 1000) % 180
    hsv = np.column_stack([h, np.full(1000, 210), np.full(1000, 180)]).astype(np.uint8)
    m = ColourModel.from_pixels(hsv, space="hsv")
    assert abs(hue_difference(m.hue_centre, 0)) < 1.5
    assert m.mask_hsv(hsv.reshape(-1, 1, 3)).mean() > 250


def test_achromatic_teams() -> None:
    white = ColourModel.from_hex("#f0f0f0")
    black = ColourModel.from_hex("#202020")
    assert white.achromatic and black.achromatic
    assert white.mask_hsv(_hsv_image(77, 5, 235)).all()
    assert not white.mask_hsv(_hsv_image(0, 200, 235)).any()
    assert white.distance(black) > 1 and white.distance(white) < 1


def test_distance_orders_colours() -> None:
    red, orange, blue = (ColourModel.from_hex(c) for c in ("#c62828", "#ef6c00", "#1565c0"))
    assert red.distance(red) == 0
    assert red.distance(blue) > red.distance(orange) > 0
    assert red.distance(blue) == pytest.approx(blue.distance(red))


def test_from_hex_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="#rrggbb"):
        ColourModel.from_hex("red")


ALL_HUES_HSV = np.stack([np.arange(180), np.full(180, 200), np.full(180, 200)], axis=-1)[None].astype(
    np.uint8
)
"""(1, 180, 3): every 8-bit hue once, well saturated and lit."""


def _circular_distance(h: int, centre: float) -> Fraction:
    """Exact distance of 8-bit hue ``h`` from ``centre`` around the 180-unit hue circle."""
    d = abs(Fraction(h) - Fraction(centre)) % 180
    return min(d, 180 - d)


@given(
    centre=st.floats(0.0, 180.0, exclude_max=True, allow_nan=False),
    halfwidth=st.floats(0.0, 89.99, allow_nan=False),
)
@settings(max_examples=400, deadline=None)
def test_mask_accepts_exactly_the_hues_within_the_halfwidth(centre: float, halfwidth: float) -> None:
    """Every 8-bit hue 0…179 is in the mask iff it lies within the half-width of the centre,
    wrapping at 180; only a hue within 1e-9 of the interval's edge may go either way (float
    rounding). The image mask and the per-pixel membership agree on every hue."""
    m = ColourModel(centre, halfwidth, (100.0, 255.0), (100.0, 255.0))
    got = m.mask_hsv(ALL_HUES_HSV)[0] > 0
    dist = [_circular_distance(h, centre) for h in range(180)]
    want = np.array([d <= Fraction(halfwidth) for d in dist])
    clear = np.array([abs(d - Fraction(halfwidth)) > Fraction(1, 10**9) for d in dist])
    assert got[clear].tolist() == want[clear].tolist()
    assert m.contains_hsv(ALL_HUES_HSV[0]).tolist() == got.tolist()


@pytest.mark.parametrize("centre", [175.0, 176.3, 178.9])
def test_interval_ending_just_below_180_does_not_accept_every_hue(centre: float) -> None:
    """``centre + halfwidth`` in (179, 180): the mask once took the empty wrapped part as 0…255."""
    m = ColourModel(centre, 179.5 - centre, (100.0, 255.0), (100.0, 255.0))
    got = np.flatnonzero(m.mask_hsv(ALL_HUES_HSV)[0])
    assert got.min() >= 170 and got.max() == 179


def test_hex_colours_read_in_opencv_channel_order_and_bad_ones_say_what_is_wanted():
    assert hex_to_bgr("#ff8000") == (0, 128, 255)
    assert hex_to_bgr(" #0A0b0C ") == (12, 11, 10)
    for bad in ("ff8000", "#ff80", "red"):
        with pytest.raises(ValueError, match="#rrggbb"):
            hex_to_bgr(bad)


def test_image_mask_is_the_hsv_box_on_any_shape():
    # ColourModel.mask (one row, array bounds) against the definition: cv2 HSV, then mask_hsv
    rng = np.random.default_rng(5)
    for _ in range(100):
        c = ColourModel(
            float(rng.uniform(0, 180)),
            float(rng.uniform(3, 95)),
            (float(rng.uniform(0, 120)), 255.0),
            (float(rng.uniform(0, 100)), float(rng.uniform(150, 255))),
        )
        image = rng.integers(0, 256, (int(rng.integers(1, 40)), int(rng.integers(1, 40)), 3), np.uint8)
        strided = image[::2, ::3]
        for im in (image, strided):
            expected = c.mask_hsv(cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_BGR2HSV))
            np.testing.assert_array_equal(c.mask(im), expected)


def test_black_ball_is_achromatic_whatever_its_tint() -> None:
    """A black ball's pixels read saturated (a ratio of small numbers) with the hue of what it
    reflects: its colour is black, held whatever the tint, and the field stays out."""
    rng = np.random.default_rng(3)
    models, pixels = [], []
    for tint in ((0, 7, 2), (8, 2, 0)):  # BGR: the green field's reflection, a blue one
        base = rng.uniform(12, 40, (300, 1))  # shaded side to lit side
        bgr = np.clip(base + np.array(tint) + rng.normal(0, 1.0, (300, 3)), 0, 255).astype(np.uint8)
        hsv = cv2.cvtColor(bgr.reshape(-1, 1, 3), cv2.COLOR_BGR2HSV).reshape(-1, 3)
        assert np.median(hsv[:, 1]) > 50  # saturated by the HSV formula: the old test called it a colour
        models.append(ColourModel.from_ball_pixels(bgr))
        pixels.append(hsv.reshape(-1, 1, 3))
    field = cv2.cvtColor(np.full((1, 1, 3), (30, 90, 35), np.uint8), cv2.COLOR_BGR2HSV)  # dark green
    for model in models:
        assert model.achromatic
        for hsv in pixels:
            assert np.mean(model.mask_hsv(hsv) > 0) >= 0.95
        assert not model.mask_hsv(field).any()


def test_black_ball_is_told_from_a_coloured_thing_in_deep_shadow() -> None:
    """A foosman's body under its rod in dim light is as dark as a black ball, and its hue and
    saturation are as noisy; its chroma (max − min of BGR) is not: the ball stays grey."""
    rng = np.random.default_rng(5)
    tint = np.array([1.0, 4.0, 0.0])  # BGR: the green field reflected
    ball = np.clip(rng.uniform(8, 22, (400, 1)) + tint + rng.normal(0, 1.5, (400, 3)), 0, 255)
    ball = ball.astype(np.uint8)
    model = ColourModel.from_ball_pixels(ball)
    assert model.achromatic and model.sat_range == (0.0, 255.0)  # saturation is noise here
    assert model.chroma_max < 255
    maroon = np.array([12.0, 4.0, 22.0])  # BGR: a red team's shaded chest, value 22 like the ball's lit side
    shadow = np.clip(maroon * rng.uniform(0.7, 1.0, (400, 1)) + rng.normal(0, 1.5, (400, 3)), 0, 255)
    shadow_hsv = cv2.cvtColor(shadow.astype(np.uint8).reshape(-1, 1, 3), cv2.COLOR_BGR2HSV)
    ball_hsv = cv2.cvtColor(ball.reshape(-1, 1, 3), cv2.COLOR_BGR2HSV)
    assert np.mean(model.mask_hsv(ball_hsv) > 0) >= 0.95
    assert np.mean(model.mask_hsv(shadow_hsv) > 0) <= 1 / 3  # what is left is in pieces, not a disc
    # without the bound the shadow is all "black ball"
    unbounded = ColourModel(model.hue_centre, model.hue_halfwidth, model.sat_range, model.val_range)
    assert np.mean(unbounded.mask_hsv(shadow_hsv) > 0) >= 0.9


def _blue(v: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """HSV pixels (N, 3) of one blue hue (≈ 106) and saturation, at the values ``v``."""
    n = len(v)
    return np.column_stack([rng.normal(106.0, 1.5, n), rng.normal(210.0, 6.0, n), v]).clip(0, 255)


def test_a_team_sharing_the_field_s_hue_is_parted_from_it_by_brightness() -> None:
    # bright blue men on a darker blue field: hue cannot tell them apart, value can; the
    # learned model's shadow slack takes in the field, the parted one leaves it out
    rng = np.random.default_rng(0)
    men = _blue(rng.normal(185.0, 8.0, 2000), rng)
    field = _blue(rng.normal(135.0, 6.0, 40000), rng)
    model = ColourModel.from_pixels(men, space="hsv")
    assert model.contains_hsv(field).mean() > 0.9
    parted = model.apart_from(men, field, max_other=200)
    assert parted.contains_hsv(field).sum() <= 200
    assert parted.contains_hsv(men).mean() >= 0.95
    assert parted.hue_centre == model.hue_centre and parted.hue_halfwidth == model.hue_halfwidth


def test_a_colour_that_cannot_be_parted_from_the_background_is_kept_as_it_is() -> None:
    rng = np.random.default_rng(1)
    men = _blue(rng.normal(150.0, 20.0, 2000), rng)
    field = _blue(rng.normal(150.0, 20.0, 40000), rng)  # the same colour: nothing parts them
    model = ColourModel.from_pixels(men, space="hsv")
    assert model.apart_from(men, field, max_other=200) == model
    # little of the background in the model: nothing to part
    assert model.apart_from(men, field[:100], max_other=200) == model
