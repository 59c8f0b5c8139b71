"""Ball vision (METHOD §5): first identification by shape, then ROI tracking by colour.

Round trips on synthetic frames (``ball_synthetic``, beside this file): paint a table
with a Camera (pose + barrel distortion), place the ball at a known table position,
compare the pixel the vision reports with the projection of the ball's centre.
"""

from __future__ import annotations

import functools
import logging

import cv2
import numpy as np
import pytest
from ball_synthetic import (
    ListFrameSource,
    SyntheticRenderer,
    SyntheticTable,
    default_camera,
    hex_bgr,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from foosworld.errors import CalibrationError
from foosworld.interfaces import Frame
from foosworld.vision.ball.identify import BallIdentificationError, centre_markings_px, identify_ball
from foosworld.vision.ball.tracker import BallState, BallTracker, BallTrackerConfig
from foosworld.vision.colour import ColourModel

WHITE, ORANGE, YELLOW = "#fafafa", "#ff7f00", "#ffd600"


@functools.cache
def renderer(pose: str, ball_color: str, size=(640, 480), seed: int = 3, **table_kw) -> SyntheticRenderer:
    table = SyntheticTable(ball_color=ball_color, **table_kw)
    return SyntheticRenderer(default_camera(pose, size), table, seed=seed)


def team_colours(r: SyntheticRenderer) -> list[ColourModel]:
    """Team colour models learned from the painted foosmen (what §5's foosmen step gives)."""
    bg = r.background_bgr
    out = []
    for hx in r.table.team_colors:
        ref = np.array(hex_bgr(hx), float)
        sel = (r._cov > 0.99) & (np.abs(bg.astype(float) - ref * r._gain[..., None]).max(axis=2) < 40)
        out.append(ColourModel.from_ball_pixels(bg[sel]))
    return out


def markings(r: SyntheticRenderer):
    t = r.table
    return centre_markings_px(
        r.camera, t.ratios, spot_radius_dw=t.centre_spot_radius_dw, circle_radius_dw=t.centre_circle_radius_dw
    )


def identify(r: SyntheticRenderer, xy, **kw):
    xy = np.asarray(xy, float)
    return identify_ball(
        r.render(xy),
        r.field_polygon_px(),
        1.1 * r.ball_radius_px(xy),  # a foosman's width is only close to the ball's (invariant 8)
        markings=markings(r),
        exclude_colours=team_colours(r),
        **kw,
    )


# -- first identification by shape ------------------------------------------------------


WHITE_KNOWN_HARD = {("side", (1.05, 0.2)), ("oblique", (0.6, 0.5))}
"""White ball whose shaded side shares the grey palette colour of a rod it touches in the
image: the region is not round and the edge contour merges (see the module docstring of
foosworld.vision.ball: known limitation)."""


@pytest.mark.parametrize("pose", ["top", "oblique", "side"])
@pytest.mark.parametrize("color", [WHITE, ORANGE, YELLOW])
@pytest.mark.parametrize("xy", [(1.05, 0.2), (1.29, 0.6), (0.6, 0.5)])
def test_identify_finds_the_ball_sub_pixel(pose, color, xy):
    if color == WHITE and (pose, xy) in WHITE_KNOWN_HARD:
        pytest.xfail("white ball touching a grey rod in the image (known limitation)")
    r = renderer(pose, color)
    assert r.ball_visibility(np.array(xy)) > 0.999
    res = identify(r, xy)
    err = np.linalg.norm(res.uv_px - r.ball_px(np.array(xy)))
    assert err < 1.0, f"{pose} {color} {xy}: {err:.2f} px"
    assert abs(res.radius_px / r.ball_radius_px(np.array(xy)) - 1) < 0.15
    assert 0 < res.confidence <= 1


def test_identify_large_portrait_frame_with_strong_barrel():
    r = renderer("oblique", ORANGE, size=(1080, 1440))
    xy = np.array([1.29, 0.6])
    res = identify(r, xy)
    assert np.linalg.norm(res.uv_px - r.ball_px(xy)) < 1.0


def test_identify_ball_on_centre_spot_at_kickoff():
    """The ball on the centre spot is the ball, not the spot: its size differs."""
    r = renderer("top", ORANGE)
    xy = r.table.centre_xy_dw
    res = identify(r, xy)
    assert np.linalg.norm(res.uv_px - r.ball_px(xy)) < 1.0


def test_white_ball_is_not_the_ball_sized_white_centre_spot():
    """A white spot exactly the ball's size: the given marking excludes it; without it, ambiguity."""
    r = renderer("top", WHITE, centre_spot_radius_dw=0.0234)
    xy = np.array([1.05, 0.2])
    res = identify(r, xy)
    assert np.linalg.norm(res.uv_px - r.ball_px(xy)) < 1.0
    spot = r.camera.project(np.array([[*r.table.centre_xy_dw, r.table.field_z_dw]]))[0]
    assert any(c.rejected == "at the centre spot" and np.hypot(*(c.uv_px - spot)) < 3 for c in res.candidates)


def test_two_equally_good_balls_are_an_error_not_a_guess():
    r = renderer("top", ORANGE)
    a, b = np.array([1.05, 0.2]), np.array([1.29, 0.6])
    img = r.render(a)
    img_b = r.render(b)
    u, v = np.round(r.ball_px(b)).astype(int)
    img[v - 12 : v + 13, u - 12 : u + 13] = img_b[v - 12 : v + 13, u - 12 : u + 13]
    with pytest.raises(BallIdentificationError, match="equally good round objects") as info:
        identify_ball(img, r.field_polygon_px(), 1.1 * r.ball_radius_px(a), exclude_colours=team_colours(r))
    assert len(info.value.candidates) > 2


def test_no_ball_gives_a_clear_error():
    r = renderer("oblique", ORANGE)
    with pytest.raises(
        BallIdentificationError, match="no round object of the expected size .* is the ball on the table"
    ):
        identify_ball(
            r.render(None), r.field_polygon_px(), 8.0, markings=markings(r), exclude_colours=team_colours(r)
        )
    assert issubclass(BallIdentificationError, CalibrationError)


def test_a_ball_of_a_team_colour_is_an_error_that_says_so():
    r = renderer("top", "#c62828")  # the red team's own colour
    xy = np.array([1.05, 0.2])
    with pytest.raises(BallIdentificationError, match="play with a ball of another colour"):
        identify(r, xy)
    identify(renderer("top", ORANGE), xy)  # another colour: found


def test_wrong_expected_size_is_reported():
    r = renderer("top", ORANGE)
    xy = np.array([1.05, 0.2])
    with pytest.raises(BallIdentificationError, match="expected size"):
        identify_ball(
            r.render(xy), r.field_polygon_px(), 4.0 * r.ball_radius_px(xy), exclude_colours=team_colours(r)
        )


def test_ball_outside_the_field_polygon_is_dropped():
    r = renderer("top", ORANGE)
    xy = np.array([1.05, 0.2])
    img = r.render(xy)
    uv = r.ball_px(xy)
    # A field polygon that excludes the ball's half of the table.
    poly = r.field_polygon_px()
    keep = poly[np.linalg.norm(poly - uv, axis=1) > 0]
    cut = np.array([[0, 0], [uv[0] - 40, 0], [uv[0] - 40, 480], [0, 480]], float)
    with pytest.raises(BallIdentificationError, match="no round object"):
        identify_ball(img, cut, 1.1 * r.ball_radius_px(xy), exclude_colours=team_colours(r))
    assert len(keep) > 0


def test_identification_is_deterministic():
    r = renderer("side", YELLOW)
    img = r.render(np.array([1.29, 0.6]))
    a = identify_ball(img, r.field_polygon_px(), 8.0, rng=7)
    b = identify_ball(img, r.field_polygon_px(), 8.0, rng=np.random.default_rng(7))
    assert np.array_equal(a.uv_px, b.uv_px) and a.colour == b.colour


# -- colour model ------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    hue=st.integers(0, 179), sat=st.integers(90, 255), val=st.integers(120, 255), seed=st.integers(0, 2**16)
)
def test_colour_model_holds_its_own_shaded_pixels_across_hue_wrap(hue, sat, val, seed):
    """Learned from a shaded disc of one hue (incl. reds across 0/180), the mask keeps ≥ 90 %."""
    import cv2

    rng = np.random.default_rng(seed)
    shade = rng.uniform(0.55, 1.0, 400)
    h = (hue + rng.normal(0, 1.5, 400)) % 180
    hsv = np.column_stack([h, np.full(400, sat), val * shade]).clip(0, 255).astype(np.uint8)
    bgr = cv2.cvtColor(hsv.reshape(-1, 1, 3), cv2.COLOR_HSV2BGR)
    model = ColourModel.from_ball_pixels(bgr)
    back = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    assert np.mean(model.mask_hsv(back) > 0) >= 0.9
    if not model.achromatic:
        far = back.copy()
        far[..., 0] = (far[..., 0].astype(int) + 60) % 180  # another team's hue
        assert np.mean(model.mask_hsv(far) > 0) < 0.05


