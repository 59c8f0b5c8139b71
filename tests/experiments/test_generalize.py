"""``experiments generalize``: the worlds it draws, how it judges a draw, and a tiny grid."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from foosworld.experiments import generalize as gen


def test_worlds_are_seeded_varied_and_within_the_ranges():
    from foosworld.sim.poses import corners_in_view

    a = [gen.draw_world(7, i) for i in range(8)]
    assert a == [gen.draw_world(7, i) for i in range(8)]  # same seed, same worlds
    assert a[0] != gen.draw_world(8, 0)
    json.dumps(a)  # plain data
    for w in a:
        t, c = w["table"], w["camera"]
        assert 56 <= t["width_cm"] <= 76 and 1.55 <= t["length_ratio"] <= 1.9
        assert 0 <= c["tilt_deg"] <= 45
        W, H = c["image_size_px"]
        assert abs(c["principal_point_px"][0] - W / 2) <= 0.04 * W
        assert abs(c["principal_point_px"][1] - H / 2) <= 0.04 * H
        profile, cam, kwargs = gen.build_world(w)
        assert corners_in_view(cam, profile)
        for role in ("keeper", "defence", "midfield", "attack"):  # eq. 12 off by at most 3 %
            n = profile.layout.rod("controlled", role).n_men
            s, d = profile.ratios.stroke(role), profile.ratios.spacing(role)
            width = s + 2 * d if n == 1 else s + (n - 1) * d
            assert abs(width - 1) <= 0.0301
            if n == 1:  # invariant 6: a single keeper's stroke stays centred between its stoppers
                assert width == pytest.approx(1.0, abs=1e-4)  # strokes kept to 4 decimals, spacings to 5
    assert len({w["camera"]["lens"]["model"] for w in a}) >= 2


def test_judge_bounds_flags_and_confident_wrong():
    err = {
        "focal_rel": 0.01,
        "focal_true_px": 1000.0,
        "lambda_abs": 0.0,
        "ratios_max_abs": 0.002,
        "d_l_rel": 0.004,
        "alignment_cm": 0.2,
        "edges_rms_px": 0.3,
    }
    est = {"focal_observable": True, "focal_std_px": 10.0, "lambda_std": 1e-9}
    assert gen.judge(err, est, "division") == ("ok", False, [])
    # f 1 % off with a std of 0.2 %: confidently wrong, though within the 2 % bound
    assert gen.judge(err, {**est, "focal_std_px": 2.0}, "division") == ("ok", True, [])
    assert gen.judge({**err, "focal_rel": 0.035}, est, "division")[:2] == ("out_of_bounds", True)
    assert gen.judge({**err, "focal_rel": None}, {**est, "focal_observable": False}, "brown") == (
        "flagged",
        False,
        [],
    )
    assert gen.judge({**err, "alignment_cm": None}, est, "division")[2] == ["alignment_cm"]
    # λ is judged by its std only where the lens is the division model
    assert gen.judge({**err, "lambda_abs": 5e-9}, est, "division")[1]
    assert not gen.judge({**err, "lambda_abs": 5e-9}, est, "fisheye")[1]


def test_edge_straightness_is_zero_for_the_true_lens_and_not_for_a_wrong_one():
    from foosworld.camera import Camera
    from foosworld.sim.lens import Lens, make_camera
    from foosworld.sim.poses import reference_pose
    from foosworld.sim.profiles import load_profile

    p = load_profile("eutaft")
    cam = reference_pose(2, p)
    assert gen.edges_rms_px(cam, cam, p) < 1e-6
    no_lens = Camera(cam.focal_px, cam.principal_point_px, 0.0, cam.rvec, cam.tvec, cam.image_size_px)
    assert gen.edges_rms_px(cam, no_lens, p) > 1
    # a Brown–Conrady lens undistorted by its best division λ: nearly, not exactly, straight
    lens = make_camera(1000.0, (560.0, 700.0), Lens("brown", k=(-0.2, 0.05, 0.0)), (1080, 1440))
    brown = reference_pose(2, p, lens)
    best = Camera(
        brown.focal_px, brown.principal_point_px, brown.lam, brown.rvec, brown.tvec, brown.image_size_px
    )
    rms = gen.edges_rms_px(brown, best, p)
    assert rms is not None and 1e-4 < rms < gen.edges_rms_px(
        brown, no_lens.with_pose(brown.rvec, brown.tvec), p
    )


def test_a_draw_over_its_cpu_time_is_a_crash_that_says_where_it_was():
    res = gen.run_grid(1, 3, 1, cpu_limit_s=1.0, small=True)
    d = res["draws"][0]
    assert d["status"] == "crash" and "CPU time" in d["message"]
    assert res["summary"]["crash"] == 1
    # where the draw was, in foosworld's code: not the signal handler that stopped it
    assert re.search(r"it was at: \w+/\w+\.py:\d+ in [\w<>]+$", d["message"]), d["message"]
    assert "_on_limit" not in d["message"]


@pytest.mark.slow
def test_tiny_grid_gives_the_schema_and_the_same_result_for_the_same_seed(tmp_path):
    from foosworld.cli import main

    first = tmp_path / "a"
    assert (
        main(
            [
                "experiments",
                "generalize",
                "--n",
                "2",
                "--seed",
                "5",
                "--jobs",
                "2",
                "--small",
                "--out",
                str(first),
            ]
        )
        == 0
    )
    res = json.loads((first / "results.json").read_text())
    s = res["summary"]
    assert set(s) >= {"n", "ok", "flagged", "failed", "crash", "confident_wrong"} and s["n"] == 2
    assert sum(s[k] for k in gen.STATUSES) == 2
    for d in res["draws"]:
        assert {"index", "world", "status", "error"} <= set(d)
        assert d["status"] in gen.STATUSES
        if d["status"] in ("failed", "crash"):
            assert d["message"]
        else:
            for key in (
                "focal_rel",
                "lambda_rel",
                "ratios_max_abs",
                "d_l_rel",
                "alignment_cm",
                "edges_rms_px",
                "ball_not_found",
                "ball_error_dw_max",
            ):
                assert key in d["error"]
    assert (first / "report.md").read_text().startswith("# Calibration on randomized")
    assert (first / "errors.png").is_file() and (first / "status.png").is_file()
    # the same seed: the same worlds and outcomes (timings aside)
    again = gen.run_grid(1, 5, 1, small=True)  # the first draw again (a draw depends on its index only)

    def strip(r: dict) -> list:
        return [{k: v for k, v in d.items() if k not in ("timing_s", "traceback")} for d in r["draws"]]

    a, b = strip(res), strip(json.loads(json.dumps(again)))
    for da, db in zip(a[:1], b, strict=True):
        if da["status"] == "crash" and "CPU time" in da.get("message", ""):
            continue  # a draw at its CPU limit can end a little earlier or later
        assert json.dumps(da, sort_keys=True) == json.dumps(db, sort_keys=True)
    assert np.isfinite(res["elapsed_s"])


def test_own_cpu_counts_the_main_thread_and_not_a_renderer_s_worker_threads(monkeypatch):
    """The CPU limit charges a draw its main thread's computing, less that thread's rendering; CPU
    of other threads (the OpenGL rasteriser's workers, which run on after a render call) is left out."""
    import threading
    import time

    def spin(seconds: float) -> None:
        clock = time.pthread_getcpuclockid(threading.get_ident())
        end = time.clock_gettime(clock) + seconds
        while time.clock_gettime(clock) < end:
            pass

    class FakeSim:
        render_thread_cpu_s = 0.0

    sim = FakeSim()
    monkeypatch.setattr(gen, "_CURRENT_SIM", [sim])
    before = gen._own_cpu_s()
    worker = threading.Thread(target=spin, args=(0.4,))
    worker.start()
    worker.join()
    assert gen._own_cpu_s() - before < 0.1  # another thread's 0.4 s: not the draw's
    spin(0.3)
    assert gen._own_cpu_s() - before >= 0.29  # the main thread's own: counted
    sim.render_thread_cpu_s = 0.3
    assert gen._own_cpu_s() - before < 0.1  # ...less its rendering
