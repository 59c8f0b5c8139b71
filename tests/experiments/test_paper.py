"""``foosworld experiments paper``: grid, aggregation, report structure and one real (small) run.

The end-to-end test runs the whole ``--quick`` grid, as CI does (30 runs, about three
minutes on two cores), and checks the report's structure and sanity bounds; the pending
sections (alignment not available) are checked on synthetic run records.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from foosworld.experiments.paper import (
    FIXED_FOCAL_PX,
    RATIO_KEYS,
    Job,
    PaperConfig,
    PaperRun,
    aggregate,
    better,
    build_grid,
    load_original,
    rebuild,
    stats,
)
from foosworld.experiments.report import render_markdown, write_report

SECTIONS = ("## Table III", "## Table IV", "## Table V", "## Table VI", "## Table VII", "## Table VIII")


# -- pure parts ---------------------------------------------------------------------------


def test_stats_and_better() -> None:
    s = stats([1.0, 2.0, 3.0, None, float("nan")])
    assert s["n"] == 3 and s["mean"] == pytest.approx(2.0) and s["std"] == pytest.approx(1.0)
    assert stats([])["mean"] is None
    # closer to the truth wins the bias, smaller std wins the spread
    assert better({"mean": 1150.0, "std": 5.0}, [1142, 38], 1152.0) == {"bias": "ours", "spread": "ours"}
    assert better({"mean": 1100.0, "std": 50.0}, [1142, 38], 1152.0) == {
        "bias": "original",
        "spread": "original",
    }
    assert better({"mean": 1152.2, "std": 38.2}, [1152, 38], 1152.0, tol=0.5)["spread"] == "tie"


def test_grid_counts_match_the_original_protocol() -> None:
    cfg = PaperConfig.make()
    jobs = build_grid(cfg, with_alignment=True)
    cal = [j for j in jobs if j.kind == "calibrate"]
    # EUTAFT: 4 poses × 10 seeds × (estimated, fixed); A, B, C: 4 poses × 5 seeds, fixed
    assert len([j for j in cal if j.table == "eutaft"]) == 80
    assert len([j for j in cal if j.table != "eutaft"]) == 60
    assert all(j.focal == "fixed" for j in cal if j.table != "eutaft")
    assert all(j.align for j in cal)
    assert len([j for j in jobs if j.kind == "checkerboard"]) == 10
    quick = build_grid(PaperConfig.make(quick=True), with_alignment=False)
    assert {j.seed for j in quick if j.kind == "calibrate"} == {0, 1}


def test_reproduce_lines() -> None:
    j = Job("calibrate", "eutaft", 2, 7, "fixed")
    assert j.reproduce() == (
        f"foosworld calibrate --sim --table eutaft --pose 2 --seed 7 "
        f"--known-focal-px {FIXED_FOCAL_PX:g} --json"
    )
    assert (
        Job("calibrate", "b", 4, 3).reproduce()
        == "foosworld calibrate --sim --table b --pose 4 --seed 3 --json"
    )


def _fake_run(
    table: str, pose: int, seed: int, focal: str, rng: np.random.Generator, align: bool
) -> dict[str, Any]:
    ratios = {
        "s_k": 0.277,
        "s_d": 0.648,
        "s_m": 0.247,
        "s_a": 0.416,
        "delta_k": 0.3615,
        "delta_d": 0.352,
        "delta_m": 0.18825,
        "delta_a": 0.292,
        "d_l": 1.64,
    }
    est = {k: v + rng.normal(0, 1e-3) for k, v in ratios.items()}
    observable = pose in (2, 4)
    f = FIXED_FOCAL_PX if focal == "fixed" else FIXED_FOCAL_PX * (1 + rng.normal(0, 0.01))
    rec: dict[str, Any] = {
        "job": {
            "kind": "calibrate",
            "table": table,
            "pose": pose,
            "seed": seed,
            "focal": focal,
            "light": "bright",
            "views": 0,
            "align": align,
        },
        "reproduce": "x",
        "estimate": {
            "focal_px": f,
            "focal_observable": observable or focal == "fixed",
            "focal_reason": "" if observable else "no perspective",
            "lambda": -153e-9,
            "ratios": est,
        },
        "truth": {"focal_px": FIXED_FOCAL_PX, "lambda": -153e-9, "ratios": ratios},
        "error": {"ratios": {k: est[k] - ratios[k] for k in RATIO_KEYS}},
        "width_cm": 64.0,
    }
    if align:
        rec["alignment"] = {
            "positions": [
                {
                    "ball_xy_true_dw": [0.3, 0.4],
                    "ball_xy_est_dw": [0.31, 0.4],
                    "rod": "defence",
                    "alignment_cm": abs(rng.normal(0, 0.2)),
                }
                for _ in range(6)
            ]
        }
    return rec


@pytest.mark.parametrize("align", [True, False])
def test_every_section_from_synthetic_runs(align: bool) -> None:
    rng = np.random.default_rng(0)
    cfg = PaperConfig.make(quick=True)
    runs = [
        _fake_run(j.table, j.pose, j.seed, j.focal, rng, align)
        for j in build_grid(cfg, with_alignment=align)
        if j.kind == "calibrate"
    ]
    tables = aggregate(runs, cfg, load_original(), with_alignment=align)
    assert set(tables) == {"III", "IV", "V", "VI", "VII", "VIII"}
    pr = PaperRun(
        cfg,
        runs,
        tables,
        align,
        1.0,
        1,
        "foosworld experiments paper --out x --quick",
        [] if align else ["VI", "VIII", "fig11", "fig12"],
    )
    md = render_markdown(pr, [])
    for sec in SECTIONS:
        assert sec in md
    assert "original" in md and "QUICK" in md
    assert ("Pending" in md) is (not align)
    assert tables["III"]["pose1"]["focal_px"]["ours"]["n"] == 0  # flagged, not averaged
    assert tables["III"]["pose2"]["focal_px"]["ours"]["n"] == 2


# -- end to end ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from foosworld.cli import main

    out = tmp_path_factory.mktemp("paper")
    rc = main(
        [
            "experiments",
            "paper",
            "--out",
            str(out),
            "--quick",
            "--jobs",
            "2",
            "--no-progress",
        ]
    )
    assert rc == 0
    return out


@pytest.mark.slow
def test_quick_report_structure(quick_report: Path) -> None:
    md = (quick_report / "report.md").read_text()
    for sec in SECTIONS:
        assert sec in md
    res = json.loads((quick_report / "results.json").read_text())
    assert {"meta", "tables", "runs"} <= set(res)
    assert {"command", "seeds", "config", "elapsed_s", "versions"} <= set(res["meta"])
    assert res["meta"]["seeds"]["eutaft"] == [0, 1]
    assert {"III", "IV", "V", "VI"} <= set(res["tables"])
    for fig in res["meta"]["figures"]:
        assert (quick_report / fig).is_file()
        assert f"]({fig})" in md  # embedded with a relative path
    assert "fig_focal.png" in res["meta"]["figures"]
    if res["meta"]["alignment_available"]:
        assert {"fig11_ball_positions.png", "fig12_alignment.png"} <= set(res["meta"]["figures"])
    else:
        assert "Pending" in md
    # A run may fail (it says why, and the report counts it), but not many.
    why = [w for w in (r.get("failed") or r.get("alignment_failed") for r in res["runs"]) if w]
    assert len(why) <= 0.1 * len(res["runs"]), why
    assert all(len(w) > 40 for w in why)  # what was seen, not just an exception's type
    for r in res["runs"]:
        assert r["reproduce"].startswith(("foosworld calibrate --sim", "python -c"))


@pytest.mark.slow
def test_quick_report_numbers_are_sane(quick_report: Path) -> None:
    res = json.loads((quick_report / "results.json").read_text())
    for r in res["runs"]:
        if r["job"]["kind"] == "checkerboard":
            assert abs(r["checkerboard"]["error"]["focal_rel"]) < 0.01
            continue
        if "failed" in r:
            continue
        est, err = r["estimate"], r["error"]
        if est["focal_observable"]:
            assert abs(err["focal_rel"]) < 0.10
        assert err["ratios_max_abs"] < 0.02
        assert abs(err["d_l_rel"]) < 0.05
        assert all(math.isfinite(v) for v in est["ratios"].values())
        if "alignment" in r:
            errs = [p["alignment_cm"] for p in r["alignment"]["positions"]]
            # single positions can miss (the player occasionally tracks something else);
            # the mean over the six must stay within the "hits at all" limit
            assert len(errs) == 6 and all(math.isfinite(e) and e >= 0 for e in errs)
            assert sum(errs) / 6 < 2.5
    t3 = res["tables"]["III"]["pose2"]
    assert t3["focal_px"]["original"] == [1142, 38]
    assert abs(t3["focal_px"]["ours"]["mean"] / FIXED_FOCAL_PX - 1) < 0.10


@pytest.mark.slow
def test_report_rebuilds_from_results(quick_report: Path, tmp_path: Path) -> None:
    res = json.loads((quick_report / "results.json").read_text())
    pr = rebuild(res)
    write_report(pr, tmp_path)
    again = json.loads((tmp_path / "results.json").read_text())
    assert again["tables"] == res["tables"]
