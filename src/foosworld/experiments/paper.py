"""Re-run the original work's evaluation (METHOD §8) on the simulator: Tables III–VIII.

The grid of runs is data (:func:`build_grid`), each run is one call of an existing entry
point (:func:`run_job`), the tables are a pure function of the runs (:func:`aggregate`), and
:mod:`foosworld.experiments.report` turns them into ``report.md``, figures and
``results.json``. Every run carries the command line that reproduces it alone.

Which runs feed which table:

* III (f, λ per pose) — EUTAFT, estimated f, ``runs_eutaft`` seeds per pose; beside it the
  OpenCV checkerboard baseline (:mod:`foosworld.experiments.checkerboard`).
* IV (EUTAFT ratios) — the same runs, pooled over all poses.
* V (d_l/d_w per pose) — EUTAFT, estimated and fixed f (f = 1152 px, the true value).
* VI (rod alignment per pose) — EUTAFT static-ball scenario, estimated and fixed f.
* VII (ratios of tables A, B, C incl. d_l) — fixed f, ``runs_other`` seeds per pose, pooled.
* VIII (alignment on A, B, C per pose) — fixed f.

Alignment runs :func:`foosworld.experiments.play_sim.static_ball_alignment` after each
calibration; with ``alignment=False`` (``--no-alignment``) Tables VI and VIII are marked
pending rather than filled in.
"""

from __future__ import annotations

import json
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from foosworld.jsonio import json_safe

ORIGINAL_RESULTS_FILE = "original_results.json"
FIXED_FOCAL_PX = 1152.0  # the simulated camera's true f (and the original's checkerboard value)
RATIO_KEYS = ("s_k", "s_d", "s_m", "s_a", "delta_k", "delta_d", "delta_m", "delta_a")
OTHER_TABLES = ("a", "b", "c")


@dataclass(frozen=True)
class PaperConfig:
    """What to run. ``quick``: 2 runs per cell on EUTAFT, 1 per pose on tables A–C, a smaller checkerboard."""

    seed: int = 0
    quick: bool = False
    tables: tuple[str, ...] = ("eutaft", "a", "b", "c")
    poses: tuple[int, ...] = (1, 2, 3, 4)
    runs_eutaft: int = 10
    runs_other: int = 5
    checkerboard_runs: int = 10
    checkerboard_views: int = 12
    alignment: bool = True
    light: str = "bright"

    @classmethod
    def make(
        cls,
        *,
        quick: bool = False,
        seed: int = 0,
        tables: Sequence[str] | None = None,
        poses: Sequence[int] | None = None,
        runs: int | None = None,
        checkerboard: bool = True,
        alignment: bool = True,
    ) -> PaperConfig:
        # quick: 2 runs per cell on EUTAFT, 1 per pose on A-C (keeps it within ~3 min on 2 cores)
        n_e, n_o, n_cb, n_views = (2, 1, 2, 6) if quick else (10, 5, 10, 12)
        if runs is not None:
            n_e = n_o = n_cb = runs
        return cls(
            seed=seed,
            quick=quick,
            tables=tuple(tables or cls.tables),
            poses=tuple(poses or cls.poses),
            runs_eutaft=n_e,
            runs_other=n_o,
            checkerboard_runs=n_cb if checkerboard else 0,
            checkerboard_views=n_views,
            alignment=alignment,
        )


