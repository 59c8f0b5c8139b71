"""The initialisation sequence on the simulator, against the ground truth that rendered it.

A representative subset of the grid in benchmarks/bench_calibration.py (which prints the
full 4 tables × 4 poses × 5 seeds). Bounds are the acceptance bounds of the calibration
issue: at least as good as the original work (METHOD §8).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from foosworld.calibration.pipeline import CalibrationSettings, calibrate  # noqa: E402
from foosworld.errors import CalibrationError, EncoderError  # noqa: E402
from foosworld.experiments.sim_calibration import run  # noqa: E402
from foosworld.interfaces import Frame  # noqa: E402
from foosworld.sim.poses import reference_pose  # noqa: E402
from foosworld.sim.profiles import load_profile  # noqa: E402
from foosworld.sim.table import SimTable  # noqa: E402
from foosworld.topology import TableLayoutError  # noqa: E402

FOCAL_REL, LAMBDA_REL, RATIO_ABS, D_L_REL = 0.03, 0.05, 0.004, 0.01
# README's claims are under the original's protocol: the principal point known at the image
# centre (the reference cameras have it there); by default f's error bars allow for an offset
CENTRE_KNOWN = CalibrationSettings(principal_point_std_frac=0.0)


def _within_bounds(r: dict, focal: bool = True, d_l_rel: float = D_L_REL) -> None:
    e = r["error"]
    assert abs(e["lambda_rel"]) < LAMBDA_REL, e
    assert e["ratios_max_abs"] < RATIO_ABS, e["ratios"]
    assert abs(e["d_l_rel"]) < d_l_rel, e
    if focal:
        assert r["estimate"]["focal_observable"], r["estimate"]["focal_reason"]
        assert abs(e["focal_rel"]) < FOCAL_REL, e


# EUTAFT at every pose (seeds 0 and 1, f estimated and known) is checked against README's
# tighter claims by tests/experiments/test_paper.py, on the runs of the `--quick` report
# the suite builds anyway; here the other tables with f estimated.
@pytest.mark.parametrize("table, pose, seed", [("c", 4, 1), ("a", 2, 2)])
def test_oblique_poses_recover_everything(table, pose, seed):
    r = run(table, pose=pose, seed=seed, settings=CENTRE_KNOWN)
    _within_bounds(r)
    assert r["error"]["reprojection_px"] < 3.0


def test_perpendicular_camera_says_focal_is_unobservable():
    r = run("b", pose=1, seed=0)
    assert r["estimate"]["focal_observable"] is False
    assert "perpendicular" in r["estimate"]["focal_reason"]
    assert any("focal length not estimated" in n for n in r["notes"])
    _within_bounds(r, focal=False)


def test_dim_light_still_identifies():
    r = run("a", pose=2, seed=3, light="dim", settings=CENTRE_KNOWN)
    _within_bounds(r)


def test_user_table_with_other_colours(tmp_path):
    toml = tmp_path / "green-white.toml"
    toml.write_text("""
