"""First identification by motion during the encoder-calibration sweep (METHOD §5)."""

from __future__ import annotations

import numpy as np
import pytest
from vision_synth import COLOURS_BGR, camera_pose, render_scene

from foosworld.camera import Camera
from foosworld.errors import CalibrationError
from foosworld.vision.colour import ColourModel
from foosworld.vision.foosmen import identify_foosmen
from foosworld.vision.motion import identify_team_by_motion


def _small_camera(pose: str) -> Camera:
    """Half-size camera (540 × 720, f = 576) with the same field of view: faster tests."""
    c = camera_pose(pose)
    return Camera(576.0, (270.0, 360.0), -153e-9 * 4, c.rvec, c.tvec, (540, 720))


START = {"keeper": 0.3, "defence": 0.7, "midfield": 0.5, "attack": 0.2}  # the rods' α before a sweep


def _sweep_alphas(start: dict[str, float], t: float) -> dict[str, float]:
    """Every rod's α at time t ∈ [0, 1] of a sweep: to the left wall, rest, to the right one."""
    return {r: max(0.0, a - 3 * t) if t < 0.5 else min(1.0, 2.5 * (t - 0.5)) for r, a in start.items()}


def _sweep(cam: Camera, team: str, seed: int, n: int = 12, moving: bool = True):
    """Rods drive to the left wall, then to the right one; an arm moves over the far end."""
    noise = np.random.default_rng(seed + 1)
    frames, truths = [], []
    for i in range(n):
        t = i / (n - 1) if moving else 0.0
        alphas = _sweep_alphas(START, t)
        s = render_scene(
            cam,
            team,
            np.random.default_rng(seed),
            alphas=alphas,
            noise_rng=noise,
            ball_xy_dw=(1.2, 0.3),
            arm_x_dw=1.75 - 0.3 * t,
        )
        frames.append(s.image)
        truths.append(s.truth_uv_px)
    return frames, truths


