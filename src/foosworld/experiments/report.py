"""Write a :class:`~foosworld.experiments.paper.PaperRun` as ``report.md``, figures and ``results.json``.

The only module of the evaluation that touches files. Figures use matplotlib's Agg backend.
"""

from __future__ import annotations

import datetime as _dt
import json
import platform
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from types import ModuleType

from foosworld.experiments.paper import FIXED_FOCAL_PX, RATIO_KEYS, PaperRun
from foosworld.jsonio import json_safe

BETTER_RULE = (
    "**How “better” is judged.** Each cell is judged twice, *bias / spread*. *Bias*: the mean closer "
    "to the truth — for us the simulator's value, for the original its hand-measured real value (or, "
    "for f, its checkerboard 1152 px); for alignment errors simply the smaller mean error. *Spread*: the "
    "smaller standard deviation over the runs. Differences below the tables' last printed digit are a "
    "“tie”. λ has no ground truth in the original (its reference 153·10⁻⁹ is its own estimate), so λ is "
    "judged by spread only. Where one side gives no f (not observable) the cell says so. Caveat: ours are "
    "simulated runs against an exact truth, the original's are real images against hand measurements "
    "(±0.01 d_w for tables A–C), so “better” compares like with like only loosely."
)
RATIO_NAMES = {
    "s_k": "s_k",
    "s_d": "s_d",
    "s_m": "s_m",
    "s_a": "s_a",
    "delta_k": "δ_k",
    "delta_d": "δ_d",
    "delta_m": "δ_m",
    "delta_a": "δ_a",
    "d_l": "d_l",
}


def _ms(s: dict[str, Any] | None, digits: int) -> str:
    if not s or s.get("mean") is None:
        return "—"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def _pair(p: Any, digits: int) -> str:
    if p is None:
        return "—"
    return f"{float(p[0]):.{digits}f} ± {float(p[1]):.{digits}f}"


def _b(b: dict[str, str] | None) -> str:
    if not b:
        return "—"
    if b.get("spread", "—") == "—":
        return b.get("bias", "—")
    return f"{b['bias']} / {b['spread']}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


# -- sections -------------------------------------------------------------------------------


