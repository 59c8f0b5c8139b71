"""One stable segment's model from the rods-first reading, through calibration's solver (issue #12).

The rods-first pass (:mod:`.scene`) reads both teams' men along the rod lines in every
frame of a segment. As in :mod:`.walls`, where each rod was seen at its two extremes
stands in for the L and R images of encoder calibration (invariant 5), checked by the
wall-line invariant; the shared solver (:func:`foosworld.calibration.solve.solve`) turns
them into ratios (eq. 10–14), f and d_l (eq. 7–9, 15–16) and the pose (SQPnP).

What the segment cannot support is not printed: a rod that never reached a wall leaves
its stroke and spacing not estimated, and d_l, f and the pose (which need the L/R
rectangle of the rods' first and last men at their walls) are not estimated unless every
multi-man rod reached both walls. Uncertainties are the spread of the solver's answers
over sightings perturbed by the pixel noise the segment itself shows (Monte Carlo).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from foosworld.calibration.distortion import DistortionEstimate
from foosworld.calibration.sightings import SightingsFit, fit_sightings
from foosworld.calibration.solve import FoosmanWidth, Observations, Sightings, Solution, SolveSettings, solve
from foosworld.camera import distort_px, undistort_px
from foosworld.errors import CalibrationError
from foosworld.offline.scene import TRACK_STATIONS_PER_PX, Scene, SegmentScene
from foosworld.offline.walls import RodExtremes, WallCheck, check_walls, rod_extremes, usable_sightings
from foosworld.topology import (
    DEFAULT_LAYOUT,
    ROLE_KEYS,
    Layout,
    TableLayoutError,
    TopologyRatios,
    controlled_slices,
)
from foosworld.vision.colour import hex_to_bgr
from foosworld.world import WorldModel

MONTE_CARLO_DRAWS = 24
"""Perturbed cross-ratio fits for the ratios' std (good to about 15 %)."""

POSE_DRAWS = 6
"""Perturbed re-solves for the pose's std (each runs eq. 7–9's own Monte Carlo: ~1 s)."""

CONFIRM_SPACINGS = 0.1
"""A rod's extreme stands for its wall only if another sighting lies within this share of
its men's spacing (a rod at its wall stays there for a moment; a misread frame does not)."""

MIN_NOISE_PX = 0.5
"""Least pixel noise assumed for a man's position read along a rod line."""


@dataclass(frozen=True)
class SegmentModel:
    """A segment's ratios, d_l and pose with their std, or why not (``not_estimated``: key → reason).

    ``ratios``/``ratios_std``: only the estimated keys (d_w units); ``rvec``/``tvec``:
    table → camera (d_w), with their std; ``world``: the model when d_l and the pose are
    estimated (else None: no ball positions in table coordinates); ``walls``: per
    multi-man rod its offsets from the wall lines (its own foosman spacings) and whether
    it reached each wall; ``noise_px``: pixel noise used for the uncertainties.
    """

    index: int
    ratios: dict[str, float] | None = None
    ratios_std: dict[str, float] | None = None
    d_l: float | None = None
    d_l_std: float | None = None
    focal_px: float | None = None
    focal_std_px: float | None = None
    rvec: list[float] | None = None
    rvec_std: list[float] | None = None
    tvec: list[float] | None = None
    tvec_std: list[float] | None = None
    reprojection_rms_px: float | None = None
    noise_px: float | None = None
    walls: dict[str, dict[str, object]] = field(default_factory=dict)
    not_estimated: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    world: WorldModel | None = None
    y_flipped: bool = False

    def to_json(self) -> dict[str, object]:
        return {
            "ratios": self.ratios,
            "ratios_std": self.ratios_std,
            "d_l": self.d_l,
            "d_l_std": self.d_l_std,
            "focal_px": self.focal_px,
            "focal_std_px": self.focal_std_px,
            "rvec": self.rvec,
            "rvec_std": self.rvec_std,
            "tvec": self.tvec,
            "tvec_std": self.tvec_std,
            "reprojection_rms_px": self.reprojection_rms_px,
            "noise_px": self.noise_px,
            "walls": self.walls,
            "not_estimated": self.not_estimated,
            "model_notes": list(self.notes),
        }