# -- tracking ------------------------------------------------------------------------------


def _path(p0, p1, n):
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return [p0 + (p1 - p0) * i / (n - 1) for i in range(n)]


def _tracker_for(r, xy0, **cfg):
    res = identify(r, xy0)
    return BallTracker.from_identification(
        res, r.field_polygon_px(), r.camera.image_size_px, timestamp_s=0.0, config=BallTrackerConfig(**cfg)
    )


@pytest.mark.parametrize("pose", ["top", "side"])
@pytest.mark.parametrize("color", [ORANGE, YELLOW])
def test_tracking_follows_a_moving_ball(pose, color):
    """~1.5 m/s diagonally across rods, foosmen and lines at 100 Hz."""
    r = renderer(pose, color)
    path = _path((0.35, 0.2), (1.4, 0.85), 60)
    images = [r.render(p) for p in path]
    src = ListFrameSource(images, period_s=0.01)
    src.index = 1
    tr = _tracker_for(r, path[0])
    full_err, seen = [], 0
    for i in range(1, len(path)):
        ob = tr.step(src)
        truth = r.ball_px(path[i])
        if ob.visible:
            seen += 1
            assert np.linalg.norm(ob.uv_px - truth) < 8.0  # also when partly hidden
            if r.ball_visibility(path[i]) > 0.999:
                full_err.append(np.linalg.norm(ob.uv_px - truth))
                assert not ob.partial
        assert ob.state in (BallState.TRACKING, BallState.OCCLUDED)
    assert max(full_err) < 0.5, f"max error {max(full_err):.3f} px"
    assert seen >= 0.85 * (len(path) - 1)  # the rest: (almost) hidden under rods