@dataclass(frozen=True)
class Job:
    """One run: ``kind`` is "calibrate" or "checkerboard"; ``focal`` "estimated" or "fixed".

    ``align``: after calibrating, also run the static-ball alignment scenario on the same
    calibrated table (the scenario's own calibration is the calibration of this run).
    """

    kind: str
    table: str
    pose: int | None
    seed: int
    focal: str = "estimated"
    light: str = "bright"
    views: int = 0
    align: bool = False

    @property
    def focal_px(self) -> float | None:
        return FIXED_FOCAL_PX if self.focal == "fixed" else None

    def reproduce(self) -> str:
        """The command that repeats this run's calibration (or checkerboard) on its own."""
        if self.kind == "calibrate":
            cmd = f"foosworld calibrate --sim --table {self.table} --pose {self.pose} --seed {self.seed}"
            if self.light != "bright":
                cmd += f" --light {self.light}"
            if self.focal == "fixed":
                cmd += f" --known-focal-px {FIXED_FOCAL_PX:g}"
            return cmd + " --principal-point-std 0 --json"
        return (
            'python -c "from foosworld.experiments.checkerboard import calibrate_checkerboard as c; '
            "from foosworld.sim.poses import default_intrinsics as d; "
            f'print(c(d(), n_views={self.views}, seed={self.seed}))"'
        )

    def reproduce_alignment(self) -> str | None:
        """The command that repeats this run's alignment scenario (calibration included)."""
        if not self.align:
            return None
        fp = f", focal_px={FIXED_FOCAL_PX:g}" if self.focal == "fixed" else ""
        return (
            'python -c "from foosworld.experiments.play_sim import static_ball_alignment '
            f"as f; print(f('{self.table}', {self.pose}, {self.seed}{fp}, light='{self.light}'))\""
        )


def build_grid(cfg: PaperConfig, with_alignment: bool) -> list[Job]:
    """Every run the tables need, longest kinds first (better packing over workers)."""
    jobs: list[Job] = []
    seeds_e = range(cfg.seed, cfg.seed + cfg.runs_eutaft)
    seeds_o = range(cfg.seed, cfg.seed + cfg.runs_other)
    for table in cfg.tables:
        seeds, focals = (seeds_e, ("estimated", "fixed")) if table == "eutaft" else (seeds_o, ("fixed",))
        for pose in cfg.poses:
            for focal in focals:
                jobs += [
                    Job("calibrate", table, pose, s, focal, cfg.light, align=with_alignment) for s in seeds
                ]
    jobs += [
        Job("checkerboard", "-", None, cfg.seed + i, "-", cfg.light, cfg.checkerboard_views)
        for i in range(cfg.checkerboard_runs)
    ]
    return jobs


