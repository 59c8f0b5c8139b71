"""``foosworld experiments generalize``: calibration on randomized simulated worlds, judged by truth.

Draw ``n`` worlds from a seed (:func:`draw_world`): a table (width 56–76 cm, d_l/d_w
1.55–1.9, strokes and spacings over the range of real tables, spacings off eq. 12 by up
to 3 %, foosmen of their own width and style, sometimes a 3-man keeper, team-coloured
bumpers and handles), colours from a wide palette, light, people at the handles and
reaching over, camera effects, and a camera anywhere above the table that sees all of it
(tilt 0–45°, any roll, portrait or landscape, 720p–1440p, 60–120° lenses or a 120–150°
fisheye, division, Brown–Conrady or fisheye lens, the principal point off centre).

On each world (:func:`run_draw`) the calibration runs from a cold start, then a still-ball
alignment at the six positions of METHOD §8; both are judged against the simulator's truth
only afterwards. Each draw runs in its own process with a CPU-time limit
(:data:`CPU_LIMIT_S` for everything but the simulator's rendering; a draw that exceeds it is
a crash, reported with where it was), so a hung draw cannot hang the grid.

Status of a draw (:func:`judge`):

* ``ok``: f reported observable and within 2 %, every ratio within 0.004 d_w, d_l within 1 %,
  alignment within 0.5 cm at every position, straight table edges straight to 0.5 px RMS
  after undistortion with the estimated lens;
* ``flagged``: f reported unobservable, the rest within those bounds;
* ``out_of_bounds``: calibrated without an error, but some quantity outside its bound;
* ``failed``: a :class:`foosworld.errors.CalibrationError` or a
  :class:`foosworld.topology.TableLayoutError` (what was seen breaks an invariant), with its
  message: the errors the method raises to say it cannot, and why;
* ``crash``: any other exception (with its traceback), or the CPU-time limit exceeded.

``confident_wrong`` counts draws where a quantity reported observable is off by more
than 3 of its reported standard deviations (f; λ where the lens is the division model,
so that a true λ exists), or f is more than 3 % off while reported observable.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

CPU_LIMIT_S = 60.0
"""CPU seconds a draw may use for calibration and alignment; beyond it the draw is a crash. The
simulator's rendering is not counted (a real camera delivers its frames for free); it is reported."""
RENDER_ALLOWANCE = 8.0
"""A draw's CPU including rendering is capped at this many times :data:`CPU_LIMIT_S` (a backstop
for a draw stuck in C, where the watchdog's signal is not handled). The simulator renders on the
CPU: seed 0's draw 17 spends 190-275 s rendering for 12 s of its own."""
WALL_LIMIT_S = 1800.0
"""Wall-clock backstop for a draw that hangs without using the CPU (a shared, loaded machine is slow)."""

BOUNDS = {
    "focal_rel": 0.02,
    "ratios_max_abs": 0.004,
    "d_l_rel": 0.01,
    "alignment_cm": 0.5,
    "edges_rms_px": 0.5,
}
CONFIDENT_SIGMAS = 3.0
CONFIDENT_FOCAL_REL = 0.03
STATUSES = ("ok", "flagged", "out_of_bounds", "failed", "crash")

# -- the palette of the world -------------------------------------------------------
TEAM_PALETTE: dict[str, str] = {
    "red": "#c62828",
    "blue": "#1565c0",
    "white": "#f2f2f2",
    "black": "#1c1c1c",
    "yellow": "#f9d71c",
    "orange": "#ef6c00",
    "silver": "#b0b4b8",
    "skin": "#d9a47a",
    "purple": "#6a1b9a",
    "teal": "#00838f",
    "green": "#2e9d3a",  # close to a green field
    "navy": "#1a237e",
    "pink": "#e91e63",
    "brown": "#6d4c41",
}
BALL_PALETTE = {"white": "#fafafa", "yellow": "#ffeb3b", "orange": "#ff6d00", "black": "#202020"}
FIELD_PALETTE = {"green": "#2e7d32", "dark green": "#1b5e20", "blue": "#1e4e8c", "grey": "#6e7275"}
SKIN_PALETTE = ("#f1c27d", "#e0ac69", "#c68642", "#8d5524", "#ffdbac", "#5c3a21")
RESOLUTIONS = ((1280, 720), (1920, 1080), (2560, 1440))
CANVAS_BUDGET_PX = 9.0e6  # undistorted canvas a frame renders (a fisheye's is larger than the frame)


def _hex(rgb: np.ndarray) -> str:
    c = np.clip(np.rint(np.asarray(rgb, float) * 255), 0, 255).astype(int)
    return "#" + "".join(f"{int(v):02x}" for v in c)