@pytest.mark.parametrize("color", [ORANGE, WHITE])
def test_first_look_near_the_prediction_changes_no_answer(color):
    """The first look (a window of 1.6 r around the prediction) is only a shortcut: on a path
    across rods, foosmen and lines, the tracker answers as when it looks at the whole ROI."""
    r = renderer("oblique", color)
    path = _path((0.35, 0.2), (1.4, 0.85), 40)
    images = [r.render(p) for p in path]
    answers = []
    for factor in (1.6, None):
        src = ListFrameSource(images, period_s=0.01)
        src.index = 1
        tr = _tracker_for(r, path[0], first_look_factor=factor)
        answers.append([tr.step(src) for _ in range(1, len(path))])
    fast, whole = answers
    assert [o.state for o in fast] == [o.state for o in whole]
    assert [o.partial for o in fast] == [o.partial for o in whole]
    for a, b in zip(fast, whole, strict=True):
        assert (a.uv_px is None) == (b.uv_px is None)
        if a.uv_px is not None:
            np.testing.assert_allclose(a.uv_px, b.uv_px, atol=1e-9)
        assert a.roi_px == b.roi_px


def test_white_ball_tracked_along_a_path_clear_of_lines():
    r = renderer("oblique", WHITE)
    path = _path((1.05, 0.2), (1.29, 0.6), 30)
    src = ListFrameSource([r.render(p) for p in path], period_s=0.005)
    src.index = 1
    tr = _tracker_for(r, path[0], nominal_period_s=0.005)
    for i in range(1, len(path)):
        ob = tr.step(src)
        if r.ball_visibility(path[i]) > 0.999:
            assert ob.visible and np.linalg.norm(ob.uv_px - r.ball_px(path[i])) < 0.5


