"""Virtual L/R images and the wall-line check (invariant 5) on exact projections."""

from __future__ import annotations

import numpy as np

from foosworld.camera import Camera, look_at
from foosworld.offline.walls import check_walls, rod_extremes, usable_sightings
from foosworld.topology import TopologyRatios, controlled_men_xy, controlled_slices

EUTAFT = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
ROLES = ("keeper", "defence", "midfield", "attack")


def _camera() -> Camera:
    rvec, tvec = look_at(np.array([0.5, -0.9, -1.5]), np.array([0.82, 0.5, 0.0]), np.array([-1.0, 0, 0]))
    return Camera(1152.0, (540.0, 720.0), 0.0, rvec, tvec)


def _video(rng: np.random.Generator, lo: dict[str, float], n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """(F, 11, 2) pixels of rods moving independently between ``lo[role]`` and 1, with noise."""
    cam = _camera()
    out = []
    for k in range(n):
        alphas = {
            r: lo[r] + (1 - lo[r]) * (0.5 + 0.5 * np.sin(0.3 * k + 1.7 * i)) for i, r in enumerate(ROLES)
        }
        if k in (5, 6):  # rest against both walls for a moment
            alphas = {r: lo[r] if k == 5 else 1.0 for r in ROLES}
        xy = controlled_men_xy(EUTAFT, alphas)
        out.append(cam.project(np.column_stack([xy, np.zeros(len(xy))])))
    uv = np.array(out) + rng.normal(0, 0.05, (n, 11, 2))
    return uv, np.full((n, 11), 100.0)


def _ydirs(uv: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for r, sl in controlled_slices().items():
        d = uv[6, sl].mean(axis=0) - uv[5, sl].mean(axis=0)
        out[r] = d / np.linalg.norm(d)
    return out


def test_extremes_are_the_wall_images() -> None:
    rng = np.random.default_rng(1)
    uv, area = _video(rng, dict.fromkeys(ROLES, 0.0))
    ext = rod_extremes(uv, usable_sightings(uv, area), _ydirs(uv))
    cam = _camera()
    for a, attr in ((0.0, "uv_L_px"), (1.0, "uv_R_px")):
        xy = controlled_men_xy(EUTAFT, dict.fromkeys(ROLES, a))
        want = cam.project(np.column_stack([xy, np.zeros(len(xy))]))
        for r, sl in controlled_slices().items():
            # rests at the walls plus sightings within ``dwell_px`` of them, averaged
            assert np.abs(getattr(ext[r], attr) - want[sl]).max() < 0.4
    walls = check_walls(ext)
    assert max(walls.offset_L.values()) < 0.02 and max(walls.offset_R.values()) < 0.02


def test_a_rod_short_of_its_wall_is_caught() -> None:
    rng = np.random.default_rng(2)
    lo = dict.fromkeys(ROLES, 0.0) | {"midfield": 0.25}  # never closer than a quarter stroke
    uv, area = _video(rng, lo)
    walls = check_walls(rod_extremes(uv, usable_sightings(uv, area), _ydirs(uv)))
    # 0.25 s_m short is 0.33 spacings on the table; perspective changes the image ratio a little
    assert 0.2 < walls.offset_L["midfield"] < 0.6
    assert walls.offset_R["midfield"] < 0.05
    assert max(walls.offset_L["defence"], walls.offset_L["attack"]) > 0.2  # each sees the bent line
    # the opponent's rods at their walls (X = 2, 4, 6 d_r) tell which rod it is
    cam, x = _camera(), np.array([2.0, 4.0, 6.0]) * EUTAFT.d_r
    on = [cam.project(np.column_stack([x, np.full(3, y), np.zeros(3)])) for y in (0.0, 1.0)]
    walls = check_walls(
        rod_extremes(uv, usable_sightings(uv, area), _ydirs(uv)), more_L_px=on[0], more_R_px=on[1]
    )
    assert 0.2 < walls.offset_L["midfield"] < 0.6
    assert max(walls.offset_L["defence"], walls.offset_L["attack"]) < 0.05


def test_turned_or_hidden_sightings_do_not_count() -> None:
    rng = np.random.default_rng(3)
    uv, area = _video(rng, dict.fromkeys(ROLES, 0.0))
    area[10, 3] = 40.0  # a midfielder half hidden
    uv[12, 3:8] += np.array([0.0, 6.0])  # the midfield rod turned: its blobs swing off the rod line
    ok = usable_sightings(uv, area)
    assert not ok[10, 3] and not ok[12, 3:8].any()
    assert ok[11].all()