def _all_missing(index: int, why: str, notes: tuple[str, ...] = ()) -> SegmentModel:
    return SegmentModel(
        index, not_estimated={k: why for k in ("ratios", "d_l", "pose", "focal_px")}, notes=notes
    )


def _in_y_order(men: np.ndarray, layout: Layout, flip: bool) -> np.ndarray:
    """(F, 11, 2) with each rod's men reversed when ``flip`` (the scene reads them along the rod line)."""
    if not flip:
        return men
    out = men.copy()
    for sl in controlled_slices(layout).values():
        out[:, sl] = men[:, sl][:, ::-1]
    return out


def _confirmed(und: np.ndarray, usable: np.ndarray, y_dir: np.ndarray, layout: Layout) -> np.ndarray:
    """``usable`` (F, 11) without a rod's lone extremes: a reading of a rod further out than
    every other by more than :data:`CONFIRM_SPACINGS` of its men's spacing (a blurred or
    misread frame) does not stand for its wall until another frame confirms it."""
    out = usable.copy()
    spacings = []
    for rod in layout.controlled:
        p = und[:, controlled_slices(layout)[rod.role]]
        if rod.n_men >= 2:
            spacings.append(float(np.nanmedian(np.linalg.norm(np.diff(p, axis=1), axis=-1))))
    spacing = float(np.nanmedian(spacings)) if spacings else np.nan
    if not np.isfinite(spacing):
        return out
    for rod in layout.controlled:
        sl = controlled_slices(layout)[rod.role]
        rows = np.flatnonzero(np.all(out[:, sl], axis=1))
        if len(rows) < 4:
            continue
        t = (und[rows][:, sl] @ y_dir).mean(axis=1)
        order = np.argsort(t)
        for ends in (order, order[::-1]):
            for k in range(max(1, len(rows) // 10)):  # at most a tenth of the sightings
                a, b = ends[k], ends[k + 1]
                if abs(t[a] - t[b]) <= CONFIRM_SPACINGS * spacing:
                    break
                out[rows[a], sl] = False
    return out


def _noise_px(und: np.ndarray, layout: Layout, step_px: float) -> float:
    """Pixel noise of a man's position: across the rod, his scatter about his rod's mean line
    in each frame; along it, the reading's station step (uniform: step/√12)."""
    across = []
    for rod in layout.controlled:
        if rod.n_men < 2:
            continue
        p = und[:, controlled_slices(layout)[rod.role]]
        ok = np.all(np.isfinite(p), axis=(1, 2))
        if ok.sum() < 3:
            continue
        p = p[ok]
        d = p[:, -1] - p[:, 0]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        nrm = np.stack([-d[:, 1], d[:, 0]], axis=1)
        off = np.einsum("fnk,fk->fn", p - p.mean(axis=1, keepdims=True), nrm)
        across.append(off.ravel())
    a = 1.4826 * float(np.median(np.abs(np.concatenate(across)))) if across else 0.0
    return max(MIN_NOISE_PX, float(np.hypot(a, step_px / np.sqrt(12.0))))


def segment_model(
    scene: Scene,
    seg: SegmentScene,
    layout: Layout = DEFAULT_LAYOUT,
    wall_tolerance: float = 0.12,
    focal_px: float | None = None,
    seed: int = 0,
) -> SegmentModel:
    """Ratios, d_l and pose of one segment from its men at their walls (METHOD §6; eq. 10–16).

    The controlled team is the one whose keeper is on the first rod line (the scene's
    first team); both teams' rods check the wall lines.
    """
    if not seg.in_view or seg.teams is None:
        return _all_missing(
            seg.index, f"the whole field is not in the picture in this segment ({seg.reason})"
        )
    rows = [f for f in scene.frames[seg.start : seg.stop] if f.men_px is not None]
    if len(rows) < 2:
        return _all_missing(seg.index, "fewer than two frames with both teams read in this segment")
    W, H = scene.image_size_px
    pp = np.array([W / 2.0, H / 2.0])  # METHOD §4
    lam = seg.lam
    sl = controlled_slices(layout)
    men = [np.stack([f.men_px[t] for f in rows]) for t in range(2)]  # type: ignore[index]
    und = [undistort_px(m.reshape(-1, 2), lam, pp).reshape(m.shape) for m in men]
    # +Y is +X turned a quarter turn clockwise on screen (an unmirrored camera, as in
    # vision/foosmen): the table frame is right-handed with Z towards the field
    x_dir = np.nanmean(und[0][:, sl["attack"]], axis=(0, 1)) - np.nanmean(
        und[0][:, sl["keeper"]], axis=(0, 1)
    )
    mid = und[0][:, sl["midfield"]]
    y_dir = np.nanmean(mid[:, -1] - mid[:, 0], axis=0)
    flip = float(x_dir[0] * y_dir[1] - x_dir[1] * y_dir[0]) < 0
    und = [_in_y_order(u, layout, flip) for u in und]
    y_dir = -y_dir if flip else y_dir
    y_dir = y_dir / np.linalg.norm(y_dir)
    ydirs: dict[str, np.ndarray] = {role: y_dir for role in sl}
    ones = np.ones(und[0].shape[:2])
    ext = rod_extremes(
        und[0], _confirmed(und[0], usable_sightings(und[0], ones, layout), y_dir, layout), ydirs, layout
    )
    missing = [r.role for r in layout.controlled if r.role not in ext]
    if missing:
        return _all_missing(
            seg.index, f"the {', '.join(missing)} rod(s) were never read whole in this segment"
        )
    opp = rod_extremes(
        und[1], _confirmed(und[1], usable_sightings(und[1], ones, layout), y_dir, layout), ydirs, layout
    )
    multi = [r for r in layout.controlled if r.n_men >= 2]
    more_L = np.array([opp[r.role].uv_L_px[0] for r in multi if r.role in opp]).reshape(-1, 2)
    more_R = np.array([opp[r.role].uv_R_px[-1] for r in multi if r.role in opp]).reshape(-1, 2)
    walls = check_walls(ext, layout, more_L, more_R)
    not_est, short = _wall_reasons(walls, multi, wall_tolerance)
    wall_json: dict[str, dict[str, object]] = {
        r.role: {
            "offset_L_spacings": _num(walls.offset_L.get(r.role)),
            "offset_R_spacings": _num(walls.offset_R.get(r.role)),
            "reached_L": r.role not in short or "left" not in short[r.role],
            "reached_R": r.role not in short or "right" not in short[r.role],
            "frames_L": [rows[int(i)].index for i in ext[r.role].frames_L],
            "frames_R": [rows[int(i)].index for i in ext[r.role].frames_R],
        }
        for r in multi
    }
    step_px = 1.0 / (TRACK_STATIONS_PER_PX * scene.scale)  # full-resolution px between stations
    noise = _noise_px(und[0], layout, step_px)
    seen_px = _wall_images(ext, layout, lam, pp)
    width = None
    if np.isfinite(seg.man_width_px):
        m = ext["midfield"]
        spacing = float(np.median(np.linalg.norm(np.diff(np.vstack([m.uv_L_px, m.uv_R_px]), axis=0), axis=1)))
        width = FoosmanWidth(float(seg.man_width_px), spacing)
    lens = DistortionEstimate(lam, seg.lam_std or 0.0, seg.lam_std or 0.0, 0, 0, ())

    def run(px: np.ndarray) -> Solution:
        obs = Observations(Sightings.all_seen([0.0, 1.0], px), lens, (W, H), layout, focal_px, width, None)
        return solve(obs, SolveSettings(noise_px=None))

    with np.errstate(divide="ignore", invalid="ignore"):  # a degenerate cross-ratio is rejected downstream
        return _solve_all(
            seg.index, run, seen_px, lam, pp, noise, layout, seed, not_est, short, wall_json, flip
        )


def _solve_all(
    index: int,
    run: Callable[[np.ndarray], Solution],
    seen_px: np.ndarray,
    lam: float,
    pp: np.ndarray,
    noise: float,
    layout: Layout,
    seed: int,
    not_est: dict[str, str],
    short: dict[str, list[str]],
    wall_json: dict[str, dict[str, object]],
    flip: bool,
) -> SegmentModel:
    """The solver on the wall sightings, and the perturbed fits and re-solves for the std."""
    try:
        sol = run(seen_px)
    except (CalibrationError, TableLayoutError, np.linalg.LinAlgError) as exc:
        why = f"the solver found no model from the wall positions ({exc})"
        if short:  # the true cause first
            walls_why = ", ".join(
                f"the {r} rod never reached its {' and '.join(w)} wall" for r, w in short.items()
            )
            why = f"{walls_why} in this segment; and {why}"
        not_est.update(d_l=why, focal_px=why, pose=why, s_k=why, delta_k=why)
        for key in TopologyRatios.KEYS:
            not_est.setdefault(key, why)
        return SegmentModel(
            index, walls=wall_json, not_estimated=not_est, noise_px=round(noise, 3), y_flipped=flip
        )
    rng = np.random.default_rng(seed)
    und_wall = undistort_px(seen_px, lam, pp)
    fits = []  # the cross-ratios (eq. 10–14) the solver uses, over perturbed wall sightings
    none = np.zeros(und_wall.shape[:2], bool)
    for _ in range(MONTE_CARLO_DRAWS):
        try:
            fits.append(
                fit_sightings(
                    np.array([0.0, 1.0]), und_wall + rng.normal(0.0, noise, und_wall.shape), none, layout
                )
            )
        except (CalibrationError, TableLayoutError, np.linalg.LinAlgError, ValueError):
            continue
    draws = []
    if not short and "d_l" not in sol.not_estimated:
        for _ in range(POSE_DRAWS):
            try:
                draws.append(run(seen_px + rng.normal(0.0, noise, seen_px.shape)))
            except (CalibrationError, TableLayoutError, np.linalg.LinAlgError):
                continue
    return replace(_model(index, sol, fits, draws, not_est, short, wall_json, noise), y_flipped=flip)


def _wall_reasons(walls: WallCheck, multi: list, tol: float) -> tuple[dict[str, str], dict[str, list[str]]]:  # type: ignore[type-arg]
    """Per ratio key, why it is not estimated; per rod, the walls it did not reach."""
    not_est: dict[str, str] = {}
    short: dict[str, list[str]] = {}
    for r in multi:
        bad = [
            side
            for side, off in (("left", walls.offset_L.get(r.role)), ("right", walls.offset_R.get(r.role)))
            if off is None or not np.isfinite(off) or off > tol
        ]
        if bad:
            short[r.role] = bad
            key = ROLE_KEYS[r.role]
            why = (
                f"the {r.role} rod never reached its {' and '.join(bad)} wall in this segment (its extreme "
                f"is off the wall line by more than {tol:g} of its spacings, or no line to check)"
            )
            not_est[f"s_{key}"] = not_est[f"delta_{key}"] = why
    return not_est, short


def _wall_images(ext: dict[str, RodExtremes], layout: Layout, lam: float, pp: np.ndarray) -> np.ndarray:
    """(2, 11, 2) the men at α = 0 and α = 1 as the camera saw them (distorted px)."""
    n = layout.n_controlled_men
    uv_L, uv_R = np.zeros((n, 2)), np.zeros((n, 2))
    for role, s in controlled_slices(layout).items():
        uv_L[s], uv_R[s] = ext[role].uv_L_px, ext[role].uv_R_px
    return np.asarray(distort_px(np.stack([uv_L, uv_R]), lam, pp))


def _num(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else round(float(x), 4)


def _std(values: list[np.ndarray]) -> np.ndarray | None:
    return None if len(values) < 3 else np.std(np.stack(values), axis=0, ddof=1)


def _model(
    index: int,
    sol: Solution,
    fits: list[SightingsFit],
    draws: list[Solution],
    not_est: dict[str, str],
    short: dict[str, list[str]],
    wall_json: dict[str, dict[str, object]],
    noise: float,
) -> SegmentModel:
    ratios = sol.world.ratios.as_dict()
    notes = [
        f"uncertainties: {len(fits)} cross-ratio fits and {len(draws)} re-solves with {noise:.2f} px "
        "noise on the wall sightings; f and d_l by eq. 7–9's own Monte Carlo",
        "keeper: its stroke centred by invariant 6 (no wall line checks its stoppers)",
    ]
    broken = []
    for role, key in ROLE_KEYS.items():
        s_i, d_i = ratios[f"s_{key}"], ratios[f"delta_{key}"]
        if role != "keeper" and f"s_{key}" not in not_est and s_i <= d_i:
            # invariant 5: a stroke no longer than the spacing is what a rod read one man off
            # at a wall, or stopped short of it, looks like
            broken.append(role)
            not_est[f"s_{key}"] = not_est[f"delta_{key}"] = (
                f"the {role} rod's stroke ({s_i:.3f}) came out no longer than its spacing ({d_i:.3f}), "
                "which invariant 5 rules out: it was misread at a wall or stopped short of one"
            )
    if short or broken:
        why = ", ".join(
            [f"the {role} rod never reached its {' and '.join(s)} wall" for role, s in short.items()]
            + [f"the {role} rod broke invariant 5 (stroke not longer than spacing)" for role in broken]
        )
        why = f"{why} in this segment (the L/R rectangle of eq. 7–9, 16 needs every rod at both walls)"
        not_est.update(d_l=why, focal_px=why, pose=why)
    else:
        if "d_l" in sol.not_estimated:
            not_est["d_l"] = "d_l depends on a focal length the view does not give (eq. 16)"
            not_est["pose"] = not_est["d_l"]
        if "focal_px" in sol.not_estimated:
            not_est["focal_px"] = "the view has too little perspective for f (eq. 7–9)"
    if "pose" in not_est:  # the keeper's stroke comes from the pose (invariant 6)
        not_est["s_k"] = not_est["delta_k"] = (
            "the keeper's stroke comes from the pose (invariant 6), not estimated"
        )
    keys = [k for k in ratios if k not in ("d_l", "d_r", "d_h") and k not in not_est]
    std: dict[str, float] = {}
    for k in keys:
        if k.endswith("_k"):
            vals = [d.world.ratios.as_dict()[k] for d in draws]
        else:
            role = next(r for r, key in ROLE_KEYS.items() if k.endswith("_" + key))
            vals = [(f.strokes if k.startswith("s_") else f.spacings)[role] for f in fits]
        if len(vals) >= 3:
            std[k] = round(float(np.std(vals, ddof=1)), 5)
    out_ratios = {k: round(float(ratios[k]), 5) for k in keys}
    kw: dict[str, object] = {}
    if "d_l" not in not_est:
        kw.update(d_l=round(float(sol.world.ratios.d_l), 4), d_l_std=_num(sol.focal.d_l_std))
    if "focal_px" not in not_est:
        kw.update(focal_px=float(sol.world.camera.focal_px), focal_std_px=_num(sol.focal.f_std_px))
    world = None
    if "pose" not in not_est:
        cam = sol.world.camera
        rv, tv = _std([d.world.camera.rvec for d in draws]), _std([d.world.camera.tvec for d in draws])
        kw.update(
            rvec=cam.rvec.tolist(),
            tvec=cam.tvec.tolist(),
            rvec_std=None if rv is None else rv.tolist(),
            tvec_std=None if tv is None else tv.tolist(),
            reprojection_rms_px=round(float(sol.pose.rms_px), 3),
        )
        world = sol.world
    return SegmentModel(
        index,
        out_ratios or None,
        std or None,
        noise_px=round(noise, 3),
        walls=wall_json,
        not_estimated=not_est,
        notes=(*notes, *sol.notes),
        world=world,
        **kw,  # type: ignore[arg-type]
    )


# ---------------------------------------------------------------------------------------
# what a person needs to check a segment at a glance (the annotated video)


@dataclass(frozen=True)
class SegmentView:
    """A segment's geometry for drawing: the rods and field outline, and a top view.

    ``rods_px``: (8, K, 2) distorted full-resolution polylines of the rod lines between
    the side walls; ``field_px``: (4, 2) distorted field corners; ``to_top``: (3, 3)
    homography of the rod plane, undistorted full-resolution px → top view (X in rod
    spacings, rod i at X = i; Y in field widths, 0 and 1 at the side walls);
    ``team_bgr``: both teams' colours (the scene's order); ``lam``, ``pp``: the lens.
    """

    rods_px: np.ndarray
    field_px: np.ndarray
    to_top: np.ndarray
    team_bgr: tuple[tuple[int, int, int], tuple[int, int, int]]
    lam: float
    pp: np.ndarray

    def top_xy(self, uv_px: np.ndarray) -> np.ndarray:
        """(N, 2) distorted px → (N, 2) top view (rod spacings, field widths) on the rod plane."""
        und = undistort_px(np.asarray(uv_px, float).reshape(-1, 2), self.lam, self.pp)
        h = np.column_stack([und, np.ones(len(und))]) @ self.to_top.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.asarray(h[:, :2] / h[:, 2:3])


def _turn(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def segment_view(scene: Scene, seg: SegmentScene, end_spacings: float = 0.6) -> SegmentView | None:
    """The drawing geometry of an in-view segment, or None (no rods or field found).

    The field corners (:func:`foosworld.offline.scene.analyse_scene`) lie ``end_spacings``
    rod spacings beyond the keeper rods, on the side walls.
    """
    if not seg.in_view or seg.rods is None or seg.field_px is None or seg.team_hex is None:
        return None
    import cv2

    W, H = scene.image_size_px
    pp = np.array([W / 2.0, H / 2.0])
    c = undistort_px(np.asarray(seg.field_px, float), seg.lam, pp)  # rod0-lo, rod0-hi, rod7-hi, rod7-lo
    n = seg.rods.n_rods
    top = np.array(
        [[-end_spacings, 0.0], [-end_spacings, 1.0], [n - 1 + end_spacings, 1.0], [n - 1 + end_spacings, 0.0]]
    )
    # seen from above, not mirrored: the top view keeps the image's handedness
    if _turn(c[3] - c[0], c[1] - c[0]) * _turn(top[3] - top[0], top[1] - top[0]) < 0:
        top[:, 1] = 1.0 - top[:, 1]
    to_top = cv2.getPerspectiveTransform(c.astype(np.float32), top.astype(np.float32))
    lines = np.asarray(seg.rods.lines_h, float).copy()
    lines[:, :2] *= scene.scale  # working px = full px × scale
    walls = [np.cross([*c[0], 1.0], [*c[3], 1.0]), np.cross([*c[1], 1.0], [*c[2], 1.0])]
    t = np.linspace(0.0, 1.0, 24)[:, None]
    rods = []
    for ln in lines:
        a, b = (np.cross(ln, w) for w in walls)
        a, b = a[:2] / a[2], b[:2] / b[2]
        rods.append(distort_px(a + t * (b - a), seg.lam, pp))
    bgr = (hex_to_bgr(seg.team_hex[0]), hex_to_bgr(seg.team_hex[1]))
    return SegmentView(
        np.stack(rods), np.asarray(seg.field_px, float), np.asarray(to_top, float), bgr, seg.lam, pp
    )


def controlled_in_y_order(
    men_px: np.ndarray, model: SegmentModel, layout: Layout = DEFAULT_LAYOUT
) -> np.ndarray:
    """(11, 2) the first team's men in the model's Y order (METHOD §3), for α's and drawing."""
    return _in_y_order(men_px[None], layout, model.y_flipped)[0]