def _pose_cells(t: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """A table's per-pose cells as (pose number, cell), in the table's order."""
    return [(k.removeprefix("pose"), c) for k, c in t.items() if k.startswith("pose")]


def _sec_iii(t: dict[str, Any]) -> str:
    rows = []
    for pose, cell in _pose_cells(t):
        f, lam = cell["focal_px"], cell["lambda_1e-9"]
        f_ours = _ms(f["ours"], 1) if f["ours"]["n"] else "not observable"
        if f["unobservable"] and f["ours"]["n"]:
            f_ours += f" ({f['unobservable']}/{f['runs']} flagged not observable)"
        elif f["unobservable"]:
            f_ours += f" ({f['unobservable']}/{f['runs']} runs)"
        f_orig = _pair(f["original"], 0) if f["original"] else "not estimable"
        rows.append(
            [
                pose,
                f_ours,
                f_orig,
                _b(f["better"]),
                _ms(lam["ours"], 1),
                _pair(lam["original_magnitude"], 1),
                lam["better"]["spread"],
            ]
        )
    text = [
        "## Table III — focal length and lens distortion per camera pose (EUTAFT)",
        "",
        f"Truth: f = {FIXED_FOCAL_PX:.0f} px; λ = "
        f"{next((c['lambda_1e-9']['truth'] for k, c in t.items() if k.startswith('pose')), float('nan')):.0f}"
        "·10⁻⁹ px⁻² (barrel; METHOD §4: with eq. 4 as written barrel means λ < 0 — the original "
        "reports the magnitude, so its column is |λ|). " + t["_how"] + ".",
        "",
        _table(
            [
                "pose",
                "f ours (px)",
                "f original (px)",
                "better f (bias / spread)",
                "λ ours (10⁻⁹, signed)",
                "\\|λ\\| original (10⁻⁹)",
                "better λ (spread)",
            ],
            rows,
        ),
    ]
    reasons = sorted({r for _, c in _pose_cells(t) for r in c["focal_px"]["reasons"]})
    if reasons:
        text += ["", "Why f was flagged not observable: " + "; ".join(f"“{r}”" for r in reasons) + "."]
    cb = t.get("checkerboard")
    if cb:
        text += [
            "",
            "**Checkerboard baseline** (the original's reference method, run on the same simulated "
            f"camera): {cb['views']}-view OpenCV `calibrateCamera` (k1, k2, p1, p2, k3, free principal "
            f"point), {cb['focal_px']['n']} calibrations with different board poses and noise.",
            "",
            _table(
                ["", "ours (simulated checkerboard)", "truth", "original (checkerboard)"],
                [
                    [
                        "f (px)",
                        _ms(cb["focal_px"], 1),
                        f"{cb['truth_focal_px']:.0f}",
                        f"{cb['original_focal_px']:.0f} (K = {cb['original_K'][0][0]}, c = "
                        f"({cb['original_K'][0][2]}, {cb['original_K'][1][2]}))",
                    ],
                    [
                        "λ-equivalent (10⁻⁹)",
                        _ms(cb["lambda_equivalent_1e-9"], 1),
                        f"{cb['truth_lambda_1e-9']:.0f}",
                        "—",
                    ],
                    ["division-model fit RMS (px)", _ms(cb["lambda_fit_rms_px"], 3), "—", "—"],
                    ["reprojection RMS (px)", _ms(cb["reprojection_px"], 3), "—", "—"],
                ],
            ),
            "",
            "OpenCV's polynomial model is not the division model. The λ-equivalent is the division-model "
            "λ that best reproduces OpenCV's fitted distortion within the radius the corners covered "
            f"(≈ {cb['lambda_fit_radius_px']['mean']:.0f} px of the principal point); the fit RMS says "
            "how well one λ describes it — it is meaningful only because that is well below a pixel.",
        ]
    return "\n".join(text)


RATIO_HEADER = [
    "ratio",
    "real (sim truth)",
    "ours mean ± std",
    "real (original)",
    "original mean ± std",
    "better (bias / spread)",
]


def _ratio_row(key: str, c: dict[str, Any]) -> list[str]:
    """One ratio of Tables IV and VII (×10⁻³ of d_w): truth, ours, the original's."""
    return [
        RATIO_NAMES[key],
        f"{c['truth']:.1f}" if c["truth"] is not None else "—",
        _ms(c["ours"], 2),
        f"{c['original_real']}",
        _pair(c["original"], 1),
        _b(c["better"]),
    ]


def _sec_iv(t: dict[str, Any]) -> str:
    rows = []
    for k in RATIO_KEYS:
        rows.append(_ratio_row(k, t[k]))
    worst = ""
    if "worst_abs_error_1e-3" in t:
        worst = (
            f"Worst single offset over all runs: {t['worst_abs_error_1e-3'] / 1e3:.4f} d_w "
            f"({t['worst_abs_error_cm']:.2f} cm); original: 0.006 (0.38 cm)."
        )
    return "\n".join(
        [
            "## Table IV — EUTAFT topology ratios (×10⁻³ of d_w)",
            "",
            f"{t['_how']}; {t['runs']} runs.",
            "",
            _table(RATIO_HEADER, rows),
            "",
            worst,
        ]
    )


def _sec_v(t: dict[str, Any]) -> str:
    rows = []
    for pose, cell in _pose_cells(t):
        e, f = cell["estimated"], cell["fixed"]
        note = f" ({e['focal_unobservable']} with f not observable)" if e["focal_unobservable"] else ""
        rows.append(
            [
                pose,
                _ms(e["ours"], 3) + note,
                _pair(e["original"], 3),
                _b(e["better"]),
                _ms(f["ours"], 3),
                _pair(f["original"], 3),
                _b(f["better"]),
            ]
        )
    truth = next((c["fixed"]["truth"] for _, c in _pose_cells(t)), None)
    return "\n".join(
        [
            "## Table V — table length d_l/d_w per pose (EUTAFT)",
            "",
            f"Real: {truth} (simulator) and {t['real_original']} (original). Where f is not observable "
            "the calibration uses a nominal f for the pose only, and d_l (eq. 16) inherits its error.",
            "",
            _table(
                [
                    "pose",
                    "ours, estimated f",
                    "original, estimated f",
                    "better",
                    "ours, fixed f",
                    "original, fixed f",
                    "better",
                ],
                rows,
            ),
        ]
    )


def _pending(title: str) -> str:
    return "\n".join(
        [
            title,
            "",
            "**Pending** — the static-ball alignment scenario was not run (`--no-alignment`). "
            "No numbers are filled in; re-run `foosworld experiments paper` without it.",
        ]
    )


def _frac(s: dict[str, Any] | None) -> str:
    if not s or s.get("frac_below_1cm") is None:
        return "—"
    failed = f" ({s['failed_runs']} failed run(s) counted as misses)" if s.get("failed_runs") else ""
    return f"{100 * s['frac_below_1cm']:.0f} % / {100 * s['frac_below_2_5cm']:.0f} %{failed}"


ALIGN_HOW = (
    "Distance along the rod (Y) between the ball and the nearest foosman of the rod in reach, from the "
    "simulator's truth, after the player has had 1.2 s of simulated time per ball position "
    "(it first finds the ball, then moves); mean ± std over "
    "6 ball positions × the runs that started; in the fractions below 1 and 2.5 cm a run that failed "
    "to start counts its 6 positions as misses. "
    "Limits: < 1 cm hits straight, < 2.5 cm hits at all (ball 3 cm, feet 2 cm). "
    "The last columns are the player's own ball estimate at that moment against the truth (cm; “n lost” = "
    "positions where it had no estimate) — the quantity of Fig. 11."
)


def _ball(s: dict[str, Any] | None) -> str:
    if not s or not s.get("ball_error_cm") or s["ball_error_cm"].get("median") is None:
        return "—"
    lost = f", {s['ball_not_found']} lost" if s.get("ball_not_found") else ""
    return f"{s['ball_error_cm']['median']:.2f} cm (max {s['ball_error_cm']['max']:.1f}{lost})"


def _alignment_vs_original(c: dict[str, Any]) -> list[str]:
    """Ours, the original's and which is better, for one alignment cell (Tables VI, VIII; cm)."""
    return [_ms(c["ours"], 2), _pair(c["original"], 2), _b(c["better"])]


def _sec_vi(t: dict[str, Any]) -> str:
    title = "## Table VI — rod alignment error per pose (EUTAFT, cm)"
    if t.get("pending"):
        return _pending(title)
    rows = []
    for pose, cell in _pose_cells(t):
        e, f = cell["estimated"], cell["fixed"]
        rows.append(
            [
                pose,
                *_alignment_vs_original(e),
                *_alignment_vs_original(f),
                _frac(e["ours"]),
                _frac(f["ours"]),
                _ball(e["ours"]),
                _ball(f["ours"]),
            ]
        )
    return "\n".join(
        [
            title,
            "",
            ALIGN_HOW,
            "",
            _table(
                [
                    "pose",
                    "ours, est. f",
                    "original, est. f",
                    "better",
                    "ours, fixed f",
                    "original, fixed f",
                    "better",
                    "ours < 1 / < 2.5 cm (est.)",
                    "ours < 1 / < 2.5 cm (fixed)",
                    "ball estimate error, median (est.)",
                    "ball estimate error, median (fixed)",
                ],
                rows,
            ),
            "",
            "![Ball estimates](fig11_ball_positions.png)",
            "",
            "![Alignment error](fig12_alignment.png)",
        ]
    )


def _sec_vii(t: dict[str, Any]) -> str:
    out = ["## Table VII — tables A, B, C: topology ratios incl. d_l (×10⁻³ of d_w)", "", t["_how"] + "."]
    for tab, row in t.items():
        if tab.startswith("_"):
            continue
        rows = []
        for k, c in row.items():
            if k in ("runs", "failed"):
                continue
            rows.append(_ratio_row(k, c))
        fail = f", {row['failed']} failed" if row["failed"] else ""
        out += [
            "",
            f"**Table {tab.upper()}** ({row['runs']} runs{fail})",
            "",
            _table(RATIO_HEADER, rows),
        ]
    return "\n".join(out)


def _sec_viii(t: dict[str, Any]) -> str:
    title = "## Table VIII — tables A, B, C: rod alignment error, fixed f (cm)"
    if any(row.get("pending") for row in t.values()):
        return _pending(title)
    rows = []
    for tab, row in t.items():
        for pose, cell in _pose_cells(row):
            f = cell["fixed"]
            rows.append(
                [
                    tab.upper(),
                    pose,
                    *_alignment_vs_original(f),
                    _frac(f["ours"]),
                    _ball(f["ours"]),
                ]
            )
    return "\n".join(
        [
            title,
            "",
            "As Table VI, fixed f.",
            "",
            _table(
                [
                    "table",
                    "pose",
                    "ours",
                    "original",
                    "better",
                    "ours < 1 / < 2.5 cm",
                    "ball estimate error, median",
                ],
                rows,
            ),
            "",
            "![Alignment error, tables A–C](fig12_other_tables.png)",
        ]
    )


def render_markdown(pr: PaperRun, figures: list[str]) -> str:
    cfg = pr.config
    t = pr.tables
    label = (
        "QUICK (2 runs per cell on EUTAFT, 1 on A–C — a smoke test, not the evaluation)"
        if cfg.quick
        else "full"
    )
    failed = sum(1 for r in pr.runs if "failed" in r or "alignment_failed" in r)
    head = [
        "# The original's evaluation, re-run on the simulator",
        "",
        f"*{label} run · {len(pr.runs)} runs ({failed} failed) in {pr.elapsed_s / 60:.1f} min on "
        f"{pr.workers} worker(s) · seeds from {cfg.seed} · generated by* `{pr.command}`",
        "",
        "Tables III–VIII and Figs 11–12 of Jebbink, Senden & van de Molengraft (TU/e 2022), METHOD §8, "
        "with the original's numbers (marked *original*) beside ours. Every number is in "
        "[`results.json`](results.json) with the command that reproduces its run alone "
        "(e.g. `foosworld calibrate --sim --table eutaft --pose 2 --seed 7 --json`; fixed f adds "
        f"`--known-focal-px {FIXED_FOCAL_PX:g}`). Runs: EUTAFT {cfg.runs_eutaft} per pose "
        f"(original 10), tables A–C {cfg.runs_other} per pose (original 5); light: {cfg.light}. "
        "Mean ± sample std over the runs.",
        "",
        BETTER_RULE,
    ]
    if pr.pending:
        head += [
            "",
            "**Pending:** " + ", ".join(pr.pending) + " — the static-ball alignment scenario was not "
            "run (`--no-alignment`); those sections say so instead of showing numbers.",
        ]
    body = []
    if "III" in t:
        body += [_sec_iii(t["III"])]
        if "fig_focal.png" in figures:
            body += ["![Focal length per pose](fig_focal.png)"]
    if "IV" in t:
        body += [_sec_iv(t["IV"])]
    if "V" in t:
        body += [_sec_v(t["V"])]
    if "VI" in t:
        body += [_sec_vi(t["VI"])]
    if "VII" in t:
        body += [_sec_vii(t["VII"])]
    if "VIII" in t:
        body += [_sec_viii(t["VIII"])]
    fails = [r for r in pr.runs if "failed" in r or "alignment_failed" in r]
    if fails:
        body += [
            "## Failed runs",
            "",
            _table(
                ["run", "error", "reproduce"],
                [
                    [
                        f"{r['job']['kind']} {r['job']['table']} pose {r['job']['pose']} "
                        f"seed {r['job']['seed']} {r['job']['focal']}"
                        + ("" if "failed" in r else " (alignment only)"),
                        r.get("failed", r.get("alignment_failed", "")).replace("|", "/")[:200],
                        f"`{r.get('reproduce_alignment') or r['reproduce']}`",
                    ]
                    for r in fails
                ],
            ),
        ]
    return "\n".join(head) + "\n\n" + "\n\n".join(body) + "\n"


# -- figures ---------------------------------------------------------------------------------


def _plt() -> ModuleType:  # matplotlib.pyplot, loaded only for figures
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_focal(pr: PaperRun, path: Path) -> None:
    """f per pose: each run, the truth, the original's mean ± std."""
    plt = _plt()
    t3 = pr.tables["III"]
    orig = {k: v for k, v in _orig_focal(pr).items()}
    fig, ax = plt.subplots(figsize=(7, 4))
    for r in pr.runs:
        j = r["job"]
        if j["kind"] != "calibrate" or j["table"] != "eutaft" or j["focal"] != "estimated" or "failed" in r:
            continue
        obs = r["estimate"]["focal_observable"]
        x = j["pose"] - 0.08 + 0.02 * np.random.default_rng(j["seed"]).standard_normal()
        ax.plot(
            x, r["estimate"]["focal_px"], "o" if obs else "x", color="C0" if obs else "C3", ms=4, alpha=0.8
        )
    for p, o in orig.items():
        if o is not None:
            ax.errorbar(p + 0.12, o[0], yerr=o[1], fmt="D", color="C1", capsize=3)
    ax.axhline(FIXED_FOCAL_PX, color="k", lw=0.8, ls="--")
    ax.plot([], [], "o", color="C0", label="ours (observable)")
    ax.plot([], [], "x", color="C3", label="ours (flagged not observable: nominal f, not a result)")
    ax.errorbar([], [], yerr=[], fmt="D", color="C1", label="original mean ± std")
    ax.plot([], [], "k--", lw=0.8, label=f"truth {FIXED_FOCAL_PX:.0f} px")
    poses = [int(k[4:]) for k in t3 if k.startswith("pose")]
    ax.set_xticks(poses)
    ax.set_xlabel("camera pose")
    ax.set_ylabel("f (px)")
    ax.set_title("Focal length per pose, EUTAFT")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _orig_focal(pr: PaperRun) -> dict[int, Any]:
    t3 = pr.tables["III"]
    return {int(k[4:]): v["focal_px"]["original"] for k, v in t3.items() if k.startswith("pose")}


def fig_ball_positions(pr: PaperRun, path: Path) -> None:
    """As the original's Fig. 11: estimated against true ball positions per pose (EUTAFT, cm)."""
    plt = _plt()
    t6 = pr.tables["VI"]
    poses = [k for k in t6 if k.startswith("pose")]
    width_cm = next((r.get("width_cm", 64.0) for r in pr.runs if r["job"]["table"] == "eutaft"), 64.0)
    d_l = next(
        (
            r["truth"]["ratios"]["d_l"]
            for r in pr.runs
            if r["job"]["kind"] == "calibrate" and r["job"]["table"] == "eutaft" and "truth" in r
        ),
        1.64,
    )
    fig, axes = plt.subplots(1, len(poses), figsize=(3.6 * len(poses), 3.2), squeeze=False)
    for ax, key in zip(axes[0], poses, strict=True):
        ax.add_patch(plt.Rectangle((0, 0), d_l * width_cm, width_cm, fill=False, color="0.5"))
        pos = t6[key].get("fixed", {}).get("positions") or t6[key].get("estimated", {}).get("positions") or []
        if pos:
            tru = np.array([p["ball_xy_true_dw"] for p in pos], float) * width_cm
            ax.plot(tru[:, 0], tru[:, 1], "k+", ms=12, mew=1.2, label="true")
        for focal, marker, col in (("estimated", "o", "C0"), ("fixed", "x", "C1")):
            cell = t6[key].get(focal, {})
            pos = [p for p in cell.get("positions") or [] if p["ball_xy_est_dw"] is not None]
            if not pos:
                continue
            est = np.array([p["ball_xy_est_dw"] for p in pos], float) * width_cm
            tru = np.array([p["ball_xy_true_dw"] for p in pos], float) * width_cm
            for a, b in zip(tru, est, strict=True):
                ax.plot([a[0], b[0]], [a[1], b[1]], "-", color=col, lw=0.6, alpha=0.6)
            ax.plot(est[:, 0], est[:, 1], marker, color=col, ms=3, alpha=0.7, label=f"estimate, {focal} f")
        ax.set_title(f"pose {key[4:]}")
        ax.set_aspect("equal")
        ax.set_xlabel("X (cm)")
        ax.set_ylabel("Y (cm)")
    axes[0][0].legend(fontsize=6, loc="upper right")
    fig.suptitle("Ball: estimated vs true positions (EUTAFT)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_alignment(rows: dict[str, Any], labels: list[tuple[str, str]], path: Path, title: str) -> None:
    """As the original's Fig. 12: alignment error per pose with the 1 cm and 2.5 cm limits.

    ``labels``: (row key in ``rows`` (a table), focal) pairs, one box per pose and pair.
    """
    plt = _plt()
    first = next(iter(rows.values()))
    poses = [k for k in first if k.startswith("pose")]
    fig, ax = plt.subplots(figsize=(8, 4))
    n = len(labels)
    width = 0.8 / n
    for i, (tab, focal) in enumerate(labels):
        data, xs, origs = [], [], []
        for j, key in enumerate(poses):
            cell = rows[tab][key].get(focal, {})
            errs = [p["alignment_cm"] for p in cell.get("positions") or [] if p["alignment_cm"] is not None]
            data.append(errs or [np.nan])
            xs.append(j + 1 + (i - (n - 1) / 2) * width)
            origs.append(cell.get("original"))
        bp = ax.boxplot(data, positions=xs, widths=width * 0.8, patch_artist=True, showfliers=True)
        for b in bp["boxes"]:
            b.set_facecolor(f"C{i}")
            b.set_alpha(0.5)
        ax.plot(
            [],
            [],
            "s",
            color=f"C{i}",
            alpha=0.5,
            label=f"ours: {tab.upper() if tab != 'eutaft' else 'EUTAFT'}, {focal} f",
        )
        ox = [x for x, o in zip(xs, origs, strict=True) if o is not None]
        oy = [o[0] for o in origs if o is not None]
        ax.plot(ox, oy, "D", color=f"C{i}", mec="k", ms=5)
    ax.plot([], [], "D", color="w", mec="k", label="original mean")
    ax.axhline(1.0, color="C2", ls="--", lw=1, label="1 cm: hits straight")
    ax.axhline(2.5, color="C3", ls="--", lw=1, label="2.5 cm: hits at all")
    ax.set_xticks(range(1, len(poses) + 1), [k[4:] for k in poses])
    ax.set_xlabel("camera pose")
    ax.set_ylabel("alignment error (cm)")
    ax.set_ylim(bottom=0)
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def make_figures(pr: PaperRun, out: Path) -> list[str]:
    made = []
    t = pr.tables
    if "III" in t:
        fig_focal(pr, out / "fig_focal.png")
        made.append("fig_focal.png")
    if "VI" in t and not t["VI"].get("pending"):
        fig_ball_positions(pr, out / "fig11_ball_positions.png")
        fig_alignment(
            {"eutaft": t["VI"]},
            [("eutaft", "estimated"), ("eutaft", "fixed")],
            out / "fig12_alignment.png",
            "Rod alignment error per pose, EUTAFT",
        )
        made += ["fig11_ball_positions.png", "fig12_alignment.png"]
    if "VIII" in t and not any(r.get("pending") for r in t["VIII"].values()):
        fig_alignment(
            t["VIII"],
            [(tab, "fixed") for tab in t["VIII"]],
            out / "fig12_other_tables.png",
            "Rod alignment error per pose, tables A–C, fixed f",
        )
        made.append("fig12_other_tables.png")
    return made


def results_dict(pr: PaperRun, figures: list[str]) -> dict[str, Any]:
    import cv2

    import foosworld

    cfg = pr.config
    versions = {
        "foosworld": foosworld.__version__,
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "python": platform.python_version(),
    }
    try:
        import mujoco

        versions["mujoco"] = mujoco.__version__
    except ImportError:  # pragma: no cover
        pass
    return json_safe(
        {
            "meta": {
                "command": pr.command,
                "generated_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                "quick": cfg.quick,
                "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
                "seeds": {
                    "eutaft": list(range(cfg.seed, cfg.seed + cfg.runs_eutaft)),
                    "other_tables": list(range(cfg.seed, cfg.seed + cfg.runs_other)),
                    "checkerboard": list(range(cfg.seed, cfg.seed + cfg.checkerboard_runs)),
                },
                "fixed_focal_px": FIXED_FOCAL_PX,
                "workers": pr.workers,
                "elapsed_s": pr.elapsed_s,
                "alignment_available": pr.alignment,
                "pending": pr.pending,
                "figures": figures,
                "versions": versions,
                "better_rule": BETTER_RULE,
                "units": {
                    "focal_px": "px",
                    "lambda_1e-9": "1e-9 px^-2 (signed, METHOD §4)",
                    "ratios": "1e-3 of d_w (Tables IV, VII)",
                    "d_l": "d_l/d_w (Table V)",
                    "alignment": "cm",
                },
            },
            "tables": pr.tables,
            "runs": pr.runs,
        }
    )


def write_report(pr: PaperRun, out: Path) -> dict[str, Path]:
    """Write ``report.md``, ``results.json`` and the figures into ``out`` (created)."""
    out.mkdir(parents=True, exist_ok=True)
    figures = make_figures(pr, out)
    (out / "results.json").write_text(json.dumps(results_dict(pr, figures), indent=1))
    (out / "report.md").write_text(render_markdown(pr, figures))
    return {"report": out / "report.md", "results": out / "results.json", **{f: out / f for f in figures}}
