"""The rods' vanishing family (vision/rodlines), against a plain pair-by-pair scan."""

from __future__ import annotations

from itertools import combinations

import numpy as np

from foosworld.vision.rodlines import _vanishing_family


def _line(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(7,) as find_rod_lines keeps a line: a b c (unit normal), middle, extent."""
    h = np.cross([*p, 1.0], [*q, 1.0])
    h = h / np.linalg.norm(h[:2])
    m = 0.5 * (p + q)
    return np.array([*h, *m, 0.0, float(np.linalg.norm(q - p))])


def _plain_scan(lines: np.ndarray, weight: np.ndarray, tol_rad: float) -> tuple[np.ndarray, np.ndarray]:
    n = len(lines)
    order = np.argsort(-weight)[: min(n, 30)]
    mids = lines[:, 3:5]
    dirs = np.column_stack([lines[:, 1], -lines[:, 0]])
    best, best_score, best_in = np.zeros(3), -1.0, np.zeros(n, bool)
    for i, j in combinations(order, 2):
        v = np.cross(lines[i, :3], lines[j, :3])
        if not np.any(v):
            continue
        v = v / np.linalg.norm(v)
        to_v = v[:2][None, :] - mids * v[2]
        nv = np.linalg.norm(to_v, axis=1)
        cosang = np.abs(np.sum(to_v * dirs, axis=1)) / np.maximum(nv, 1e-300)
        inl = cosang > np.cos(tol_rad)
        score = float(np.sum(weight[inl]))
        if score > best_score:
            best, best_score, best_in = v, score, inl
    return best, best_in


def test_vanishing_family_finds_the_rods_and_matches_the_plain_scan() -> None:
    rng = np.random.default_rng(3)
    for trial in range(20):
        # rods across the picture, converging to a point far to one side (the view's perspective)
        vp = np.array([rng.choice([-1.0, 1.0]) * rng.uniform(4000, 40000), rng.uniform(-1000, 2000)])
        rods = []
        for k in range(8):
            m = np.array([rng.uniform(800, 1100), 300 + 60 * k])
            d = (vp - m) / np.linalg.norm(vp - m)
            half = rng.uniform(600, 800)
            rods.append(_line(m - half * d, m + half * d))
        clutter = [
            _line(rng.uniform(0, 1900, 2), rng.uniform(0, 1900, 2)) for _ in range(int(rng.integers(5, 25)))
        ]
        lines = np.array(rods + clutter)
        weight = lines[:, 6] * rng.uniform(0.5, 1.0, len(lines))
        v, inl = _vanishing_family(lines, weight, np.deg2rad(1.0))
        v0, inl0 = _plain_scan(lines, weight, np.deg2rad(1.0))
        assert np.array_equal(inl, inl0), trial
        assert np.allclose(v, v0), trial
        assert inl[:8].all(), trial


def test_vanishing_family_of_too_few_lines() -> None:
    v, inl = _vanishing_family(np.zeros((1, 7)), np.ones(1), np.deg2rad(1.0))
    assert not inl.any() and not np.any(v)


def _projective(k: np.ndarray, p: float = 40.0, q: float = -150.0, r: float = 0.06) -> np.ndarray:
    """Crossings of equally spaced lines 0..7 in a perspective view: t = (p k + q)/(r k + 1) (eq. 1)."""
    return (p * k + q) / (r * k + 1.0)


def test_a_ninth_line_one_spacing_beyond_gives_the_reading_shifted_by_one() -> None:
    from foosworld.vision.rodlines import shifted_by_one

    rods = _projective(np.arange(8.0))
    edge = float(_projective(np.array(-1.0)))  # a table edge one spacing before rod 0
    clutter = np.array([rods[2] + 0.45 * (rods[3] - rods[2]), rods[5] + 0.4 * (rods[6] - rods[5]), 900.0])
    t = np.sort(np.concatenate([rods, [edge], clutter]))
    at = {float(v): i for i, v in enumerate(t)}
    true = np.array([at[float(v)] for v in rods])
    as_found = np.concatenate([[at[edge]], true[:-1]])  # the edge taken for a rod, the far keeper left out
    alts = shifted_by_one(t, as_found)
    assert any(np.array_equal(a, true) for a in alts)
    # and from the true rods, the edge's reading is the other window
    assert any(np.array_equal(a, as_found) for a in shifted_by_one(t, true))


def test_no_shifted_reading_without_a_line_where_the_spacing_continues() -> None:
    from foosworld.vision.rodlines import shifted_by_one

    rods = _projective(np.arange(8.0))
    # lines beyond both ends, but 0.5 and 1.6 spacings out: no equally spaced 9th
    before = float(rods[0] - 0.5 * (rods[1] - rods[0]))
    after = float(rods[7] + 1.6 * (rods[7] - rods[6]))
    t = np.sort(np.concatenate([rods, [before, after]]))
    idx = np.array([int(np.flatnonzero(t == v)[0]) for v in rods])
    assert shifted_by_one(t, idx) == []