def run_job(job: Job) -> dict[str, Any]:
    """Run one job in this process; a failure is a result too (with its message)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    rec: dict[str, Any] = {"job": asdict(job), "reproduce": job.reproduce()}
    if job.align:
        rec["reproduce_alignment"] = job.reproduce_alignment()
    t0 = time.perf_counter()
    try:
        if job.kind == "calibrate" and job.align:
            rec.update(_calibrate_and_align(job))
        elif job.kind == "calibrate":
            rec.update(_calibrate(job))
        elif job.kind == "checkerboard":
            from foosworld.experiments.checkerboard import calibrate_checkerboard
            from foosworld.sim.poses import default_intrinsics

            rec["checkerboard"] = json_safe(calibrate_checkerboard(default_intrinsics(), job.views, job.seed))
        else:
            raise ValueError(f"unknown job kind {job.kind!r}")
    except Exception as exc:  # noqa: BLE001 - recorded and reported, never silently dropped
        rec["failed"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=5)
    rec["wall_s"] = time.perf_counter() - t0
    return rec


_EST_KEYS = (
    "focal_px",
    "focal_observable",
    "focal_reason",
    "focal_std_px",
    "focal_used",
    "lambda",
    "lambda_std",
    "ratios",
    "reprojection_px",
)


def _calibrate(job: Job) -> dict[str, Any]:
    from foosworld.calibration.pipeline import CalibrationSettings
    from foosworld.experiments.sim_calibration import run
    from foosworld.sim.profiles import load_profile

    profile = load_profile(job.table)
    # the settings `foosworld calibrate` uses with the reproduce line's options, so it gives the
    # same numbers; the principal point known at the image centre, as the original assumed
    # (METHOD §4) and the reference cameras have it
    r = run(
        profile,
        pose=job.pose,
        light=job.light,
        seed=job.seed,
        focal_px=job.focal_px,
        settings=CalibrationSettings(layout=profile.layout, refine=False, principal_point_std_frac=0.0),
    )
    est = r["estimate"]
    return {
        "estimate": {k: est.get(k) for k in _EST_KEYS},
        "truth": r["truth"],
        "error": r["error"],
        "timing_s": r["timing_s"],
        "notes": r["notes"],
        "width_cm": profile.width_cm,
    }


def _calibrate_and_align(job: Job) -> dict[str, Any]:
    """Calibrate, then run the static-ball scenario on that calibration (one table, one build).

    Falls back to a plain calibration (alignment recorded as failed) when the scenario
    cannot start, so a ball-identification failure does not lose the calibration numbers.
    """
    from foosworld.experiments.play_sim import new_session, new_sim, static_ball_alignment
    from foosworld.experiments.sim_calibration import compare, truth_dict
    from foosworld.sim.profiles import load_profile

    if job.pose is None:
        raise ValueError(f"an alignment run needs a camera pose: {job}")
    pose = job.pose
    profile = load_profile(job.table)
    try:
        session = new_session(
            new_sim(profile, pose, job.seed, light=job.light),
            focal_px=job.focal_px,
            principal_point_std_frac=0.0,
        )
    except Exception as exc:  # noqa: BLE001
        out = _calibrate(job)
        out["alignment_failed"] = f"{type(exc).__name__}: {exc}"
        return out
    try:
        calib = session.calib
        cam = session.sim.camera
        est = json_safe(calib.estimate_dict())
        out = {
            "estimate": {k: est.get(k) for k in _EST_KEYS},
            "truth": json_safe(truth_dict(profile, cam)),
            "error": json_safe(compare(calib, profile, cam)),
            "timing_s": {"total": calib.total_s, "compute": calib.compute_s},
            "notes": list(calib.notes),
            "width_cm": profile.width_cm,
        }
        try:
            out["alignment"] = json_safe(
                static_ball_alignment(
                    profile, pose, job.seed, focal_px=job.focal_px, light=job.light, session=session
                )
            )
        except Exception as exc:  # noqa: BLE001
            out["alignment_failed"] = f"{type(exc).__name__}: {exc}"
        return out
    finally:
        session.sim.close()


def run_grid(jobs: Sequence[Job], n_workers: int, progress: bool = True) -> list[dict[str, Any]]:
    """Run ``jobs`` over ``n_workers`` processes with a tqdm bar; results in job order."""
    from tqdm import tqdm

    out: list[dict[str, Any] | None] = [None] * len(jobs)
    bar = tqdm(total=len(jobs), desc="paper", unit="run", disable=not progress, smoothing=0.05)
    if n_workers <= 1:
        for i, job in enumerate(jobs):
            bar.set_postfix_str(f"{job.kind} {job.table} pose {job.pose}")
            out[i] = run_job(job)
            bar.update()
    else:
        # spawn, not fork: a forked child would inherit this process's GL context and
        # threads (the renderer's), which deadlocks
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(
            max_workers=n_workers, mp_context=multiprocessing.get_context("spawn")
        ) as pool:
            futs = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futs):
                i = futs[fut]
                out[i] = fut.result()
                bar.set_postfix_str(f"{jobs[i].kind} {jobs[i].table} pose {jobs[i].pose}")
                bar.update()
    bar.close()
    return [r for r in out if r is not None]


# -- aggregation (pure) -------------------------------------------------------------------


def stats(values: Iterable[float | None]) -> dict[str, Any]:
    """Mean, sample std (ddof = 1, 0 for one value), min, max and count of the finite values."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "min": float(v.min()),
        "max": float(v.max()),
        "n": int(v.size),
    }