def test_velocity_and_prediction_from_timestamps():
    r = renderer("top", ORANGE)
    path = _path((1.0, 0.15), (1.1, 0.3), 20)  # between rods 4 and 5: fully visible
    assert all(r.ball_visibility(p) > 0.999 for p in path)
    period = 0.004  # 250 Hz
    src = ListFrameSource([r.render(p) for p in path], period_s=period)
    src.index = 1
    tr = _tracker_for(r, path[0], nominal_period_s=period)
    for _ in range(1, len(path)):
        ob = tr.step(src)
    v_true = (r.ball_px(path[-1]) - r.ball_px(path[-2])) / period
    assert np.linalg.norm(ob.velocity_px_s - v_true) < 0.05 * np.linalg.norm(v_true)
    assert abs(tr.period_s - period) < 1e-4
    nxt = path[-1] + (path[-1] - path[-2])
    assert np.linalg.norm(ob.predicted_uv_px - r.ball_px(nxt)) < 1.0


def test_lost_after_a_jump_then_found_by_the_roi_scan():
    r = renderer("top", ORANGE)
    a, b = np.array([0.35, 0.3]), np.array([1.29, 0.6])  # far apart; both fully visible
    n_before, n_after = 3, 80
    images = [r.render(a)] * n_before + [r.render(b)] * n_after
    src = ListFrameSource(images, period_s=0.01)
    src.index = 1
    cfg = dict(occluded_frames=5)
    tr = _tracker_for(r, a, **cfg)
    n_tiles = len(tr.scan_tiles_px)
    states = []
    for _ in range(n_before + n_after - 1):
        ob = tr.step(src)
        states.append(ob.state)
        if ob.state == BallState.FOUND:
            break
    assert BallState.OCCLUDED in states and BallState.LOST in states
    i_jump = n_before - 1
    assert states[i_jump : i_jump + 5] == [BallState.OCCLUDED] * 5
    assert states[-1] == BallState.FOUND
    bound = 5 + n_tiles + n_tiles // tr.config.revisit_every + 2
    assert len(states) - i_jump <= bound, f"found after {len(states) - i_jump} frames (bound {bound})"
    assert np.linalg.norm(ob.uv_px - r.ball_px(b)) < 0.5
    ob = tr.step(src)
    assert ob.state == BallState.TRACKING


def test_hidden_behind_a_foosman_is_occluded_then_recovered():
    """A big foosman painted over the ball's path hides it completely for several frames."""
    from ball_synthetic import SyntheticRenderer as SR

    base = renderer("top", ORANGE)
    hide_xy = np.array([1.05, 0.35])
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    z = base.table.ratios.d_r * 0.25
    outline = np.column_stack([hide_xy[0] + 0.04 * np.cos(a), hide_xy[1] + 0.06 * np.sin(a), np.full(48, z)])
    r = SR(base.camera, base.table, seed=3, extra_occluders=[(outline, base.table.team_colors[1])])
    path = _path((1.05, 0.15), (1.05, 0.55), 41)
    vis = np.array([r.ball_visibility(p) for p in path])
    assert (vis == 0).sum() >= 4
    src = ListFrameSource([r.render(p) for p in path], period_s=0.01)
    src.index = 1
    tr = _tracker_for(r, path[0], occluded_frames=30)
    obs = [tr.step(src) for _ in range(1, len(path))]
    hidden = [ob for ob, v in zip(obs, vis[1:], strict=True) if v == 0]
    assert all(ob.state == BallState.OCCLUDED and not ob.visible for ob in hidden)
    held = hidden[0].uv_px
    assert all(np.array_equal(ob.uv_px, held) for ob in hidden)  # last position kept
    assert any(ob.partial for ob, v in zip(obs, vis[1:], strict=True) if 0.3 < v < 0.95)
    last = obs[-1]
    assert last.state == BallState.TRACKING and last.visible
    assert np.linalg.norm(last.uv_px - r.ball_px(path[-1])) < 0.5