name = "orange-team"
width_cm = 68.0
length_ratio = 1.70
ball_diameter_cm = 3.5
foot_width_cm = 2.0
[strokes]
keeper = 0.33
defence = 0.61
midfield = 0.21
attack = 0.32
[colors]
controlled = "#ef6c00"
opponent = "#eeeeee"
ball = "#fdd835"
field = "#1e5aa0"
""")
    # an orange team the hue of the wooden walls, white opponents, a blue field
    r = run(load_profile(toml), pose=2, seed=4, settings=CENTRE_KNOWN)
    _within_bounds(r, d_l_rel=0.02)


def test_same_seed_same_estimate():
    a = run("eutaft", pose=2, seed=5)
    b = run("eutaft", pose=2, seed=5)
    assert a["estimate"] == b["estimate"]


def test_centre_spot_is_measured_where_and_as_big_as_it_is():
    # the first ball identification rules the spot out by what calibration saw of it:
    # the spot's size is the table's own (this one's is 0.018 d_w, not a typical 0.012)
    sim = _sim(seed=2)
    result = calibrate(sim.frames, sim.rods, sim.clock)
    assert result.centre_spot_px is not None
    r = sim.profile.ratios
    centre = np.array([0.5 * r.d_l, 0.5, r.d_h])
    a = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    ring = centre + 0.018 * np.column_stack([np.cos(a), np.sin(a), np.zeros(24)])
    uv_true = sim.camera.project(centre[None])[0]
    r_true = float(np.mean(np.linalg.norm(sim.camera.project(ring) - uv_true, axis=1)))
    u, v, r_px = result.centre_spot_px
    assert np.hypot(u - uv_true[0], v - uv_true[1]) < 1.5
    assert abs(r_px / r_true - 1.0) < 0.2


# -- failure paths: a clear error that says what was seen ----------------------------


def _sim(table="eutaft", pose=2, seed=0):
    profile = load_profile(table) if isinstance(table, str) else table
    return SimTable(profile, reference_pose(pose, profile), seed=seed)


class _Covered:
    """A FrameSource with a grey 'hand' over one foosman in every frame."""

    def __init__(self, inner, uv_px, radius_px):
        self.inner, self.uv, self.r = inner, np.asarray(uv_px, int), int(radius_px)
        self.image_size_px = inner.image_size_px

    def _cover(self, f: Frame) -> Frame:
        img = f.image.copy()
        x0, y0 = f.roi_px[:2]
        u, v = self.uv[0] - x0, self.uv[1] - y0
        img[max(0, v - self.r) : max(0, v + self.r), max(0, u - self.r) : max(0, u + self.r)] = (
            150,
            160,
            170,
        )
        return Frame(img, f.timestamp_s, f.roi_px, f.index)

    def grab(self):
        return self._cover(self.inner.grab())

    def grab_roi(self, *a):
        return self._cover(self.inner.grab_roi(*a))


def test_only_ten_foosmen_visible():
    sim = _sim()
    keeper_uv = sim.truth()["foosmen_px"][0]
    # a hand over the keeper's whole stroke: it is never seen
    frames = _Covered(sim.frames, keeper_uv, 160)
    with pytest.raises((TableLayoutError, CalibrationError), match="keeper|10|foosm"):
        calibrate(frames, sim.rods, sim.clock)


def test_three_man_keeper_rod_breaks_the_layout(tmp_path):
    rods = "\n".join(
        f'[[rods]]\nteam = "{t}"\nrole = "{r}"\nmen = {n}'
        for t, r, n in [
            ("controlled", "keeper", 3),
            ("controlled", "defence", 2),
            ("opponent", "attack", 3),
            ("controlled", "midfield", 5),
            ("opponent", "midfield", 5),
            ("controlled", "attack", 3),
            ("opponent", "defence", 2),
            ("opponent", "keeper", 1),
        ]
    )
    toml = tmp_path / "goalie3.toml"
    toml.write_text(f"""
name = "three-man-goalie"
width_cm = 68.0
length_ratio = 1.70
ball_diameter_cm = 3.5
foot_width_cm = 2.0
{rods}
[strokes]
keeper = 0.40
defence = 0.61
midfield = 0.21
attack = 0.32
[colors]
controlled = "#c62828"
opponent = "#1565c0"
ball = "#fafafa"
field = "#2e7d32"
""")
    sim = _sim(load_profile(toml))
    with pytest.raises((TableLayoutError, CalibrationError), match="1-2-3-5-5-3-2-1|13|keeper"):
        calibrate(sim.frames, sim.rods, sim.clock)  # the default layout is assumed


class _Frozen:
    """A camera that shows the same picture whatever happens (a frozen stream)."""

    def __init__(self, inner):
        self.frame = inner.grab()
        self.image_size_px = inner.image_size_px

    def grab(self):
        return self.frame

    def grab_roi(self, *a):
        return self.frame


def test_no_motion_during_identification():
    sim = _sim()
    with pytest.raises(CalibrationError, match="no motion seen"):
        calibrate(_Frozen(sim.frames), sim.rods, sim.clock)


class _DeadEncoder:
    def __init__(self, inner, role):
        self.inner, self.role = inner, role
        self.roles = inner.roles

    def read_encoders(self):
        c = self.inner.read_encoders()
        c[self.role] = 4711.0
        return c

    def __getattr__(self, name):
        return getattr(self.inner, name)


def test_encoder_that_never_changes():
    sim = _sim()
    with pytest.raises(EncoderError, match="defence rod's encoder did not change"):
        calibrate(sim.frames, _DeadEncoder(sim.rods, "defence"), sim.clock, CalibrationSettings())


def test_the_next_team_colour_is_tried_where_the_first_gives_no_table():
    # the team colour is the one whose blobs give one table (METHOD §5): a colour whose blobs
    # break the layout or miss the pose hands on to the next; the first one's error stands
    # when none gives a table
    from foosworld.calibration.pipeline import _first_that_works
    from foosworld.vision.colour import ColourModel

    a, b, c = (ColourModel(h, 10.0, (60.0, 255.0), (40.0, 255.0)) for h in (10.0, 60.0, 120.0))
    tried = []

    def attempt(colour):
        tried.append(colour)
        if colour is a:
            raise TableLayoutError("only 4 blobs of the team colour")
        if colour is b:
            raise CalibrationError("the foosmen found do not fit one table")
        return "table"

    messages = []
    assert _first_that_works([a, b, c], attempt, messages.append) == "table"
    assert tried == [a, b, c] and "parted from the still background" in messages[0]
    with pytest.raises(TableLayoutError, match="only 4 blobs"):
        _first_that_works([a, b], attempt, None)