def _men_frames(team_bgr, seed, shown=lambda i, k: True, paint=lambda img, i: None):  # type: ignore[no-untyped-def]
    """12 noisy frames (360 × 540) of eleven men of ``team_bgr`` moving 8 px a frame on a green
    field; ``shown(i, k)``: man k in frame i; ``paint(img, i)`` adds what else moves."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(12):
        img = np.full((360, 540, 3), (40, 120, 40), np.uint8)
        for k in range(11):
            x, y = 30 + 45 * k, 60 + 15 * (k % 3) + 8 * i
            if shown(i, k):
                img[y : y + 14, x : x + 10] = team_bgr
        paint(img, i)
        frames.append(np.clip(img + rng.normal(0.0, 3.0, img.shape), 0, 255).astype(np.uint8))
    return frames


def _hsv(bgr) -> np.ndarray:  # type: ignore[no-untyped-def]
    import cv2

    return cv2.cvtColor(np.uint8([[bgr]]), cv2.COLOR_BGR2HSV).reshape(1, 3).astype(float)


@pytest.mark.parametrize(
    ("pose", "team"), [("top", "red"), ("oblique_end", "teal"), ("oblique_corner", "purple")]
)
def test_sweep_learns_the_team_colour_and_its_foosmen(pose: str, team: str) -> None:
    cam = _small_camera(pose)
    frames, truths = _sweep(cam, team, seed=3)
    mi = identify_team_by_motion(frames)
    # The learned model holds the team colour, not the moving (skin) arm.
    team_hsv = np.array(
        [[float(v) for v in __import__("cv2").cvtColor(np.uint8([[COLOURS_BGR[team]]]), 40)[0, 0]]]
    )
    assert mi.colour.contains_hsv(team_hsv).all()
    assert not mi.colour.contains_hsv(np.array([[10.0, 100.0, 215.0]])).any()  # skin
    assert (mi.counts == 11).mean() > 0.5
    ident = identify_foosmen(mi.blobs.uv_px, undistort=cam.undistort)
    assert np.linalg.norm(ident.uv_px - truths[mi.frame_index], axis=1).max() < 2.0


def test_no_motion_is_a_clear_error() -> None:
    frames, _ = _sweep(_small_camera("top"), "blue", seed=4, n=6, moving=False)
    # Only sensor noise and the (static) arm: nothing moved.
    frames = [f for f in frames]
    with pytest.raises(CalibrationError, match="no motion seen during identification"):
        identify_team_by_motion(frames)


def test_only_a_hand_moving_is_not_a_team() -> None:
    cam = _small_camera("top")
    noise = np.random.default_rng(0)
    frames = [
        render_scene(
            cam,
            "yellow",
            np.random.default_rng(5),
            alphas=dict.fromkeys(("keeper", "defence", "midfield", "attack"), 0.4),
            noise_rng=noise,
            ball_xy_dw=(1.2, 0.3),
            arm_x_dw=1.2 + 0.05 * i,
        ).image
        for i in range(8)
    ]
    with pytest.raises(CalibrationError, match="no colour moved as 11 blobs"):
        identify_team_by_motion(frames)


def test_the_field_uncovered_by_resting_men_is_not_the_team() -> None:
    # The men rest at one place for most of the frames (so the still background holds them
    # there), then stand elsewhere: each leaves a field-coloured patch where it rested, so
    # the field moves as eleven blobs in every such frame, and the team only in one (a man
    # is hidden in the others). The field covers most of the picture: it is no team.
    import cv2

    field_bgr, team_bgr = (170, 90, 30), (30, 60, 120)  # blue field, brown men
    rng = np.random.default_rng(0)
    frames = []
    for i in range(12):
        img = np.full((360, 540, 3), field_bgr, np.uint8)
        for k in range(11):
            x = 30 + 45 * k + (0 if i < 7 else 20)
            y = 80 + 15 * (k % 3) + (0 if i < 7 else 150)
            if i < 8 or k != 4:
                img[y : y + 14, x : x + 10] = team_bgr
        noise = rng.normal(0.0, 3.0, img.shape)
        frames.append(np.clip(img + noise, 0, 255).astype(np.uint8))
    mi = identify_team_by_motion(frames, need_candidates=False)
    brown = cv2.cvtColor(np.uint8([[team_bgr]]), cv2.COLOR_BGR2HSV).reshape(1, 3).astype(float)
    assert mi.colour.contains_hsv(brown).all()
    # without the rule the field wins: it moved as eleven blobs more often
    field = identify_team_by_motion(frames, need_candidates=False, max_background_fraction=1.0)
    assert not field.colour.contains_hsv(brown).any()


def test_when_no_colour_moves_as_the_team_the_layout_decides() -> None:
    # A man is hidden in every sweep frame (the team moves as ten blobs), but the still frame
    # shows all eleven: the colours that moved are tested against the layout there.
    import cv2

    from foosworld.topology import TableLayoutError
    from foosworld.vision.blobs import detect_colour_blobs

    cam = _small_camera("top")
    frames = []
    for i in range(10):
        t = i / 9
        alphas = _sweep_alphas(START, t)
        s = render_scene(
            cam, "red", np.random.default_rng(3), alphas=alphas, hide=(6,), noise_rng=np.random.default_rng(i)
        )
        frames.append(s.image)
    still = render_scene(cam, "red", np.random.default_rng(3), alphas=dict.fromkeys(START, 0.5)).image
    with pytest.raises(CalibrationError, match="no colour moved as 11 blobs"):
        identify_team_by_motion(frames, need_candidates=False)

    def holds_layout(model) -> bool:  # type: ignore[no-untyped-def]
        try:
            identify_foosmen(detect_colour_blobs(still, model).uv_px, undistort=cam.undistort)
        except TableLayoutError:
            return False
        return True

    mi = identify_team_by_motion(frames, need_candidates=False, layout_test=holds_layout)
    red = cv2.cvtColor(np.uint8([[COLOURS_BGR["red"]]]), cv2.COLOR_BGR2HSV).reshape(1, 3).astype(float)
    assert mi.colour.contains_hsv(red).all()
    with pytest.raises(CalibrationError, match="colours that moved holds the layout either"):
        identify_team_by_motion(frames, need_candidates=False, layout_test=lambda m: False)


def test_a_sleeve_moving_as_eleven_pieces_is_not_the_team_when_it_does_not_hold_the_layout() -> None:
    # The team moves as eleven blobs in two frames only (a man hidden in the others); a sleeve
    # breaks into eleven moving pieces in four. Motion alone picks the sleeve; the layout
    # test (here: the stand-in "is the team's colour") vetoes it and the team is taken.

    team_bgr, sleeve_bgr = (20, 200, 230), (210, 170, 110)

    def sleeve(img: np.ndarray, i: int) -> None:
        if 4 <= i < 8:
            for k in range(11):
                x, y = 20 + 47 * k + 6 * i, 280 + 4 * (k % 2)
                img[y : y + 9, x : x + 12] = sleeve_bgr

    frames = _men_frames(team_bgr, 1, shown=lambda i, k: i in (3, 9) or k != 4, paint=sleeve)
    hsv = {"team": _hsv(team_bgr), "sleeve": _hsv(sleeve_bgr)}
    by_motion = identify_team_by_motion(frames, need_candidates=False)
    assert by_motion.colour.contains_hsv(hsv["sleeve"]).all()
    tested: list[bool] = []

    def is_team(model) -> bool:  # type: ignore[no-untyped-def]
        tested.append(bool(model.contains_hsv(hsv["team"]).all()))
        return tested[-1]

    mi = identify_team_by_motion(frames, need_candidates=False, layout_test=is_team)
    assert mi.colour.contains_hsv(hsv["team"]).all() and not mi.colour.contains_hsv(hsv["sleeve"]).any()
    assert tested[0] is False  # the sleeve was tested first, and refused


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 23, 24, 25])
def test_median_background_is_the_per_pixel_median(n: int) -> None:
    import cv2

    from foosworld.vision.motion import channel_max, median_background

    rng = np.random.default_rng(n)
    images = [rng.integers(0, 256, (37, 53, 3), dtype=np.uint8) for _ in range(n)]
    assert np.array_equal(median_background(images), np.median(np.stack(images), axis=0).astype(np.uint8))
    d = cv2.absdiff(images[0], images[-1])
    assert np.array_equal(channel_max(d), d.max(axis=2))


def test_the_sorting_network_sorts_every_input() -> None:
    """The 0-1 principle: a comparator network that sorts every 0/1 input sorts every input."""
    from foosworld.vision.motion import _sorting_network

    for n in range(1, 17):
        v = (np.arange(2**n)[:, None] >> np.arange(n)) & 1  # every 0/1 input, (2^n, n)
        for i, j in _sorting_network(n):
            v[:, i], v[:, j] = np.minimum(v[:, i], v[:, j]), np.maximum(v[:, i], v[:, j])
        assert np.all(np.diff(v, axis=1) >= 0), n


def test_a_team_coloured_bar_against_the_keeper_is_blanked_for_the_layout_test() -> None:
    # A wall of the team's colour against the keeper merges with it in the still frame: its
    # blobs do not hold the layout as they are, but do with the scenery that never moved
    # (the bar, team-coloured in every sweep frame) blanked, as the foosmen are found later.
    import cv2

    from foosworld.calibration.pipeline import holds_layout
    from foosworld.topology import DEFAULT_LAYOUT
    from foosworld.vision.scenery import median_filtered

    rng = np.random.default_rng
    cam = _small_camera("top")
    scenes = []
    for i in range(12):
        t = i / 11
        alphas = _sweep_alphas(START, t)
        scenes.append(render_scene(cam, "red", rng(3), alphas=alphas, clutter=False, noise_rng=rng(i)))
    still = render_scene(cam, "red", rng(3), alphas=dict.fromkeys(START, 0.5), clutter=False)
    model = identify_team_by_motion([s.image for s in scenes], need_candidates=False).colour
    assert holds_layout(model, DEFAULT_LAYOUT, [still.image])  # the plain table holds it

    # the bar: along the keeper's track, overlapping the edge of its blob by 2 px
    from foosworld.vision.blobs import detect_colour_blobs

    blobs = detect_colour_blobs(still.image, model)
    k = int(np.argmin(np.linalg.norm(blobs.uv_px - still.truth_uv_px[0], axis=1)))
    track = scenes[-1].truth_uv_px[0] - scenes[4].truth_uv_px[0]  # α 1 minus α 0
    along = track / np.linalg.norm(track)
    across = np.array([-along[1], along[0]])
    half = 0.5 * float(np.sqrt(blobs.area_px[k]))
    centre = still.truth_uv_px[0] + across * (half + 1.0)
    ends = [centre - along * 0.3 * np.linalg.norm(track), centre + along * 0.3 * np.linalg.norm(track)]
    colour = tuple(int(c) for c in COLOURS_BGR["red"])

    def with_bar(img: np.ndarray) -> np.ndarray:
        out = img.copy()
        cv2.line(out, tuple(np.round(ends[0]).astype(int)), tuple(np.round(ends[1]).astype(int)), colour, 6)
        return out

    sweep = [with_bar(s.image) for s in scenes]
    barred = with_bar(still.image)
    assert not holds_layout(model, DEFAULT_LAYOUT, [barred])
    assert holds_layout(model, DEFAULT_LAYOUT, [barred], median_filtered(sweep))


def test_an_arm_of_the_team_s_hue_moving_over_the_table_is_left_out() -> None:
    # An orange team and a bare arm reaching over the table: skin shares the team's hue at a
    # lower saturation, and the arm moves in every frame; its creases cut it, in the team's
    # colour, into pieces of a foosman's size, so no colour moves as eleven blobs. The arm
    # moves as one blob tens of times a foosman's: left out, the team is found by motion.

    import foosworld.vision.motion as motion

    team_bgr, skin_bgr = (0, 110, 230), (120, 165, 225)

    def arm(img: np.ndarray, i: int) -> None:
        x0 = 60 + 25 * i  # reaching in from the side, creased every 18 px
        img[250:272, x0 : x0 + 260] = skin_bgr
        for c in range(x0 + 12, x0 + 260, 18):
            img[250:272, c : c + 4] = (40, 60, 90)

    frames = _men_frames(team_bgr, 2, paint=arm)
    hsv = {"team": _hsv(team_bgr), "skin": _hsv(skin_bgr)}
    mi = identify_team_by_motion(frames, need_candidates=False)
    assert mi.colour.contains_hsv(hsv["team"]).all()
    assert (mi.counts == 11).mean() > 0.8
    # with the arm kept, no colour moves as the team's eleven blobs
    keep = motion.ARM_AREA_FACTOR
    try:
        motion.ARM_AREA_FACTOR = float("inf")
        with pytest.raises(CalibrationError, match="no colour moved as 11 blobs"):
            identify_team_by_motion(frames, need_candidates=False)
    finally:
        motion.ARM_AREA_FACTOR = keep


def test_a_colours_moving_blobs_from_the_moving_pixels_alone_are_those_of_the_masked_frame() -> None:
    import cv2

    from foosworld.vision.blobs import filter_by_size, find_blobs
    from foosworld.vision.colour import ColourModel
    from foosworld.vision.motion import _moving_blobs, _nonzero_uv

    rng = np.random.default_rng(3)
    hsv = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    hsv[..., 0] //= 2  # OpenCV hues, 0-127
    moving = np.zeros((120, 160), np.uint8)
    for _ in range(15):
        cv2.circle(
            moving, tuple(int(c) for c in rng.integers(0, [160, 120])), int(rng.integers(2, 9)), 255, -1
        )
    model = ColourModel(20.0, 20.0, (30.0, 255.0), (30.0, 255.0))
    want = filter_by_size(find_blobs(cv2.bitwise_and(model.mask_hsv(hsv), moving), open_px=0, close_px=3))
    uv = _nonzero_uv(moving)
    got = _moving_blobs(model, moving.shape, uv, hsv[uv[:, 1], uv[:, 0]], 12.0)
    assert len(want) > 3
    assert np.array_equal(got.uv_px, want.uv_px) and np.array_equal(got.area_px, want.area_px)


def test_foosmen_too_small_for_the_working_copy_are_found_at_a_higher_resolution() -> None:
    """A small table far off: eleven men 7 × 9 px in a 2160 px wide picture are about 2 px in the
    540 px working copy, which the motion mask's opening erases; the search looks again wider."""
    from foosworld.vision import motion

    rng = np.random.default_rng(5)
    team = (200, 160, 30)  # BGR: a teal-blue team on a green field
    frames = []
    for i in range(12):
        img = np.full((1440, 2160, 3), (40, 120, 40), np.uint8)
        for k in range(11):
            x, y = 700 + 60 * k, 600 + 20 * (k % 3) + 12 * i
            img[y : y + 9, x : x + 7] = team
        frames.append(np.clip(img + rng.normal(0.0, 3.0, img.shape), 0, 255).astype(np.uint8))
    args = dict(expected_count=11, diff_threshold=30, min_moving_fraction=2e-4, max_clusters=6, seed=0)
    with pytest.raises(CalibrationError):
        motion._identify_at(
            frames,
            work_width_px=540,
            need_candidates=False,
            max_background_fraction=0.5,
            layout_test=None,
            **args,
        )
    mi = identify_team_by_motion(frames, need_candidates=False)
    assert np.all(mi.counts[1:-1] == 11)
    assert mi.colour.distance(ColourModel.from_pixels(np.uint8([[team]] * 50), space="bgr")) < 0.25


