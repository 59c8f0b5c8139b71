"""The foosman search's vectorised prefilters decide nothing: with and without them, every
step of the beam search keeps the same hypotheses with the same scores (METHOD §5).

The candidates are the projected controlled and opponent foosmen (same colour: the hard
case) and clutter points scattered near the rod lines, where the prefilters have most to do.
"""

from __future__ import annotations

import numpy as np
import pytest
from vision_synth import EUTAFT, camera_pose

from foosworld.topology import DEFAULT_LAYOUT, TableLayoutError, rod_men_xy
from foosworld.vision import foosmen


def _candidates(pose: str, seed: int) -> np.ndarray:
    cam = camera_pose(pose, lam=0.0)
    rng = np.random.default_rng(seed)
    xy = [rod_men_xy(rod, 0.3 + 0.4 * rng.random(), EUTAFT) for rod in DEFAULT_LAYOUT.rods]
    men = np.vstack(xy)
    # clutter: points on the rod lines beyond the men and between the rods
    d_r = EUTAFT.d_l / 7
    x = np.concatenate([rng.integers(0, 8, 8) * d_r, rng.uniform(0, EUTAFT.d_l, 4)])
    y = rng.uniform(-0.1, 1.1, len(x))
    pts = np.vstack([men, np.column_stack([x, y])])
    uv = cam.project(np.column_stack([pts, np.zeros(len(pts))]))
    return uv + rng.normal(0.0, 0.3, uv.shape)


def _search(s: foosmen._Searcher) -> list[list[tuple[object, float]]]:
    order = foosmen._search_order(DEFAULT_LAYOUT)
    first = order[0]
    beam = s.first_rod(first)
    steps = [[(tuple(sorted((k, r.idx) for k, r in h.rods.items())), h.score) for h in beam]]
    for spec in order[1:]:
        nxt = [g for h in beam for g in s.extend(h, spec, first)]
        steps.append([(tuple(sorted((k, r.idx) for k, r in h.rods.items())), h.score) for h in nxt])
        if not nxt:
            break
        nxt.sort(key=lambda h: h.score)
        beam = nxt[: s.tol.beam]
    return steps


def _searcher(uv: np.ndarray) -> foosmen._Searcher:
    centre = uv.mean(axis=0)
    scale = float(np.max(np.ptp(uv, axis=0)))
    return foosmen._Searcher(
        (uv - centre) / scale, scale, np.ones(len(uv)), DEFAULT_LAYOUT, foosmen.IdentifyTolerances()
    )


@pytest.mark.parametrize(("pose", "seed"), [("top", 0), ("oblique_corner", 1), ("top_roll90", 2)])
def test_prefilters_keep_the_same_hypotheses(pose: str, seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    uv = _candidates(pose, seed)
    a = _search(_searcher(uv))
    plain = _searcher(uv)
    plain._prefilter = lambda subs, n: (np.ones(len(subs), bool), np.ones(len(subs), bool))  # type: ignore[method-assign]
    plain._may_extend = lambda subs, hyp, window, spacing0=np.nan: np.ones(len(subs), bool)  # type: ignore[method-assign]
    monkeypatch.setattr(foosmen, "_equal_spacing_errors", lambda T, v: np.zeros(len(T)))
    b = _search(plain)
    assert len(a) == len(DEFAULT_LAYOUT.controlled)  # every rod was reached
    assert a == b


def test_hundreds_of_candidates_are_refused_before_any_search_with_what_to_do(monkeypatch):
    """A colour that also matches a textured field gives hundreds of blobs: the search would
    grow with their cube; it is refused before it starts, saying why and what to change."""

    def no_search(*args, **kwargs):
        raise AssertionError("the search started")

    monkeypatch.setattr(foosmen, "_Searcher", no_search)
    uv = np.random.default_rng(3).uniform(0, 1000, (300, 2))
    with pytest.raises(
        TableLayoutError, match="300 candidate blobs .* more than 77 for 11 foosmen.*--team-color"
    ):
        foosmen.identify_foosmen(uv)
    ok = foosmen.identify_foosmen  # 77 candidates are still searched (and this random set fails there)
    with pytest.raises(AssertionError, match="the search started"):
        ok(uv[:77])