def better(
    ours: dict[str, Any], original: Sequence[float] | None, truth: float | None, tol: float = 0.0
) -> dict[str, str]:
    """Which of ours and the original is better, judged twice.

    * ``bias``: the mean closer to the truth (``truth`` None: not judged);
    * ``spread``: the smaller std.

    Differences no larger than ``tol`` (the tables' display resolution) are a "tie".
    """
    res = {"bias": "—", "spread": "—"}
    if original is None or ours.get("mean") is None:
        return res
    o_mean, o_std = float(original[0]), float(original[1])
    if truth is not None:
        res["bias"] = _pick(abs(ours["mean"] - truth), abs(o_mean - truth), tol)
    res["spread"] = _pick(ours["std"], o_std, tol)
    return res


def smaller(ours: dict[str, Any], original: Sequence[float] | None, tol: float = 0.0) -> dict[str, str]:
    """For errors: smaller mean error is better ("bias"), smaller std ("spread")."""
    if original is None or ours.get("mean") is None:
        return {"bias": "—", "spread": "—"}
    return {
        "bias": _pick(ours["mean"], float(original[0]), tol),
        "spread": _pick(ours["std"], float(original[1]), tol),
    }


def _pick(ours: float, original: float, tol: float) -> str:
    if abs(ours - original) <= tol:
        return "tie"
    return "ours" if ours < original else "original"


def _ok(runs: Iterable[dict[str, Any]], kind: str, **match: Any) -> list[dict[str, Any]]:
    out = []
    for r in runs:
        j = r["job"]
        if j["kind"] == kind and "failed" not in r and all(j[k] == v for k, v in match.items()):
            out.append(r)
    return out


def _failed(runs: Iterable[dict[str, Any]], kind: str, **match: Any) -> int:
    return sum(
        1
        for r in runs
        if r["job"]["kind"] == kind and "failed" in r and all(r["job"][k] == v for k, v in match.items())
    )


def aggregate(
    runs: Sequence[dict[str, Any]], cfg: PaperConfig, original: dict[str, Any], with_alignment: bool
) -> dict[str, Any]:
    """Tables III–VIII (ours beside the original's) from the per-run records."""
    tables: dict[str, Any] = {}
    poses = [p for p in cfg.poses]
    if "eutaft" in cfg.tables:
        tables["III"] = _table_iii(runs, poses, original)
        tables["IV"] = _table_iv(runs, original)
        tables["V"] = _table_v(runs, poses, original)
        tables["VI"] = _table_alignment(
            runs, ["eutaft"], poses, ("estimated", "fixed"), original, with_alignment
        )["eutaft"]
    others = [t for t in cfg.tables if t in OTHER_TABLES]
    if others:
        tables["VII"] = _table_vii(runs, others, original)
        tables["VIII"] = _table_alignment(runs, others, poses, ("fixed",), original, with_alignment)
    return tables