def test_men_of_the_field_s_hue_are_told_from_it_by_brightness() -> None:
    # Bright blue men on a darker blue field (43 % of the picture, in a grey room): the
    # team's model learned from the men's pixels takes the field in by its shadow slack, and
    # the men merge with it; the one to try next, parted from the still background by value,
    # holds the men alone.
    import cv2

    from foosworld.vision.blobs import detect_colour_blobs

    room, field, men = (120, 120, 120), (138, 76, 24), (187, 105, 31)  # BGR; #184c8a, #1f69bb
    rng = np.random.default_rng(0)
    frames = []
    for i in range(12):
        img = np.full((360, 540, 3), room, np.uint8)
        img[70:270, 60:480] = field
        for k in range(11):
            x, y = 70 + 37 * k, 85 + 15 * (k % 3) + 10 * i
            img[y : y + 14, x : x + 10] = men
        frames.append(np.clip(img + rng.normal(0.0, 3.0, img.shape), 0, 255).astype(np.uint8))
    mi = identify_team_by_motion(frames, need_candidates=False)
    hsv = cv2.cvtColor(np.uint8([[men, field]]), cv2.COLOR_BGR2HSV).reshape(2, 3).astype(float)
    assert mi.colour.contains_hsv(hsv).all()  # the men and the field: one blob
    assert len(detect_colour_blobs(frames[5], mi.colour)) < 11
    (parted,) = mi.alternatives
    assert parted.contains_hsv(hsv[:1]).all() and not parted.contains_hsv(hsv[1:]).any()
    assert len(detect_colour_blobs(frames[5], parted)) == 11