def _jitter(rng: np.random.Generator, hex_color: str, amount: float = 0.04) -> str:
    base = np.array([int(hex_color[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return _hex(base + rng.uniform(-amount, amount, 3))


# -- drawing a world ------------------------------------------------------------------
def _draw_table(rng: np.random.Generator, index: int) -> dict[str, Any]:
    width = float(rng.uniform(56.0, 76.0))
    keeper_men = 3 if rng.random() < 0.15 else 1
    strokes = {
        "keeper": float(rng.uniform(0.30, 0.42) if keeper_men == 3 else rng.uniform(0.25, 0.40)),
        "defence": float(rng.uniform(0.55, 0.68)),
        "midfield": float(rng.uniform(0.18, 0.26)),
        "attack": float(rng.uniform(0.30, 0.43)),
    }
    men = {"keeper": keeper_men, "defence": 2, "midfield": 5, "attack": 3}
    spacings = {}
    for role, s in strokes.items():
        n = men[role]
        off = float(rng.uniform(-0.03, 0.03)) if rng.random() < 0.6 else 0.0  # eq. 12 broken by `off`
        # a single keeper's stroke stays centred between its stoppers (invariant 6: the goal is
        # the table's middle), so eq. 12's keeper form holds; `off` is drawn all the same, to
        # keep the draws that follow
        spacings[role] = (1.0 - s) / 2.0 if n == 1 else (1.0 + off - s) / (n - 1)
    ball_cm = float(rng.uniform(3.0, 3.6))
    teams = rng.choice(list(TEAM_PALETTE), size=2, replace=False)
    field_name = str(rng.choice(list(FIELD_PALETTE)))
    ball_name = str(rng.choice(list(BALL_PALETTE)))
    colours = {
        "controlled": _jitter(rng, TEAM_PALETTE[str(teams[0])]),
        "opponent": _jitter(rng, TEAM_PALETTE[str(teams[1])]),
        "ball": _jitter(rng, BALL_PALETTE[ball_name], 0.02),
        "field": _jitter(rng, FIELD_PALETTE[field_name], 0.03),
    }
    hardware = {}
    for key in ("bumpers", "handles"):
        kind = str(rng.choice(["none", "team", "black", "grey"], p=[0.3, 0.35, 0.25, 0.1]))
        if kind != "none":
            hardware[key] = {"team": "team", "black": "#151515", "grey": "#8a8a8a"}[kind]
    table: dict[str, Any] = {
        "name": f"world-{index}",
        "width_cm": round(width, 2),
        "length_ratio": round(float(rng.uniform(1.55, 1.9)), 4),
        "ball_diameter_cm": round(ball_cm, 2),
        "foot_width_cm": round(float(rng.uniform(1.8, 2.6)), 2),
        "foosman_width_cm": round(float(ball_cm * rng.uniform(0.7, 1.1)), 2),
        "foosman_style": str(rng.choice(["classic", "round", "slim"])),
        "strokes": {k: round(v, 4) for k, v in strokes.items()},
        "spacings": {k: round(v, 5) for k, v in spacings.items()},
        "colors": colours,
        "hardware": hardware,
        "names": {
            "controlled": str(teams[0]),
            "opponent": str(teams[1]),
            "ball": ball_name,
            "field": field_name,
        },
    }
    if keeper_men == 3:
        from foosworld.topology import DEFAULT_LAYOUT

        table["rods"] = [
            {"team": r.team, "role": r.role, "men": 3 if r.role == "keeper" else r.n_men}
            for r in DEFAULT_LAYOUT.rods
        ]
    return table


def _draw_light(rng: np.random.Generator) -> dict[str, Any]:
    kind = str(rng.choice(["bright", "dim", "uneven", "warm", "cool", "spot", "shadows", "random"]))
    if kind != "random":
        return {"name": kind}
    tint = rng.uniform(0.85, 1.15, 3)
    lamps = []
    for _ in range(int(rng.integers(1, 3))):
        spot = rng.random() < 0.6
        lamps.append(
            {
                "offset_dw": [
                    float(rng.uniform(-1.2, 1.2)),
                    float(rng.uniform(-1.0, 1.0)),
                    float(rng.uniform(-3.0, -1.5)),
                ],
                "diffuse": [float(v) for v in np.clip(rng.uniform(0.3, 0.8) * tint, 0, 1)],
                "cutoff_deg": float(rng.uniform(35, 80)) if spot else None,
                "castshadow": bool(spot and rng.random() < 0.3),
            }
        )
    return {
        "name": "random",
        "ambient": [float(v) for v in np.clip(rng.uniform(0.1, 0.4) * tint, 0, 1)],
        "lamps": lamps,
    }


def _draw_people(rng: np.random.Generator) -> dict[str, Any] | None:
    if rng.random() < 0.35:
        return None
    held = sorted(int(v) for v in rng.choice(8, size=int(rng.integers(0, 5)), replace=False))
    return {
        "skin": _jitter(rng, str(rng.choice(SKIN_PALETTE)), 0.03),
        "sleeve": _hex(rng.uniform(0, 1, 3)),
        "held_rods": held,
        "reach": bool(rng.random() < 0.3),
        "reach_from": str(rng.choice(["near", "far"])),
    }


def _draw_effects(rng: np.random.Generator) -> dict[str, Any]:
    wb = rng.uniform(0.85, 1.15, 3)
    wb[1] = 1.0
    return {
        "exposure_s": float(rng.choice([0.0, 1 / 1000, 1 / 500, 1 / 250, 1 / 120])),
        "vignetting": float(rng.uniform(0.0, 0.4)),
        "white_balance_rgb": [float(v) for v in wb],
        "jpeg_quality": int(rng.integers(50, 96)) if rng.random() < 0.6 else None,
        "noise_sigma": float(rng.uniform(1.0, 5.0)),
    }


def _draw_lens(rng: np.random.Generator, size: tuple[int, int]) -> tuple[dict[str, Any], float]:
    """A lens and its focal length (px) for an image of ``size``."""
    W, H = size
    half_long, half_diag = max(W, H) / 2, math.hypot(W, H) / 2
    model = str(rng.choice(["division", "brown", "fisheye"], p=[0.4, 0.4, 0.2]))
    if model == "fisheye":
        fov = float(rng.uniform(120.0, 150.0))
        f = half_long / math.radians(fov / 2)
        return {"model": "fisheye", "fov_deg": fov, "max_theta_deg": float(min(fov / 2 + 8.0, 72.0))}, f
    fov = float(rng.uniform(60.0, 120.0))
    f = half_long / math.tan(math.radians(fov / 2))
    if model == "division":
        kappa = float(rng.uniform(-0.25, 0.02))  # λ r² at the image corner
        return {"model": "division", "fov_deg": fov, "lambda": kappa / half_diag**2}, f
    r_c = half_diag / f  # normalised radius of the corner
    for _ in range(50):
        dist = float(rng.uniform(-0.3, 0.08))  # relative radial distortion at the corner
        share = float(rng.uniform(0.6, 1.0))
        k1 = dist * share / r_c**2
        k2 = dist * (1 - share) / r_c**4
        k3 = float(rng.uniform(-0.2, 0.2)) * abs(dist) / r_c**6
        p = [float(v) for v in rng.uniform(-0.002, 0.002, 2)]
        from foosworld.sim.lens import Lens, monotonic_over

        if monotonic_over(Lens("brown", k=(k1, k2, k3), p=(p[0], p[1])), 1.4 * r_c):
            return {"model": "brown", "fov_deg": fov, "k": [k1, k2, k3], "p": p}, f
    return {"model": "division", "fov_deg": fov, "lambda": 0.0}, f


def lens_of(spec: dict[str, Any]):  # type: ignore[no-untyped-def]
    from foosworld.sim.lens import Lens

    if spec["model"] == "division":
        return Lens("division", lam=float(spec["lambda"]))
    if spec["model"] == "brown":
        k, p = spec["k"], spec["p"]
        return Lens("brown", k=(float(k[0]), float(k[1]), float(k[2])), p=(float(p[0]), float(p[1])))
    return Lens("fisheye", max_theta_deg=float(spec["max_theta_deg"]))


def _draw_camera(rng: np.random.Generator, profile: Any, small: bool = False) -> dict[str, Any] | None:
    from foosworld.sim.lens import make_camera
    from foosworld.sim.poses import camera_seeing_table

    size = RESOLUTIONS[int(rng.integers(len(RESOLUTIONS)))]
    if small:  # the cheapest cameras only (tests)
        size = RESOLUTIONS[0]
    portrait = bool(rng.random() < 0.5)
    if portrait:
        size = (size[1], size[0])
    lens_spec, f = _draw_lens(rng, size)
    W, H = size
    pp = (W / 2 + float(rng.uniform(-0.04, 0.04)) * W, H / 2 + float(rng.uniform(-0.04, 0.04)) * H)
    intr = make_camera(f, pp, lens_of(lens_spec), size)
    tilt = float(rng.uniform(0.0, 45.0))
    azimuth = float(rng.uniform(0.0, 360.0))
    roll = float(rng.uniform(0.0, 360.0))
    offset = [float(v) for v in rng.uniform(-0.06, 0.06, 2)]
    margin = float(rng.uniform(0.01, 0.08))
    factor = float(rng.uniform(1.0, 1.2))
    cam = camera_seeing_table(profile, intr, tilt, azimuth, roll, offset, margin, factor)
    if cam is None:
        return None
    from foosworld.sim.render import canvas_window_px

    try:
        win = canvas_window_px(cam)
    except ValueError:
        return None
    if win[2] * win[3] > CANVAS_BUDGET_PX:
        return None
    return {
        "image_size_px": [W, H],
        "orientation": "portrait" if portrait else "landscape",
        "focal_px": float(f),
        "principal_point_px": [float(pp[0]), float(pp[1])],
        "lens": lens_spec,
        "tilt_deg": tilt,
        "azimuth_deg": azimuth,
        "roll_deg": roll,
        "target_offset_dw": offset,
        "margin": margin,
        "distance_factor": factor,
        "rvec": [float(v) for v in cam.rvec],
        "tvec": [float(v) for v in cam.tvec],
    }


def draw_world(seed: int, index: int, small: bool = False) -> dict[str, Any]:
    """World ``index`` of the grid of ``seed``: plain data (JSON), the same for the same arguments.

    ``small`` draws every camera at 1280x720 (everything else as usual): a cheaper grid for tests.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    for _attempt in range(100):
        table = _draw_table(rng, index)
        try:
            profile = _quiet_profile(table)
        except ValueError:
            continue
        camera = _draw_camera(rng, profile, small)
        if camera is None:
            continue
        return {
            "table": table,
            "camera": camera,
            "light": _draw_light(rng),
            "people": _draw_people(rng),
            "effects": _draw_effects(rng),
            "sim_seed": int(rng.integers(2**31)),
        }
    raise RuntimeError(f"no drawable world for seed {seed}, index {index} in 100 attempts")


def _quiet_profile(table: dict[str, Any]):  # type: ignore[no-untyped-def]
    """The profile of a drawn table; its eq. 12 warnings are the point of the draw, not news."""
    import warnings

    from foosworld.sim.profiles import profile_from_dict
    from foosworld.topology import Eq12Warning

    data = {k: v for k, v in table.items() if k != "names"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Eq12Warning)
        return profile_from_dict(data, f"table {table['name']}")


def build_world(world: dict[str, Any]):  # type: ignore[no-untyped-def]
    """(profile, camera, SimTable keyword arguments) of a drawn world."""
    from foosworld.sim.effects import CameraEffects
    from foosworld.sim.lens import make_camera
    from foosworld.sim.scene import Lamp, LightSpec, People

    profile = _quiet_profile(world["table"])
    c = world["camera"]
    intr = make_camera(
        c["focal_px"], tuple(c["principal_point_px"]), lens_of(c["lens"]), tuple(c["image_size_px"])
    )
    cam = intr.with_pose(np.array(c["rvec"]), np.array(c["tvec"]))
    li = world["light"]
    light: Any = li["name"]
    if li["name"] == "random":
        light = LightSpec(
            tuple(li["ambient"]),
            tuple(
                Lamp(tuple(lp["offset_dw"]), tuple(lp["diffuse"]), lp["cutoff_deg"], 3.0, lp["castshadow"])
                for lp in li["lamps"]
            ),
            "random",
        )
    pe = world["people"]
    people = None
    if pe is not None:
        people = People(pe["skin"], pe["sleeve"], tuple(pe["held_rods"]), pe["reach"], pe["reach_from"])
    fx = world["effects"]
    effects = CameraEffects(
        fx["exposure_s"], fx["vignetting"], tuple(fx["white_balance_rgb"]), fx["jpeg_quality"]
    )
    kwargs = {
        "light": light,
        "seed": world["sim_seed"],
        "noise_sigma": fx["noise_sigma"],
        "effects": effects,
        "people": people,
    }
    return profile, cam, kwargs


# -- judging one draw --------------------------------------------------------------------
def straight_edges_dw(profile: Any) -> list[np.ndarray]:
    """3-D points (n, 3) along straight table edges: the field's sides, the wall tops, the rods."""
    from foosworld.sim.scene import WALL_TOP_Z_DW

    r = profile.ratios
    fx0, fx1 = -r.d_r / 2, r.d_l + r.d_r / 2
    fy0, fy1 = -profile.foot_width_dw / 2, 1 + profile.foot_width_dw / 2
    t = np.linspace(0.0, 1.0, 60)[:, None]
    out = []
    for z in (r.d_h, WALL_TOP_Z_DW):
        for a, b in (
            ((fx0, fy0), (fx1, fy0)),
            ((fx0, fy1), (fx1, fy1)),
            ((fx0, fy0), (fx0, fy1)),
            ((fx1, fy0), (fx1, fy1)),
        ):
            p0, p1 = np.array([*a, z]), np.array([*b, z])
            out.append(p0 + t * (p1 - p0))
    for i in range(profile.layout.n_rods):
        p0, p1 = np.array([i * r.d_r, fy0, 0.0]), np.array([i * r.d_r, fy1, 0.0])
        out.append(p0 + t * (p1 - p0))
    return out


def edges_rms_px(true_cam: Any, est_cam: Any, profile: Any, min_len_px: float = 100.0) -> float | None:
    """Worst RMS distance (px) from its fitted line of a straight table edge, imaged by the true
    lens and undistorted by the estimated one; edges imaged shorter than ``min_len_px`` are skipped."""
    W, H = true_cam.image_size_px
    worst = None
    for pts in straight_edges_dw(profile):
        in_front = true_cam.to_cam(pts)[:, 2] > 0
        uv = true_cam.project(pts[in_front])
        ok = np.all(np.isfinite(uv), axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0)
        ok &= uv[:, 1] <= H - 1
        uv = uv[ok]
        if len(uv) < 10 or np.linalg.norm(uv[-1] - uv[0]) < min_len_px:
            continue
        und = est_cam.undistort(uv)
        if not np.all(np.isfinite(und)):
            return float("inf")
        c = und - und.mean(axis=0)
        normal = np.linalg.svd(c, full_matrices=False)[2][-1]
        rms = float(np.sqrt(np.mean((c @ normal) ** 2)))
        worst = rms if worst is None else max(worst, rms)
    return worst


def judge(error: dict[str, Any], estimate: dict[str, Any], lens_model: str) -> tuple[str, bool, list[str]]:
    """(status, confident_wrong, what is out of bounds) of a calibrated draw."""
    out = []
    for key, bound in BOUNDS.items():
        v = error.get(key)
        if key == "focal_rel" and v is None:
            continue
        if v is None or not math.isfinite(v) or abs(v) > bound:
            out.append(key)
    confident = False
    if estimate["focal_observable"]:
        f_rel = error["focal_rel"]
        std = estimate.get("focal_std_px")
        if abs(f_rel) > CONFIDENT_FOCAL_REL:
            confident = True
        if std is not None and std > 0 and abs(f_rel) * error["focal_true_px"] > CONFIDENT_SIGMAS * std:
            confident = True
    lam_std = estimate.get("lambda_std")
    if lens_model == "division" and lam_std is not None and lam_std > 0:
        if abs(error["lambda_abs"]) > CONFIDENT_SIGMAS * lam_std:
            confident = True
    if out:
        return "out_of_bounds", confident, out
    return ("ok" if estimate["focal_observable"] else "flagged"), confident, out


def run_draw(world: dict[str, Any]) -> dict[str, Any]:
    """Calibrate and align on one world; the errors against its truth (exceptions propagate)."""
    from foosworld.calibration.pipeline import CalibrationSettings, calibrate
    from foosworld.experiments.play_sim import Session, static_ball_alignment
    from foosworld.experiments.sim_calibration import compare
    from foosworld.jsonio import json_safe
    from foosworld.runtime.session import start_play
    from foosworld.sim.table import SimTable

    profile, cam, kwargs = build_world(world)
    sim = SimTable(profile, cam, **kwargs)
    _CURRENT_SIM[:] = [sim]
    try:
        t0 = time.process_time()
        result = calibrate(sim.frames, sim.rods, sim.clock, CalibrationSettings(layout=profile.layout))
        cal_cpu = time.process_time() - t0
        est = result.estimate_dict()
        err = compare(result, profile, cam)
        err["focal_true_px"] = float(cam.focal_px)
        err["lambda_abs"] = float(result.world.camera.lam - cam.lam)
        err["edges_rms_px"] = edges_rms_px(cam, result.world.camera, profile)
        if not result.focal_observable:
            err["focal_rel_unreported"] = err["focal_rel"]
            err["focal_rel"] = None
        sim.place_ball((3.5 * profile.ratios.d_r, 0.5))
        sim.step(0.05)
        loop, _ = start_play(sim.frames, sim.rods, sim.clock, result)
        align = static_ball_alignment(session=Session(sim, result, loop))
        err["alignment_cm"] = float(align["max_cm"])
        err["alignment_mean_cm"] = float(align["mean_cm"])
        # why a rod missed: the ball not seen, or seen elsewhere (its estimate against truth)
        found = [p for p in align["positions"] if p["ball_xy_est_dw"] is not None]
        err["ball_not_found"] = len(align["positions"]) - len(found)
        err["ball_error_dw_max"] = (
            max(float(np.hypot(*np.subtract(p["ball_xy_est_dw"], p["ball_xy_true_dw"]))) for p in found)
            if found
            else None
        )
    finally:
        render_cpu = sim.render_cpu_s
        sim.close()
    status, confident, out = judge(err, est, world["camera"]["lens"]["model"])
    return json_safe(
        {
            "status": status,
            "confident_wrong": confident,
            "out_of_bounds": out,
            "error": err,
            "estimate": {
                k: est[k]
                for k in (
                    "focal_px",
                    "focal_observable",
                    "focal_reason",
                    "focal_std_px",
                    "lambda",
                    "lambda_std",
                )
            },
            "notes": list(result.notes),
            "calibration_compute_s": float(result.compute_s),
            "calibration_cpu_s": float(cal_cpu),
            "render_cpu_s": float(render_cpu),
        }
    )


# -- the grid: one process per draw, with a CPU-time limit -----------------------------
class CpuLimitExceeded(BaseException):
    """The draw used up its CPU time (raised from a signal, so the traceback shows where it was).

    ``rendering_included``: the backstop with rendering counted (SIGXCPU) stopped it, not the
    watchdog of its own CPU (SIGUSR1).
    """

    def __init__(self, rendering_included: bool) -> None:
        super().__init__("rendering included" if rendering_included else "rendering aside")
        self.rendering_included = rendering_included


_CURRENT_SIM: list[Any] = []  # the draw's SimTable, for the CPU watchdog
_MAIN_CLOCK: list[int] = []  # the CPU clock of the draw's main thread, where all its computing runs


def _own_cpu_s() -> float:
    """CPU seconds the draw's main thread used, less its share of the simulator's rendering (a
    camera's frames are free).

    The main thread's clock, not the process's: the OpenGL rasteriser renders in worker threads
    of its own, whose CPU also falls outside the render calls (they finish or wait after a call
    returns) and grows when the machine is loaded, so the process's clock less the render calls
    charged the renderer's CPU to the calibration (a draw of 12 s of its own CPU stopped at 60 s
    beside the test suite). The libraries that compute in threads of their own (BLAS, OpenCV) are
    kept to the main thread in the draw's process (:func:`_single_threaded`), so nothing of the
    draw's computing is left out.
    """
    if not _MAIN_CLOCK:
        _MAIN_CLOCK.append(time.pthread_getcpuclockid(threading.main_thread().ident or 0))
    render = float(_CURRENT_SIM[0].render_thread_cpu_s) if _CURRENT_SIM else 0.0
    return time.clock_gettime(_MAIN_CLOCK[0]) - render


def _single_threaded() -> None:
    """Keep NumPy's BLAS and OpenCV computing in the calling thread, for :func:`_own_cpu_s`."""
    import cv2
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    cv2.setNumThreads(1)


def _on_limit(signum: int, frame: Any) -> None:
    import signal

    raise CpuLimitExceeded(rendering_included=signum == signal.SIGXCPU)


def _backstop_s(cpu_limit_s: float) -> int:
    """The CPU limit with rendering included (the soft RLIMIT_CPU)."""
    return int(math.ceil(RENDER_ALLOWANCE * cpu_limit_s)) + 30


def _limit_of(exc: CpuLimitExceeded, cpu_limit_s: float) -> float:
    """Which limit stopped the draw: its own CPU, or the backstop with rendering included."""
    return float(_backstop_s(cpu_limit_s)) if exc.rendering_included else cpu_limit_s


def _where_interrupted(exc: BaseException) -> str:
    """The innermost foosworld frame the CPU limit interrupted, as ``module.py:line in function``.

    The signal handler's own frame is the last of the traceback; the code that ran out of
    time is below it (a library frame such as NumPy's is passed over for the caller in foosworld).
    """
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.name != "_on_limit"]
    ours = [f for f in frames if f"{os.sep}foosworld{os.sep}" in f.filename] or frames
    if not ours:
        return "(no frame recorded)"
    f = ours[-1]
    return f"{Path(f.filename).parent.name}/{Path(f.filename).name}:{f.lineno} in {f.name}"


def _watch_cpu(limit_s: float) -> None:
    import signal

    def watch() -> None:
        while _own_cpu_s() <= limit_s:
            time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGUSR1)

    threading.Thread(target=watch, daemon=True).start()


def _child(world: dict[str, Any], conn: Any, cpu_limit_s: float) -> None:
    import resource
    import signal

    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    signal.signal(signal.SIGUSR1, _on_limit)
    signal.signal(signal.SIGXCPU, _on_limit)
    _single_threaded()
    _watch_cpu(cpu_limit_s)
    # backstop with the rendering included, and a hard limit that kills a draw stuck in C
    total = _backstop_s(cpu_limit_s)
    resource.setrlimit(resource.RLIMIT_CPU, (total, total + 10))
    from foosworld.errors import CalibrationError
    from foosworld.topology import TableLayoutError

    try:
        out = run_draw(world)
    except CpuLimitExceeded as exc:
        out = {
            "status": "crash",
            "message": f"the draw used more than {_limit_of(exc, cpu_limit_s):.0f} s of CPU time ({exc}); "
            "it was at: " + _where_interrupted(exc),
            "traceback": traceback.format_exc(),
        }
    except (CalibrationError, TableLayoutError) as exc:  # the method's own "cannot, because": a message
        out = {"status": "failed", "message": str(exc), "exception": type(exc).__name__}
    except BaseException as exc:  # noqa: BLE001 - a crash is a result here, reported with its traceback
        out = {
            "status": "crash",
            "message": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }
    usage = resource.getrusage(resource.RUSAGE_SELF)
    out["cpu_s"] = float(usage.ru_utime + usage.ru_stime)
    conn.send(out)
    conn.close()


@dataclass
class _Running:
    index: int
    proc: Any
    conn: Any
    t0: float


def run_grid(
    n: int,
    seed: int,
    jobs: int = 1,
    *,
    cpu_limit_s: float = CPU_LIMIT_S,
    wall_limit_s: float = WALL_LIMIT_S,
    small: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Draw and run ``n`` worlds with ``jobs`` processes; the JSON-ready result (summary, draws)."""
    if n < 1 or jobs < 1:
        raise ValueError(f"--n and --jobs must be at least 1 (got {n}, {jobs})")
    worlds = [draw_world(seed, i, small) for i in range(n)]
    ctx = mp.get_context("spawn")
    results: dict[int, dict[str, Any]] = {}
    pending = list(range(n))
    running: list[_Running] = []
    t_start = time.perf_counter()
    while pending or running:
        while pending and len(running) < jobs:
            i = pending.pop(0)
            parent, child = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(worlds[i], child, cpu_limit_s), daemon=True)
            proc.start()
            child.close()
            running.append(_Running(i, proc, parent, time.perf_counter()))
        time.sleep(0.2)
        for r in list(running):
            out = None
            if r.conn.poll():
                try:
                    out = r.conn.recv()
                except EOFError:
                    out = None
            elapsed = time.perf_counter() - r.t0
            if out is None and r.proc.is_alive() and elapsed < wall_limit_s:
                continue
            if out is None:
                if r.proc.is_alive():
                    r.proc.kill()
                    msg = (
                        f"the draw ran {elapsed:.0f} s of wall time without ending "
                        f"(limit {wall_limit_s:.0f} s)"
                    )
                else:
                    code = r.proc.exitcode
                    if (
                        code is not None and code < 0 and -code in (24, 9)
                    ):  # SIGXCPU, SIGKILL after the soft limit
                        msg = f"the draw used more than {cpu_limit_s:.0f} s of CPU time (killed by the limit)"
                    else:
                        msg = f"the draw's process died (exit code {code})"
                out = {"status": "crash", "message": msg, "traceback": None}
            r.proc.join(timeout=5)
            r.conn.close()
            running.remove(r)
            out["wall_s"] = float(elapsed)
            results[r.index] = out
            if log:
                log(
                    f"draw {r.index}: {out['status']}"
                    + (f" ({out['message'][:120]})" if "message" in out else "")
                )
    draws = []
    for i in range(n):
        res = results[i]
        keys = ("wall_s", "cpu_s", "calibration_compute_s", "calibration_cpu_s", "render_cpu_s")
        timing = {k: res.pop(k) for k in keys if k in res}
        draws.append({"index": i, "world": worlds[i], **res, "error": res.get("error"), "timing_s": timing})
    summary = {"n": n, **{s: sum(1 for d in draws if d["status"] == s) for s in STATUSES}}
    summary["confident_wrong"] = sum(1 for d in draws if d.get("confident_wrong"))
    return {
        "summary": summary,
        "config": {
            "n": n,
            "seed": seed,
            "jobs": jobs,
            "cpu_limit_s": cpu_limit_s,
            "small": small,
            "bounds": BOUNDS,
        },
        "elapsed_s": time.perf_counter() - t_start,
        "draws": draws,
    }


# -- the report --------------------------------------------------------------------------
def _camera_class(cam: dict[str, Any]) -> str:
    t = cam["tilt_deg"]
    return "0-15°" if t < 15 else ("15-30°" if t < 30 else "30-45°")


def failure_messages(result: dict[str, Any]) -> list[tuple[str, int]]:
    """Most common failure/crash messages (the first line, numbers dropped), most common first."""
    import re
    from collections import Counter

    c: Counter[str] = Counter()
    for d in result["draws"]:
        if d["status"] in ("failed", "crash"):
            first = str(d.get("message", "")).splitlines()[0] if d.get("message") else "?"
            c[re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "N", first)[:160]] += 1
        elif d["status"] == "out_of_bounds":
            c["out of bounds: " + ", ".join(d.get("out_of_bounds", []))] += 1
    return c.most_common()


def write_report(result: dict[str, Any], out_dir: Path, command: str = "") -> dict[str, Path]:
    """DIR/report.md, DIR/results.json and the figures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"report": out_dir / "report.md", "results": out_dir / "results.json"}
    paths["results"].write_text(json.dumps(result, indent=1))
    draws = result["draws"]
    s = result["summary"]
    # error histograms
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.2))
    for ax, (key, bound) in zip(axes, BOUNDS.items(), strict=True):
        vals = [abs(d["error"][key]) for d in draws if d.get("error") and d["error"].get(key) is not None]
        vals = [v for v in vals if math.isfinite(v)]
        if vals:
            ax.hist(np.minimum(vals, 5 * bound), bins=20, color="#4c72b0")
        ax.axvline(bound, color="#c44e52", ls="--", label="bound")
        ax.set_title(f"|{key}| (n={len(vals)})", fontsize=9)
        ax.set_xlim(0, 5 * bound)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    paths["errors"] = out_dir / "errors.png"
    fig.savefig(paths["errors"], dpi=90)
    plt.close(fig)
    # status by camera tilt, by lens, by controlled colour
    colours = {
        "ok": "#55a868",
        "flagged": "#8172b2",
        "out_of_bounds": "#dd8452",
        "failed": "#c44e52",
        "crash": "#222222",
    }
    groupings: dict[str, Callable[[dict[str, Any]], str]] = {
        "tilt": lambda d: _camera_class(d["world"]["camera"]),
        "lens": lambda d: str(d["world"]["camera"]["lens"]["model"]),
        "team colour": lambda d: str(d["world"]["table"]["names"]["controlled"]),
    }
    fig, axes = plt.subplots(1, 3, figsize=(16, 3.6))
    for ax, (name, group_of) in zip(axes, groupings.items(), strict=True):
        groups = sorted({group_of(d) for d in draws})
        bottom = np.zeros(len(groups))
        for st in STATUSES:
            cnt = np.array(
                [sum(1 for d in draws if group_of(d) == g and d["status"] == st) for g in groups],
                dtype=np.float64,
            )
            ax.bar(groups, cnt, bottom=bottom, color=colours[st], label=st)
            bottom += cnt
        ax.set_title(f"status by {name}", fontsize=10)
        ax.tick_params(axis="x", labelrotation=45, labelsize=8)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    paths["status"] = out_dir / "status.png"
    fig.savefig(paths["status"], dpi=90)
    plt.close(fig)

    def fmt(v: Any, spec: str) -> str:
        return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)

    lines = [
        "# Calibration on randomized simulated worlds",
        "",
        f"`{command}`" if command else "",
        "",
        f"{s['n']} draws: **{s['ok']} ok, {s['flagged']} flagged, {s['out_of_bounds']} out of bounds, "
        f"{s['failed']} failed, {s['crash']} crashed; {s['confident_wrong']} confidently wrong** "
        f"({result['elapsed_s']:.0f} s with {result['config']['jobs']} job(s)).",
        "",
        "Bounds: f within 2 % where reported observable, every ratio within 0.004 d_w, d_l within 1 %, "
        "still-ball alignment within 0.5 cm at each of six positions, straight table edges straight to "
        "0.5 px RMS after undistortion with the estimated λ. A draw is limited to "
        f"{result['config']['cpu_limit_s']:.0f} s of CPU time, the simulator's rendering aside "
        "(the timing columns show both).",
        "",
        "## Most common outcomes other than ok/flagged",
        "",
    ]
    for msg, k in failure_messages(result):
        lines.append(f"- {k}× {msg}")
    lines += [
        "",
        "![errors](errors.png)",
        "",
        "![status](status.png)",
        "",
        "## Draws",
        "",
        "| # | status | lens | tilt ° | roll ° | px | teams | ball/field | light | f err | λ err "
        "| ratio | d_l | align cm | edges px | cpu s (render) | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for d in draws:
        w, e = d["world"], d.get("error") or {}
        cam, tb = w["camera"], w["table"]
        note = (
            d.get("message", "")
            if d["status"] in ("failed", "crash")
            else ", ".join(d.get("out_of_bounds", []))
        )
        note = str(note).splitlines()[0][:90].replace("|", "/") if note else ""
        if d.get("confident_wrong"):
            note = "CONFIDENT WRONG " + note
        lines.append(
            f"| {d['index']} | {d['status']} | {cam['lens']['model']} {cam['lens']['fov_deg']:.0f}° | "
            f"{cam['tilt_deg']:.0f} | {cam['roll_deg']:.0f} | "
            f"{cam['image_size_px'][0]}x{cam['image_size_px'][1]} | "
            f"{tb['names']['controlled']}/{tb['names']['opponent']} | "
            f"{tb['names']['ball']}/{tb['names']['field']} | {w['light']['name']} | "
            f"{fmt(e.get('focal_rel'), '+.1%')} | {fmt(e.get('lambda_rel'), '+.0%')} | "
            f"{fmt(e.get('ratios_max_abs'), '.4f')} | {fmt(e.get('d_l_rel'), '+.1%')} | "
            f"{fmt(e.get('alignment_cm'), '.2f')} | {fmt(e.get('edges_rms_px'), '.2f')} | "
            f"{fmt(d['timing_s'].get('cpu_s'), '.0f')} "
            f"({fmt(d['timing_s'].get('render_cpu_s'), '.0f')}) | {note} |"
        )
    paths["report"].write_text("\n".join(lines) + "\n")
    return paths