def _table_iii(runs: Sequence[dict[str, Any]], poses: list[int], orig: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "_how": "EUTAFT, estimated f; f statistics over the runs where the calibration "
        "reports f observable; λ signed (METHOD §4), the original reports |λ|"
    }
    truth_f = FIXED_FOCAL_PX
    for p in poses:
        rs = _ok(runs, "calibrate", table="eutaft", pose=p, focal="estimated")
        obs = [r for r in rs if r["estimate"]["focal_observable"]]
        f_stats = stats(r["estimate"]["focal_px"] for r in obs)
        lam = stats(r["estimate"]["lambda"] * 1e9 for r in rs)
        lam_mag = stats(abs(r["estimate"]["lambda"]) * 1e9 for r in rs)
        truth_lam = rs[0]["truth"]["lambda"] * 1e9 if rs else None
        o_f = orig["table_III_focal_px"].get(f"pose{p}")
        o_l = orig["table_III_lambda_1e-9"].get(f"pose{p}")
        f_better = better(f_stats, o_f, truth_f, tol=0.5)
        if f_stats["n"] == 0 and rs:
            # we say "not observable" instead of giving a number
            f_better = {
                "bias": "tie (neither gives f)" if o_f is None else "ours (flags it, no wrong f)",
                "spread": "—",
            }
        elif o_f is None and f_stats["n"]:
            f_better = {"bias": "ours (original: not estimable)", "spread": "—"}
        out[f"pose{p}"] = {
            "focal_px": {
                "ours": f_stats,
                "original": o_f,
                "truth": truth_f,
                "runs": len(rs),
                "unobservable": len(rs) - len(obs),
                "reasons": sorted(
                    {r["estimate"]["focal_reason"] for r in rs if not r["estimate"]["focal_observable"]}
                ),
                "failed": _failed(runs, "calibrate", table="eutaft", pose=p, focal="estimated"),
                "better": f_better,
            },
            "lambda_1e-9": {
                "ours": lam,
                "ours_magnitude": lam_mag,
                "original_magnitude": o_l,
                "truth": truth_lam,
                # the original's lens has no ground truth: judge the spread only
                "better": {"bias": "—", "spread": better(lam_mag, o_l, None, tol=0.05)["spread"]},
            },
        }
    cb = [r["checkerboard"] for r in _ok(runs, "checkerboard")]
    if cb:
        out["checkerboard"] = {
            "focal_px": stats(c["estimate"]["focal_px"] for c in cb),
            "lambda_equivalent_1e-9": stats(c["estimate"]["lambda_equivalent"] * 1e9 for c in cb),
            "lambda_fit_rms_px": stats(c["estimate"]["lambda_fit_rms_px"] for c in cb),
            "lambda_fit_radius_px": stats(c["estimate"]["lambda_fit_radius_px"] for c in cb),
            "reprojection_px": stats(c["estimate"]["reprojection_px"] for c in cb),
            "views_detected": stats(c["views_detected"] for c in cb),
            "views": cb[0]["views"],
            "truth_focal_px": cb[0]["truth"]["focal_px"],
            "truth_lambda_1e-9": cb[0]["truth"]["lambda"] * 1e9,
            "original_focal_px": orig["camera"]["focal_fixed_px"],
            "original_K": orig["camera"]["checkerboard_K"],
        }
    return out


def _ratio_cell(
    rs: Sequence[dict[str, Any]], key: str, o: dict[str, Any], i: int, with_abs_error: bool
) -> dict[str, Any]:
    """One ratio over runs ``rs`` (×10⁻³ of d_w) beside the original's ``i``-th (Tables IV, VII)."""
    ours = stats(r["estimate"]["ratios"][key] * 1e3 for r in rs)
    truth = rs[0]["truth"]["ratios"][key] * 1e3 if rs else None
    orig_pair = [o["mean"][i], o["std"][i]]
    b = better(ours, orig_pair, None, tol=0.05)
    if truth is not None and ours["mean"] is not None:
        b["bias"] = _pick(abs(ours["mean"] - truth), abs(o["mean"][i] - o["real"][i]), 0.5)
    cell: dict[str, Any] = {"ours": ours, "truth": truth}
    if with_abs_error:
        cell["abs_error"] = stats(abs(r["error"]["ratios"][key]) * 1e3 for r in rs)
    return {**cell, "original": orig_pair, "original_real": o["real"][i], "better": b}


def _table_iv(runs: Sequence[dict[str, Any]], orig: dict[str, Any]) -> dict[str, Any]:
    o = orig["table_IV_eutaft_ratios_1e-3"]
    rs = _ok(runs, "calibrate", table="eutaft", focal="estimated")
    out: dict[str, Any] = {
        "_how": "EUTAFT, estimated f, pooled over every pose; ratios over d_w, ×10⁻³",
        "runs": len(rs),
    }
    for i, k in enumerate(RATIO_KEYS):
        out[k] = _ratio_cell(rs, k, o, i, with_abs_error=True)
    if rs:
        out["worst_abs_error_1e-3"] = max(abs(v) * 1e3 for r in rs for v in r["error"]["ratios"].values())
        out["worst_abs_error_cm"] = out["worst_abs_error_1e-3"] * 1e-3 * rs[0]["width_cm"]
    return out