def test_unreadable_frame_is_skipped_with_a_warning(caplog):
    r = renderer("top", ORANGE)
    path = _path((1.0, 0.15), (1.1, 0.3), 8)
    images = [r.render(p) for p in path]
    images[4] = None  # the camera returns garbage once
    src = ListFrameSource(images, period_s=0.01)
    src.index = 1
    tr = _tracker_for(r, path[0])
    with caplog.at_level(logging.WARNING, logger="foosworld.vision.ball.tracker"):
        obs = [tr.step(src) for _ in range(1, len(path))]
    bad = obs[3]
    assert bad.skipped and bad.state == BallState.TRACKING
    assert np.array_equal(bad.uv_px, obs[2].uv_px)
    assert "unreadable" in caplog.text
    assert all(ob.visible and ob.state == BallState.TRACKING for i, ob in enumerate(obs) if i != 3)
    assert np.linalg.norm(obs[-1].uv_px - r.ball_px(path[-1])) < 0.5
    # An empty image or None handed to update() is skipped the same way.
    before = tr.state, tr.uv_px
    tr.next_roi()
    assert tr.update(Frame(np.zeros((0, 0, 3), np.uint8), 1.0, (0, 0, 0, 0))).skipped
    assert tr.update(None).skipped
    assert (tr.state, tuple(tr.uv_px)) == (before[0], tuple(before[1]))


def test_update_with_a_full_frame_crops_to_the_roi():
    r = renderer("side", YELLOW)
    xy = np.array([1.29, 0.6])
    tr = _tracker_for(r, xy)
    roi = tr.next_roi()
    ob = tr.update(Frame(r.render(xy), 0.01, (0, 0, 640, 480)))
    assert ob.roi_px == roi and ob.visible
    assert np.linalg.norm(ob.uv_px - r.ball_px(xy)) < 0.5


def test_scan_tiles_cover_the_field_and_stay_small():
    r = renderer("oblique", ORANGE)
    tr = _tracker_for(r, np.array([1.29, 0.6]))
    rad = tr.radius_px
    poly = r.field_polygon_px()
    lo, hi = poly.min(0), poly.max(0)
    rng = np.random.default_rng(0)
    import cv2

    for _ in range(300):
        p = lo + rng.random(2) * (hi - lo)
        if cv2.pointPolygonTest(poly.astype(np.float32), (float(p[0]), float(p[1])), False) < 0:
            continue
        # some tile contains the whole ball disc around p
        assert any(
            x + rad <= p[0] <= x + w - rad and y + rad <= p[1] <= y + h - rad
            for x, y, w, h in tr.scan_tiles_px
        ) or (p[0] < rad or p[1] < rad)
    assert all(w * h <= 320 * 320 for _, _, w, h in tr.scan_tiles_px)


def test_roi_is_small_and_contains_the_next_position():
    r = renderer("top", ORANGE)
    tr = _tracker_for(r, np.array([1.05, 0.2]))
    x, y, w, h = tr.next_roi()
    # ball radius ~7 px, max speed 180 diameters/s at 100 Hz: ±(1.6 r + 1.8 · 2r)
    assert w * h < 100 * 100
    uv = tr.uv_px
    assert x <= uv[0] <= x + w and y <= uv[1] <= y + h


def test_opening_only_where_it_can_leave_anything_equals_the_whole_opening(monkeypatch):
    """A lost ball's scan opens its mask only around what survives a cheaper erosion; the
    result is the whole image's opening, pixel for pixel."""
    import cv2

    from foosworld.vision.ball import measure

    real = cv2.morphologyEx
    calls: list[tuple[int, ...]] = []

    def spy(img, *a, **kw):
        calls.append(img.shape)
        return real(img, *a, **kw)

    monkeypatch.setattr(measure.cv2, "morphologyEx", spy)
    rng = np.random.default_rng(3)
    windows = 0
    for trial in range(30):
        r = float(rng.uniform(4, 14))
        k = max(3, int(round(1.1 * r)) | 1)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        mask = np.zeros((360, 640), np.uint8)
        for _ in range(int(rng.integers(1, 8))):  # balls, some on a line or the border
            c = rng.uniform([-10, -10], [650, 370])
            cv2.circle(mask, (int(c[0]), int(c[1])), int(rng.uniform(0.4, 1.4) * r), 255, -1)
        for _ in range(int(rng.integers(0, 5))):  # lines thinner than the ball, and specks
            p, q = rng.uniform([0, 0], [640, 360], size=(2, 2)).astype(int)
            cv2.line(mask, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), 255, int(rng.integers(1, 4)))
        if trial % 5 == 0:
            cv2.rectangle(mask, (0, 300), (640, 360), 255, -1)  # a big region along the border
        mask[rng.random(mask.shape) < 0.002] = 255
        calls.clear()
        got = measure._open_blobs(mask, kernel)
        np.testing.assert_array_equal(got, real(mask, cv2.MORPH_OPEN, kernel))
        windows += (360, 640) not in calls
    assert windows >= 15  # most masks were opened in windows, not whole


