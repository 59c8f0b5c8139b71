"""``foosworld experiments paper``: grid, aggregation, report structure and one real (small) run.

The end-to-end test runs the whole ``--quick`` grid, as CI does (30 runs, about three
minutes on two cores; kept in pytest's cache for the next run of the same code, libraries
and renderer: tests/codecache.py), and checks the report's structure, that every run keeps the claims
of README.md's results table (the bounds are the README's numbers), and that the report's
tables are computed from its runs; the pending sections (alignment not available) are
checked on synthetic run records.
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
        f"--known-focal-px {FIXED_FOCAL_PX:g} --principal-point-std 0 --json"
    )
    assert (
        Job("calibrate", "b", 4, 3).reproduce()
        == "foosworld calibrate --sim --table b --pose 4 --seed 3 --principal-point-std 0 --json"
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


QUICK_ARGS = ("experiments", "paper", "--quick", "--jobs", "2", "--no-progress")


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory, pytestconfig: pytest.Config) -> Path:
    """The ``--quick`` report, made by the CLI; or, where an earlier run made it from byte-for-byte
    the same code, libraries and renderer, a copy of that one (tests/codecache.py)."""
    from codecache import cached_dir
    from foosworld.cli import main

    def build(out: Path) -> None:
        assert main([*QUICK_ARGS, "--out", str(out)]) == 0

    return cached_dir(pytestconfig, "paper-quick", QUICK_ARGS, build, tmp_path_factory.mktemp("paper"))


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


# What README.md's results table claims, per camera pose, for calibration on the simulator
# (bench_calibration.py: 4 tables × 5 seeds; the quick grid is a subset of those runs):
# |relative focal error| where it is observable, |relative λ error|, the worst |ratio error|
# (d_w) and |relative d_l error|. A printed "within 1.4 %" covers up to 1.45 %, hence the
# half unit of the last digit on each. None: no claim at that pose.
README_CALIBRATION = {
    1: {"focal_rel": None, "lambda_rel": None, "ratios_max_abs": 0.00215, "d_l_rel": 0.0085},
    2: {"focal_rel": 0.0145, "lambda_rel": 0.0285, "ratios_max_abs": 0.00115, "d_l_rel": 0.0075},
    3: {"focal_rel": None, "lambda_rel": None, "ratios_max_abs": 0.00215, "d_l_rel": 0.0085},
    4: {"focal_rel": 0.0125, "lambda_rel": 0.0175, "ratios_max_abs": 0.00375, "d_l_rel": 0.0065},
}
# README: still-ball alignment on EUTAFT, every position under 1 cm at poses 1, 2 and 4;
# at pose 3, 98 % of them (with a fixed f).
ALIGNED_CM = 1.0
# README: a run's mean alignment 0.04 ± 0.02 cm at pose 2 and 0.23 ± 0.16 at pose 4 (EUTAFT);
# these per-run bounds are the ones the play tests held before they moved here (the quick
# grid has those tests' runs: pose 2 seed 1, pose 4 seed 0).
MEAN_ALIGNED_CM = {2: 0.10, 4: 0.30}
# the player's own estimate of a still ball's table position, where it sees the ball, d_w
BALL_EST_DW = 0.02
REPROJECTION_PX = 3.0  # the rms reprojection of the fitted pose (every table and pose, px)


def _ball_estimate_breaches(name: str, positions: list[dict[str, Any]]) -> list[str]:
    """Where the player put a still ball, against the truth: seen at ≥ 5 of 6 positions (at
    the last tick it may be hidden behind the foosman that just aligned with it), each within
    ``BALL_EST_DW``."""
    seen = [p for p in positions if p["ball_xy_est_dw"] is not None]
    bad = [] if len(seen) >= 5 else [f"{name}: the ball seen at {len(seen)} of 6 positions"]
    for p in seen:
        off = math.dist(p["ball_xy_est_dw"], p["ball_xy_true_dw"])
        if not off < BALL_EST_DW:
            bad.append(f"{name}: a still ball estimated {off:.4f} d_w off")
    return bad


def check_against_the_readme(res: dict[str, Any]) -> list[str]:
    """Every number of a quick report that breaks a README claim, as a line saying which."""
    bad: list[str] = []
    over_1cm_pose3, positions_pose3 = 0, 0
    for r in res["runs"]:
        job = r["job"]
        name = f"{job['table']} pose {job['pose']} seed {job['seed']} f {job.get('focal')}"
        if job["kind"] == "checkerboard":
            if abs(r["checkerboard"]["error"]["focal_rel"]) >= 0.01:
                bad.append(
                    f"checkerboard {job['seed']}: f off by {r['checkerboard']['error']['focal_rel']:+.2%}"
                )
            continue
        if job["table"] == "eutaft" and ("failed" in r or "alignment_failed" in r):
            # README's alignment claims are every EUTAFT run's: a run that failed breaks them
            bad.append(f"{name}: {r.get('failed') or r.get('alignment_failed')}")
        if "failed" in r:
            continue
        est, err, claim = r["estimate"], r["error"], README_CALIBRATION[job["pose"]]
        if job["focal"] == "estimated" and job["pose"] in (1, 3) and est["focal_observable"]:
            bad.append(f"{name}: f reported observable (README: not observable at poses 1 and 3)")
        if job["focal"] == "estimated" and job["pose"] in (2, 4) and not est["focal_observable"]:
            bad.append(f"{name}: f not estimated ({est['focal_reason']}; README: within 1.4 % at pose 2)")
        if job["focal"] == "fixed" and (est["focal_used"] != "known" or est["focal_px"] != FIXED_FOCAL_PX):
            bad.append(f"{name}: the known f was not used ({est['focal_used']}, {est['focal_px']} px)")
        if not err["reprojection_px"] < REPROJECTION_PX:
            bad.append(f"{name}: reprojection {err['reprojection_px']:.2f} px")
        for key, bound in claim.items():
            if bound is None or (
                key == "focal_rel" and not (est["focal_observable"] and job["focal"] == "estimated")
            ):
                continue
            if not abs(err[key]) <= bound:
                bad.append(f"{name}: {key} {err[key]:+.5f} beyond {bound}")
        if not all(math.isfinite(v) for v in est["ratios"].values()):
            bad.append(f"{name}: a ratio is not finite")
        if "alignment" in r:
            errs = [p["alignment_cm"] for p in r["alignment"]["positions"]]
            if len(errs) != 6 or not all(math.isfinite(e) and e >= 0 for e in errs):
                bad.append(f"{name}: alignment {errs}")
            elif job["table"] != "eutaft":
                # no README claim for tables A-C; the player must hit the ball at all
                if sum(errs) / 6 >= 2.5:
                    bad.append(f"{name}: mean alignment {sum(errs) / 6:.2f} cm")
            elif job["pose"] == 3:
                over_1cm_pose3 += sum(e >= ALIGNED_CM for e in errs)
                positions_pose3 += len(errs)
            else:
                if max(errs) >= ALIGNED_CM:
                    bad.append(
                        f"{name}: a position aligned {max(errs):.2f} cm off (README: every one under 1 cm)"
                    )
                if sum(errs) / 6 > MEAN_ALIGNED_CM.get(job["pose"], math.inf):
                    bad.append(f"{name}: mean alignment {sum(errs) / 6:.2f} cm")
                if job["pose"] in MEAN_ALIGNED_CM:
                    bad += _ball_estimate_breaches(name, r["alignment"]["positions"])
    if over_1cm_pose3 > max(1, round(0.02 * positions_pose3)):
        bad.append(f"EUTAFT pose 3: {over_1cm_pose3} of {positions_pose3} positions 1 cm off or more")
    return bad


@pytest.mark.slow
def test_quick_report_numbers_keep_the_readme_claims(quick_report: Path) -> None:
    res = json.loads((quick_report / "results.json").read_text())
    assert check_against_the_readme(res) == []
    # the table's figures are computed from the runs, not copied: pose 2's mean focal length
    # over the runs that estimated it, against the truth
    t3 = res["tables"]["III"]["pose2"]["focal_px"]["ours"]
    f = [
        r["estimate"]["focal_px"]
        for r in res["runs"]
        if r["job"]["kind"] == "calibrate"
        and r["job"]["pose"] == 2
        and r["job"]["table"] == "eutaft"
        and r["job"]["focal"] == "estimated"
        and "failed" not in r
    ]
    assert t3["n"] == len(f) > 0 and t3["mean"] == pytest.approx(sum(f) / len(f), rel=1e-12)
    assert abs(t3["mean"] / FIXED_FOCAL_PX - 1) <= README_CALIBRATION[2]["focal_rel"]


@pytest.mark.slow
def test_report_rebuilds_from_results(quick_report: Path, tmp_path: Path) -> None:
    res = json.loads((quick_report / "results.json").read_text())
    pr = rebuild(res)
    write_report(pr, tmp_path)
    again = json.loads((tmp_path / "results.json").read_text())
    assert again["tables"] == res["tables"]