def _table_v(runs: Sequence[dict[str, Any]], poses: list[int], orig: dict[str, Any]) -> dict[str, Any]:
    o = orig["table_V_dl_dw"]
    out: dict[str, Any] = {
        "_how": "EUTAFT d_l/d_w; estimated f, and f fixed to 1152 px",
        "real_original": o["real"],
    }
    for p in poses:
        row: dict[str, Any] = {}
        for focal, key in (("estimated", "estimated_focal"), ("fixed", "fixed_focal")):
            rs = _ok(runs, "calibrate", table="eutaft", pose=p, focal=focal)
            ours = stats(r["estimate"]["ratios"]["d_l"] for r in rs)
            truth = rs[0]["truth"]["ratios"]["d_l"] if rs else None
            o_pair = o[key].get(f"pose{p}")
            b = better(ours, o_pair, None, tol=0.0005)
            if truth is not None and ours["mean"] is not None and o_pair is not None:
                b["bias"] = _pick(abs(ours["mean"] - truth), abs(o_pair[0] - o["real"]), 0.005)
            row[focal] = {
                "ours": ours,
                "truth": truth,
                "original": o_pair,
                "better": b,
                "focal_unobservable": sum(1 for r in rs if not r["estimate"]["focal_observable"])
                if focal == "estimated"
                else 0,
            }
        out[f"pose{p}"] = row
    return out


def _alignment_cell(rs: list[dict[str, Any]], failed: int = 0) -> dict[str, Any]:
    """Alignment error statistics (cm) over positions × runs, plus the ball estimate's error.

    A run that failed to start aligns nothing: its six positions count as misses in the
    fractions below 1 and 2.5 cm (``failed_runs`` says how many; mean ± std are over the
    runs that started).
    """
    errs = [pos["alignment_cm"] for r in rs for pos in r["alignment"]["positions"]]
    s = stats(errs)
    v = np.array([e for e in errs if e is not None and math.isfinite(e)])
    n_all = len(errs) + 6 * failed  # a position never measured (NaN) or of a failed run is a miss
    s["frac_below_1cm"] = float(np.sum(v < 1.0) / n_all) if n_all else None
    s["frac_below_2_5cm"] = float(np.sum(v < 2.5) / n_all) if n_all else None
    s["failed_runs"] = failed
    ball = []
    for r in rs:
        for pos in r["alignment"]["positions"]:
            if pos.get("ball_xy_est_dw") is not None:
                d = np.subtract(pos["ball_xy_est_dw"], pos["ball_xy_true_dw"])
                ball.append(float(np.hypot(*d)) * r.get("width_cm", 64.0))
    s["ball_error_cm"] = stats(ball)
    s["ball_error_cm"]["median"] = float(np.median(ball)) if ball else None
    s["ball_not_found"] = sum(
        1 for r in rs for pos in r["alignment"]["positions"] if pos.get("ball_xy_est_dw") is None
    )
    return s