def _hsv_image(field_hsv, ball_hsv, r=8.0, size=200):
    import cv2

    hsv = np.zeros((size, size, 3), np.uint8)
    hsv[:] = field_hsv
    cv2.circle(hsv, (size // 2, size // 2), int(r), tuple(int(c) for c in ball_hsv), -1)
    shade = tuple(int(c) for c in (ball_hsv[0], ball_hsv[1], int(0.85 * ball_hsv[2])))
    cv2.ellipse(hsv, (size // 2, size // 2), (int(r), int(r)), 0, 0, 180, shade, -1)  # its shaded half
    img = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    return np.clip(img.astype(float) + np.random.default_rng(0).normal(0, 2, img.shape), 0, 255).astype(
        np.uint8
    )


def test_a_ball_of_the_fields_hue_is_told_from_it_by_brightness():
    """Under a warm light a white ball and a grey field share a hue and a saturation: the
    learned colour must not take in the field (it did: 97 % of a frame, radius 101 px)."""
    from foosworld.vision.ball.identify import _refine

    img = _hsv_image((15, 90, 120), (15, 85, 235))
    uv, r, colour = _refine(img, np.array([100.0, 100.0]), 8.0)
    field = colour.mask(img)[:, :40]
    assert field.mean() / 255 < 0.01
    assert r == pytest.approx(8.0, rel=0.15)
    assert np.hypot(*(uv - 100.0)) < 1.0
    assert colour.mask(img)[92:109, 92:109].mean() / 255 > 0.5  # its shaded half too


def test_a_ball_apart_from_the_field_keeps_its_colour():
    from foosworld.vision.ball.identify import _apart_from_field
    from foosworld.vision.colour import ColourModel

    img = _hsv_image((60, 150, 110), (15, 85, 235))  # the same ball on a green field
    colour = ColourModel.from_ball_pixels(img[95:105, 95:105])
    assert _apart_from_field(colour, img, np.array([100.0, 100.0]), 8.0) == colour


def test_a_ball_a_few_pixels_across_still_gets_its_colour_learned() -> None:
    """A far camera: a ball of radius 1.8 px leaves 4 pixels in 0.7 of its radius; its colour
    comes from a disc of 2 px instead (it raised a bare ValueError, a crash in the grid)."""
    import cv2

    from foosworld.vision.ball.identify import _refine

    img = np.full((60, 80, 3), (40, 120, 40), np.uint8)
    cv2.circle(img, (162, 122), 8, (0, 140, 255), -1, lineType=cv2.LINE_AA, shift=2)  # (40.5, 30.5)
    uv, r, colour = _refine(img, np.array([40.5, 30.5]), 1.8)
    assert np.hypot(*(uv - [40.5, 30.5])) < 1.0
    assert colour.mask(img)[30, 40] > 0 and colour.mask(img)[5, 5] == 0


def _disc_image(centre: tuple[float, float], radius: float, size=(480, 360)) -> np.ndarray:
    img = np.full((size[1], size[0], 3), (40, 140, 40), np.uint8)  # a green field
    c = (int(round(centre[0] * 8)), int(round(centre[1] * 8)))
    return cv2.circle(img, c, int(round(radius * 8)), (245, 245, 245), -1, lineType=cv2.LINE_AA, shift=3)


def test_learned_ball_size_stays_near_the_identified_one():
    """A rolling ball that sinks from view a little more each frame (under a foosman, in a
    match) gives blobs each close enough to the expected size to teach it; unbounded, the
    expectation followed them to 0.6 of the ball, and the whole ball was then refused by every
    scan as too big. A whole ball does not shrink: the expectation stays within
    RADIUS_DRIFT_MAX of the identified size, and the ball is taken up again."""
    from foosworld.vision.ball.tracker import RADIUS_DRIFT_MAX

    r0, there = 10.0, (380.0, 100.0)
    path = [(120 + 0.5 * i, 180 + 0.3 * i) for i in range(150)]
    sinking = [_disc_image(p, r0 * 0.996**i) for i, p in enumerate(path)]  # to 0.55 r0
    whole_elsewhere = [_disc_image(there, r0)] * 400
    src = ListFrameSource(sinking + whole_elsewhere, period_s=0.01)
    first = sinking[0]
    colour = ColourModel.from_ball_pixels(first[np.all(first > 200, axis=2)])
    field = np.array([[0, 0], [479, 0], [479, 359], [0, 359]], float)
    tr = BallTracker(
        colour, r0, field, (480, 360), uv_px=np.array(path[0]), timestamp_s=0.0, radius_at=lambda uv: r0
    )
    src.index = 1
    for _ in range(len(sinking) - 1):
        tr.step(src)
    assert tr.radius_px >= r0 / RADIUS_DRIFT_MAX - 1e-9  # unbounded: 6.7 px
    found = None
    for _ in range(len(whole_elsewhere)):
        ob = tr.step(src)
        if ob.visible and np.hypot(*(ob.uv_px - there)) < 1.0:
            found = ob
            break
    assert found is not None, "the whole ball, as big as identified, was never taken up again"


def test_a_blob_off_the_field_is_not_the_ball_in_play():
    # A white ball touching a white line (one blob, too long for a ball) and, off the field,
    # a ball-sized patch of a light floor: without the field's outline the patch is taken
    # for the ball; with it, the ball is split from the line and found.
    import cv2

    from foosworld.vision.ball.measure import measure_ball
    from foosworld.vision.ball.tracker import BallTrackerConfig
    from foosworld.vision.colour import ColourModel

    img = np.zeros((200, 260, 3), np.uint8)
    img[:, :150] = (40, 120, 40)  # field
    img[:, 150:] = (60, 60, 60)  # dark room beyond the wall
    cv2.line(img, (72, 0), (72, 199), (235, 235, 235), 4)  # a white line
    cv2.circle(img, (60, 100), 12, (240, 240, 240), -1)  # the ball, touching it
    cv2.circle(img, (215, 140), 12, (225, 225, 225), -1)  # a light patch off the field
    white = ColourModel(0.0, 90.0, (0.0, 35.0), (150.0, 255.0))
    field = np.array([[0, 0], [149, 0], [149, 199], [0, 199]], float)
    kw = dict(scanning=False, predicted_uv_px=np.array([61.0, 101.0]), gate_px=30.0)
    off = measure_ball(img, np.zeros(2), white, 12.0, BallTrackerConfig(), **kw)
    assert off is not None and np.hypot(*(off.uv_px - [215, 140])) < 2
    on = measure_ball(img, np.zeros(2), white, 12.0, BallTrackerConfig(), field_px=field, **kw)
    assert on is not None and np.hypot(*(on.uv_px - [60, 100])) < 2


def test_a_tracked_ball_merged_with_a_line_is_split_from_it_where_it_is_expected():
    # A white ball touching a white line is one blob, too long for a ball; a sliver of the
    # ball's colour elsewhere in the ROI is the only candidate left. The opening that splits
    # the ball from the line is made around the prediction, not around the sliver.
    import cv2

    from foosworld.vision.ball.measure import measure_ball
    from foosworld.vision.ball.tracker import BallTrackerConfig
    from foosworld.vision.colour import ColourModel

    img = np.full((200, 240, 3), (40, 120, 40), np.uint8)
    cv2.line(img, (104, 0), (104, 199), (235, 235, 235), 4)
    cv2.circle(img, (92, 100), 12, (240, 240, 240), -1)
    cv2.circle(img, (200, 50), 12, (240, 240, 240), -1)
    img[30:70, 185:203] = (40, 120, 40)  # ... and a sliver of a ball-sized arc, far from it
    white = ColourModel(0.0, 90.0, (0.0, 35.0), (150.0, 255.0))
    m = measure_ball(
        img, np.zeros(2), white, 12.0, BallTrackerConfig(), scanning=False,
        predicted_uv_px=np.array([93.0, 101.0]), gate_px=60.0,
    )  # fmt: skip
    assert m is not None and not m.partial and np.hypot(*(m.uv_px - [92, 100])) < 1.5


def test_a_hidden_ball_is_not_taken_up_again_at_the_centre_spot():
    # The ball rolls, vanishes under a foosman, and a ball-sized white spot (a known static
    # ball-like thing, a distractor) lies near where it vanished: the tracker, taking the
    # ball up again, does not take the spot (it held one for 70 s of a match); the ball,
    # back in view beside it, is.
    img = np.full((240, 320, 3), (40, 120, 40), np.uint8)
    spot = (170, 120)
    cv2.circle(img, spot, 10, (240, 240, 240), -1)
    white = ColourModel(0.0, 90.0, (0.0, 35.0), (150.0, 255.0))
    field = np.array([[0, 0], [319, 0], [319, 239], [0, 239]], float)
    tr = BallTracker(
        white, 10.0, field, (320, 240), uv_px=np.array([140.0, 120.0]), timestamp_s=0.0,
        distractors_px=np.array([[spot[0], spot[1], 10.0]]), config=BallTrackerConfig(occluded_frames=8),
    )  # fmt: skip
    t = 0.0
    for _ in range(3):  # the ball gone (hidden); only the spot in view
        t += 0.01
        ob = tr.update(Frame(img, t, (0, 0, 320, 240)))
        assert ob.state == BallState.OCCLUDED and not ob.visible
    ball = img.copy()
    cv2.circle(ball, (120, 150), 10, (240, 240, 240), -1)
    ob = tr.update(Frame(ball, t + 0.01, (0, 0, 320, 240)))
    assert ob.visible and np.hypot(*(ob.uv_px - [120, 150])) < 1.5


def test_the_centre_spot_moves_with_the_camera_and_is_never_what_is_followed_after_a_bump():
    # The camera was knocked: the field is seen shifted by (25, -15) px. The centre spot, a
    # distractor found in the old view, is moved with the view (the world model maps old
    # pixels to new through the table), not dropped: a scan must not take it up after the
    # bump either. The tracker was following the spot (the old view's model placed the
    # ball there): seen from the new pose it is the spot, and the ball is lost, to be found.
    img = np.full((240, 320, 3), (40, 120, 40), np.uint8)
    shift = np.array([25.0, -15.0])
    spot = np.array([170.0, 120.0])
    cv2.circle(img, tuple(int(c) for c in spot + shift), 10, (240, 240, 240), -1)
    white = ColourModel(0.0, 90.0, (0.0, 35.0), (150.0, 255.0))
    field = np.array([[0, 0], [319, 0], [319, 239], [0, 239]], float)
    tr = BallTracker(
        white, 10.0, field, (320, 240), uv_px=spot + shift, timestamp_s=0.0,
        distractors_px=np.array([[spot[0], spot[1], 10.0]]),
    )  # fmt: skip
    assert tr.state == BallState.TRACKING
    tr.set_field(field, moved_px=lambda uv: np.asarray(uv) + shift)
    assert tr.distractors_px[:, :2].tolist() == [(spot + shift).tolist()]
    assert tr.state == BallState.LOST
    t = 0.0
    for _ in range(2 * len(tr.scan_tiles_px)):  # every tile, twice: the spot is never taken
        t += 0.01
        assert not tr.update(Frame(img, t, (0, 0, 320, 240))).visible
    ball = img.copy()
    cv2.circle(ball, (80, 170), 10, (240, 240, 240), -1)
    for _ in range(2 * len(tr.scan_tiles_px)):
        t += 0.01
        ob = tr.update(Frame(ball, t, (0, 0, 320, 240)))
        if ob.visible:
            break
    assert ob.visible and np.hypot(*(ob.uv_px - [80, 170])) < 1.5
    # without a mapping (a caller that cannot say where old pixels went) they are dropped
    tr.set_field(field)
    assert len(tr.distractors_px) == 0