def _table_alignment(
    runs: Sequence[dict[str, Any]],
    tables: list[str],
    poses: list[int],
    focals: tuple[str, ...],
    orig: dict[str, Any],
    available: bool,
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for t in tables:
        rows: dict[str, Any] = {"pending": not available}
        for p in poses:
            row: dict[str, Any] = {}
            for focal in focals:
                if t == "eutaft":
                    o_pair = orig["table_VI_alignment_cm"][f"{focal}_focal"].get(f"pose{p}")
                else:
                    o_pair = orig["table_VIII_other_tables_alignment_cm_fixed_focal"][t.upper()].get(
                        f"pose{p}"
                    )
                if not available:
                    row[focal] = {"ours": None, "original": o_pair, "better": {"bias": "—", "spread": "—"}}
                    continue
                cal = [
                    r
                    for r in runs
                    if r["job"]["kind"] == "calibrate"
                    and r["job"]["table"] == t
                    and r["job"]["pose"] == p
                    and r["job"]["focal"] == focal
                ]
                rs = [r for r in cal if "alignment" in r]
                ours = _alignment_cell(rs, failed=len(cal) - len(rs))
                row[focal] = {
                    "ours": ours,
                    "original": o_pair,
                    "better": smaller(ours, o_pair, tol=0.005),
                    "runs": len(rs),
                    "failed": len(cal) - len(rs),
                    "positions": [
                        {"seed": r["job"]["seed"], **pos} for r in rs for pos in r["alignment"]["positions"]
                    ],
                }
            rows[f"pose{p}"] = row
        out[t] = rows
    return out


def _table_vii(runs: Sequence[dict[str, Any]], tables: list[str], orig: dict[str, Any]) -> dict[str, Any]:
    o_all = orig["table_VII_other_tables_ratios_1e-3"]
    keys = list(o_all["keys"])
    out: dict[str, Any] = {"_how": "fixed f (1152 px), pooled over every pose; ratios over d_w, ×10⁻³"}
    for t in tables:
        o = o_all[t.upper()]
        rs = _ok(runs, "calibrate", table=t, focal="fixed")
        row: dict[str, Any] = {"runs": len(rs), "failed": _failed(runs, "calibrate", table=t, focal="fixed")}
        for i, k in enumerate(keys):
            row[k] = _ratio_cell(rs, k, o, i, with_abs_error=False)
        out[t] = row
    return out


def load_original(path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The original's numbers (``/work/shared/reference`` or a copy shipped beside this module)."""
    from pathlib import Path

    candidates = [Path(path)] if path else []
    candidates += [
        Path(__file__).with_name(ORIGINAL_RESULTS_FILE),
        Path("/work/shared/reference") / ORIGINAL_RESULTS_FILE,
    ]
    for c in candidates:
        if c.is_file():
            return dict(json.loads(c.read_text()))
    raise FileNotFoundError(
        f"the original's results ({ORIGINAL_RESULTS_FILE}) not found in "
        + ", ".join(str(c) for c in candidates)
    )


@dataclass
class PaperRun:
    """Everything one ``foosworld experiments paper`` produced."""

    config: PaperConfig
    runs: list[dict[str, Any]]
    tables: dict[str, Any]
    alignment: bool
    elapsed_s: float
    workers: int
    command: str
    pending: list[str] = field(default_factory=list)


def run_paper(
    cfg: PaperConfig,
    workers: int,
    command: str = "",
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> PaperRun:
    """Build the grid, run it, aggregate. No files: :mod:`report` writes them."""
    with_align = cfg.alignment
    pending = [] if with_align else ["VI", "VIII", "fig11", "fig12"]
    jobs = build_grid(cfg, with_align)
    if log:
        log(f"{len(jobs)} runs on {workers} worker(s)")
    t0 = time.perf_counter()
    runs = run_grid(jobs, workers, progress=progress)
    elapsed = time.perf_counter() - t0
    tables = aggregate(runs, cfg, load_original(), with_align)
    return PaperRun(cfg, runs, tables, with_align, elapsed, workers, command, pending)


def rebuild(results: dict[str, Any]) -> PaperRun:
    """A :class:`PaperRun` from a written ``results.json``: re-aggregate without re-running."""
    meta = results["meta"]
    c = dict(meta["config"])
    c["tables"], c["poses"] = tuple(c["tables"]), tuple(c["poses"])
    cfg = PaperConfig(**c)
    runs = list(results["runs"])
    tables = aggregate(runs, cfg, load_original(), bool(meta["alignment_available"]))
    return PaperRun(
        cfg,
        runs,
        tables,
        bool(meta["alignment_available"]),
        float(meta["elapsed_s"]),
        int(meta["workers"]),
        meta["command"],
        list(meta["pending"]),
    )
