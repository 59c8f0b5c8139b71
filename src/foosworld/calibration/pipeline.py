"""The initialisation sequence (METHOD §7, part 1): cold start → complete world model.

``calibrate`` = acquisition + what the frames show + the solver:

* :func:`foosworld.calibration.acquire.acquire` drives the table through the interfaces
  (frames from a :class:`FrameSource`, motors and encoders through :class:`Rods`, time
  from a :class:`Clock`): the encoder sweep (eq. 2), then the rods at α = 0 (L), α = 1 (R)
  and a few positions between. The same code calibrates the simulator, a real table, or a
  recording; it never reads ground truth.
* :func:`observe_and_solve` (here) turns the frames into observations: the edge arcs and λ
  (eq. 6), the team colour from the sweep's motion (METHOD §5) and the team-coloured scenery
  that never moved, the foosmen matched to rods by projective invariants at every position,
  which sightings are partly hidden, and the foosmen's width; and hands them to
* :func:`foosworld.calibration.solve.solve`: ratios (eq. 10–14), f and d_l (eq. 7–9,
  15–16; f said to be not observable instead of a wrong number), pose (SQPnP), blob depth.
  Where the team colour's blobs give no table, the next team colour learned is tried.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import cv2
import numpy as np

from foosworld.calibration.acquire import AcquireSettings, Captures, SweepSettings, acquire
from foosworld.calibration.distortion import ArcLambda, DistortionEstimate, combine_arcs, frame_arcs
from foosworld.calibration.field import SpotDepth
from foosworld.calibration.focal import FocalEstimate
from foosworld.calibration.pose import PoseEstimate
from foosworld.calibration.refine import RefineResult
from foosworld.calibration.sightings import track_at
from foosworld.calibration.solve import FoosmanWidth, Observations, Sightings, Solution, SolveSettings, solve
from foosworld.camera import PRINCIPAL_POINT_STD_FRAC, undistort_px
from foosworld.errors import CalibrationError
from foosworld.interfaces import Clock, Frame, FrameSource, Rods
from foosworld.progress import Progress
from foosworld.topology import DEFAULT_LAYOUT, Layout, TableLayoutError
from foosworld.vision.blobs import clean_mask, detect_colour_blobs
from foosworld.vision.colour import ColourModel
from foosworld.vision.foosmen import FoosmenIdentification, identify_foosmen, y_directions_from_sweep
from foosworld.vision.motion import MotionIdentification, identify_team_by_motion
from foosworld.vision.scenery import MedianFiltered, blank, median_filtered, static_mask_of_filtered
from foosworld.vision.tracking import FoosmenTracker
from foosworld.world import EncoderCalibration, WorldModel

_T = TypeVar("_T")


@dataclass(frozen=True)
class CalibrationSettings:
    """What the sequence may assume and how long it looks."""

    layout: Layout = field(default_factory=lambda: DEFAULT_LAYOUT)
    focal_px: float | None = None  # a known focal length (e.g. from the camera's data sheet)
    team_colour: str | None = None  # '#rrggbb'; None: learn it from the motion
    sweep: SweepSettings = field(default_factory=SweepSettings)
    alphas: tuple[float, ...] = (0.0, 1.0, 0.15, 0.35, 0.5, 0.65, 0.85)  # L and R, then more data
    refine: bool = False  # joint least squares over every position (METHOD §8, Beyond)
    frames_per_position: int = 1
    distortion_frames: int = 2  # sweep frames added to L and R; each costs ~0.4 s of arc fitting
    settle_timeout_s: float = 3.0
    capture_period_s: float = 0.04  # frames grabbed while the rods sweep, for motion
    rest_capture_period_s: float = 0.25  # ... and while they rest against a wall
    noise_px: float = 0.3  # least detection noise assumed for the focal-length uncertainty
    # 1 σ of the principal point's offset from the image centre, as a fraction of the image
    # size, in f's error bars (SolveSettings.principal_point_std_frac); 0: known at the centre
    principal_point_std_frac: float = PRINCIPAL_POINT_STD_FRAC

    @property
    def acquisition(self) -> AcquireSettings:
        return AcquireSettings(
            self.sweep,
            self.alphas,
            self.frames_per_position,
            self.settle_timeout_s,
            self.capture_period_s,
            self.rest_capture_period_s,
        )


@dataclass(frozen=True)
class Observation:
    """Foosmen seen with every controlled rod at one α."""

    alpha: float
    uv_px: np.ndarray  # (11, 2) distorted, METHOD §3 order
    identification: FoosmenIdentification | None  # None: found by tracking from other positions


@dataclass(frozen=True)
class CalibrationResult:
    """The world model and how it was found (for reports and for judging trust)."""

    world: WorldModel
    encoders: EncoderCalibration
    team_colour: ColourModel
    distortion: DistortionEstimate
    focal: FocalEstimate
    focal_used: str  # "estimated", "known" or "unobservable (nominal guess)"
    pose: PoseEstimate
    refined: RefineResult | None
    observations: tuple[Observation, ...]
    compute_s: float  # our own computation, excluding waiting for rods and frames
    total_s: float
    notes: tuple[str, ...] = ()
    static_mask: np.ndarray | None = None  # (H, W) team-coloured scenery that never moved
    centre_spot_px: tuple[float, float, float] | None = None  # (u, v, radius) as seen, if found
    centre_spot_patch: np.ndarray | None = None  # the image around it (BGR), at the same time
    not_estimated: tuple[str, ...] = ()  # what the views could not give ("focal_px", "d_l")
    compute_cpu_s: float = 0.0  # CPU seconds of the same computation (all threads): fair on a busy machine

    @property
    def focal_observable(self) -> bool:
        return self.focal.focal_observable

    def estimate_dict(self) -> dict:
        cam = self.world.camera
        return {
            "focal_px": float(cam.focal_px),
            "focal_observable": bool(self.focal.focal_observable),
            "focal_reason": self.focal.reason,
            "focal_std_px": _finite(self.focal.f_std_px),
            "focal_used": self.focal_used,
            "lambda": float(cam.lam),
            "lambda_std": _finite(self.distortion.lam_std),
            "principal_point_px": [float(x) for x in cam.principal_point_px],
            "ratios": self.world.ratios.as_dict(),
            "rvec": cam.rvec.tolist(),
            "tvec": cam.tvec.tolist(),
            "reprojection_px": float(self.refined.rms_px if self.refined else self.pose.rms_px),
            "blob_depth_of_d_r": float(self.world.blob_z_dw / self.world.ratios.d_r),
            "team_colour_hsv": [self.team_colour.hue_centre, self.team_colour.hue_halfwidth],
        }


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


class _Stopwatch:
    """Adds up our own compute time (wall and CPU), leaving out waits for rods and frames."""

    def __init__(self) -> None:
        self.total = 0.0
        self.cpu = 0.0

    def __enter__(self) -> _Stopwatch:
        self._t0, self._c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.total += time.perf_counter() - self._t0
        self.cpu += time.process_time() - self._c0


def _team_colour(
    background: np.ndarray,
    sweep: Sequence[np.ndarray],
    layout: Layout,
    stills: Sequence[np.ndarray] = (),
    filtered: Sequence[np.ndarray] = (),
    undistort: Callable[[np.ndarray], np.ndarray] | None = None,
) -> MotionIdentification:
    """The team colour: the colour that moved as 11 blobs during the sweep and whose blobs
    hold the layout in one of the ``stills`` (METHOD §5); failing that, the first colour that
    moved and holds it (identification by invariants, before the lens is known). A hand or an
    arm hides a foosman at some rod positions, not at all of them.

    A colour whose blobs do not hold the layout as they are is tried once more with its
    scenery blanked (what shows the colour in nearly every one of the ``filtered`` frames: the
    sweep thinned over the strokes and median-filtered, as
    :func:`~foosworld.vision.scenery.static_colour_mask` reads them), as the foosmen are looked
    for afterwards: a yellow team's keeper beside a wooden wall merges with it otherwise."""
    return identify_team_by_motion(
        [background, *sweep],
        expected_count=layout.n_controlled_men,
        need_candidates=False,
        layout_test=lambda model: holds_layout(model, layout, stills, filtered, undistort),
    )


def holds_layout(
    model: ColourModel,
    layout: Layout,
    stills: Sequence[np.ndarray],
    filtered: Sequence[np.ndarray] = (),
    undistort: Callable[[np.ndarray], np.ndarray] | None = None,
) -> bool:
    """Do the blobs of ``model`` hold the layout in one of the ``stills`` (METHOD §5), as they
    are or with the colour's scenery blanked (what shows it in nearly every one of the
    ``filtered`` frames, :func:`~foosworld.vision.scenery.median_filtered` sweep frames)?"""

    def holds(images: Sequence[np.ndarray]) -> bool:
        for still in images:
            try:
                _identify(still, model, undistort or (lambda uv: uv), layout, "the still frame")
            except TableLayoutError:
                continue
            return True
        return False

    if holds(stills):
        return True
    if len(filtered) < 3:
        return False
    static = static_mask_of_filtered(model, filtered)
    return bool(static.any()) and holds([blank(still, static) for still in stills])


def calibrate(
    frames: FrameSource,
    rods: Rods,
    clock: Clock,
    settings: CalibrationSettings | None = None,
    progress: Progress | None = None,
) -> CalibrationResult:
    """Run the whole initialisation on a table (METHOD §7, part 1): acquire, observe, solve.

    Raises
    ------
    EncoderError, TableLayoutError, CalibrationError
        With a message that says what was seen and what to check.
    """
    cfg = settings or CalibrationSettings()
    say = progress or (lambda msg: None)
    if 0.0 not in cfg.alphas or 1.0 not in cfg.alphas:
        raise CalibrationError("calibration needs the L (α = 0) and R (α = 1) positions in settings.alphas")
    t_start = time.perf_counter()
    captures = acquire(frames, rods, clock, cfg.acquisition, say)
    watch = _Stopwatch()
    with watch:
        seen, sol = observe_and_solve(captures, cfg, say)
    say(f"done: reprojection {sol.rms_px:.2f} px over {sol.n_used} foosman sightings")
    return result_of(sol, seen, captures, watch.total, time.perf_counter() - t_start, watch.cpu)


def observe_and_solve(
    captures: Captures, settings: CalibrationSettings, progress: Progress | None = None
) -> tuple[Seen, Solution]:
    """What the frames show (:func:`_observe_in`), and the world model from it (:func:`solve`).

    The team colour is the one whose blobs give one table (METHOD §5): where the first
    colour's blobs do not hold the layout or do not fit one pose, the next one learned is tried.
    """
    cfg = settings
    solve_settings = SolveSettings(
        noise_px=cfg.noise_px, refine=cfg.refine, principal_point_std_frac=cfg.principal_point_std_frac
    )

    def attempt(colour: ColourModel) -> tuple[Seen, Solution]:
        seen = _observe_in(captures, cfg, prep, colour, progress)
        if progress is not None:
            progress("ratios (eq. 10–14), focal length and table length (eq. 7–9, 16), pose by SQPnP")
        return seen, solve(seen.observations, solve_settings)

    prep = _prepare(captures, cfg, progress)
    return _first_that_works(prep.colours, attempt, progress)


@dataclass(frozen=True)
class Seen:
    """What the frames of one acquisition show, for one team colour (:func:`_observe_in`)."""

    observations: Observations
    team_colour: ColourModel
    static_mask: np.ndarray
    positions: tuple[Observation, ...]


@dataclass(frozen=True)
class _Prepared:
    """What every try at the foosmen shares: the lens (eq. 6), the sweep median-filtered over
    the strokes, and the team colours to try, best first (:func:`_team_colour`)."""

    lens: DistortionEstimate
    filtered: MedianFiltered
    colours: tuple[ColourModel, ...]


def _first_that_works(
    colours: Sequence[ColourModel], attempt: Callable[[ColourModel], _T], progress: Progress | None
) -> _T:
    """``attempt(colour)`` for each colour in turn until one raises no :class:`TableLayoutError`
    or :class:`CalibrationError`; when none works, the first one's error."""
    first: Exception | None = None
    for i, colour in enumerate(colours):
        try:
            out = attempt(colour)
        except (TableLayoutError, CalibrationError) as exc:
            first = first or exc
            continue
        if i > 0 and progress is not None:
            progress(f"identification: the team colour parted from the still background held ({colour})")
        return out
    assert first is not None
    raise first


def _prepare(captures: Captures, cfg: CalibrationSettings, progress: Progress | None) -> _Prepared:
    """The lens (eq. 6), then the team colours to try (METHOD §5)."""
    layout = cfg.layout
    say = progress or (lambda msg: None)
    W, H = captures.image_size_px
    pp = np.array([W / 2.0, H / 2.0])  # METHOD §4: principal point at the image centre
    sweep_frames = list(captures.sweep_frames)
    raw = {a: fs[0] for a, fs in captures.still.items()}  # unblanked, for the lens: blanking adds edges

    # eq. 6 first: it needs no foosmen, and the team colour's layout test needs straight lines
    # (a wide-angle lens bends a rod's men off their line by more than the test allows)
    say("distortion: fitting circles to the curved images of straight edges (eq. 6)")
    pick = np.linspace(0, len(sweep_frames) - 1, min(len(sweep_frames), cfg.distortion_frames))
    lam_frames = [raw[0.0], raw[1.0]] + [sweep_frames[int(i)] for i in pick]
    arcs: list[ArcLambda] = []
    for i, img in enumerate(lam_frames):
        arcs += frame_arcs(img, tuple(pp), frame_index=i)
    lens = combine_arcs(arcs)

    say(f"identification: learning the team colour from {len(sweep_frames)} frames of motion")
    # the sweep thinned over the strokes and median-filtered, once: the team colour's layout
    # test and the static mask read the same frames
    filtered = median_filtered(_spread_over_strokes(sweep_frames, captures.sweep_counts, captures.encoders))
    if cfg.team_colour is not None:
        return _Prepared(lens, filtered, (ColourModel.from_hex(cfg.team_colour),))
    # the three positions nearest the middle, the middle first: away from the walls
    by_centre = sorted(captures.still, key=lambda a: abs(a - 0.5))[:3]
    stills = [captures.still[a][0] for a in by_centre]
    motion = _team_colour(
        captures.background, sweep_frames, layout, stills, filtered, lambda uv: undistort_px(uv, lens.lam, pp)
    )
    return _Prepared(lens, filtered, (motion.colour, *motion.alternatives))


def _observe_in(
    captures: Captures,
    cfg: CalibrationSettings,
    prep: _Prepared,
    colour: ColourModel,
    progress: Progress | None,
) -> Seen:
    """The foosmen of one team colour at every rod position → the solver's observations."""
    layout = cfg.layout
    say = progress or (lambda msg: None)
    W, H = captures.image_size_px
    pp = np.array([W / 2.0, H / 2.0])  # METHOD §4: principal point at the image centre
    raw = {a: fs[0] for a, fs in captures.still.items()}
    lens = prep.lens

    def undistort(uv: np.ndarray) -> np.ndarray:
        return undistort_px(uv, lens.lam, pp)

    # Team-coloured things that never moved (a wooden wall the colour of the team)
    # are not foosmen: blank them out before looking for foosmen by colour.
    static = static_mask_of_filtered(colour, prep.filtered)
    images = {a: [blank(f, static) for f in fs] for a, fs in captures.still.items()}
    alphas = list(captures.still)

    say("identification: matching foosmen to rods by collinearity and cross-ratios (METHOD §5)")
    try:
        uv_all, area_all, idents = _find_foosmen(images, colour, undistort, layout)
    except TableLayoutError as exc:
        still = float(np.count_nonzero(static)) / static.size
        if still <= TEAM_COVER_MAX:
            raise
        raise TableLayoutError(
            f"{exc}. The team colour also covers {still:.0%} of the picture in things that never "
            "moved, far more than eleven foosmen: the field (or the room) looks like the team, and "
            "the men are lost in it. Give the team colour (--team-color #RRGGBB) if the men differ "
            "from the field in brightness, or light the table so that they do"
        ) from exc
    positions = tuple(Observation(a, uv_all[i], idents.get(a)) for i, a in enumerate(alphas))
    # Blobs against blanked scenery lose a different part at every α: out of the
    # cross-ratios, which need the same point of every foosman (eq. 10).
    touching = _touching_scenery(static, colour, [images[a][0] for a in alphas], uv_all)
    hidden = _partly_hidden(area_all)
    alone = np.concatenate([np.full(rod.n_men, rod.n_men == 1) for rod in layout.controlled])
    readmitted = _readmitted(touching, hidden, uv_all, area_all, alone)
    sightings = Sightings(np.array(alphas), uv_all, hidden, touching & ~readmitted, readmitted)
    ident = idents.get(0.5) or next(iter(idents.values()))
    width = foosman_width(ident, undistort, colour, images[0.5 if 0.5 in images else 0.0][0])
    obs = Observations(
        sightings,
        lens,
        (W, H),
        layout,
        cfg.focal_px,
        width,
        raw.get(0.5, raw[0.0]),
        captures.encoders,
    )
    return Seen(obs, colour, static, positions)


def result_of(
    sol: Solution,
    seen: Seen,
    captures: Captures,
    compute_s: float,
    total_s: float,
    compute_cpu_s: float = 0.0,
) -> CalibrationResult:
    """The calibration's result from the solver's solution and what it was given."""
    assert sol.lens is not None  # calibration always solves the lens (or raises)
    image = seen.observations.centre_image
    spot, patch = (
        _spot_and_patch(sol.spot, image) if sol.spot is not None and image is not None else (None, None)
    )
    return CalibrationResult(
        sol.world,
        captures.encoders,
        seen.team_colour,
        sol.lens,
        sol.focal,
        sol.focal_used,
        sol.pose,
        sol.refined,
        seen.positions,
        compute_s,
        total_s,
        sol.notes,
        seen.static_mask,
        spot,
        patch,
        sol.not_estimated,
        compute_cpu_s,
    )


def _spot_and_patch(
    spot: SpotDepth, image: np.ndarray
) -> tuple[tuple[float, float, float] | None, np.ndarray | None]:
    """The centre spot seen (u, v, radius px) and the image around it, or (None, None)."""
    if spot.uv_px is None or not np.isfinite(spot.radius_px):
        return None, None
    u, v = float(spot.uv_px[0]), float(spot.uv_px[1])
    return (u, v, spot.radius_px), spot_patch(image, u, v, spot.radius_px)


def spot_patch(image: np.ndarray, u: float, v: float, radius_px: float) -> np.ndarray:
    """The square of the image around a spot, 2.5 radii each side (clipped to the image)."""
    x, y, h = _spot_square(u, v, radius_px)
    return image[max(y - h, 0) : y + h + 1, max(x - h, 0) : x + h + 1].copy()


def spot_patch_centre(u: float, v: float, radius_px: float) -> tuple[int, int]:
    """The spot's centre pixel (column, row) in its :func:`spot_patch`."""
    x, y, h = _spot_square(u, v, radius_px)
    return x - max(x - h, 0), y - max(y - h, 0)


def _spot_square(u: float, v: float, radius_px: float) -> tuple[int, int, int]:
    """Centre pixel and half side of a spot's square (before clipping to the image)."""
    return int(round(u)), int(round(v)), int(np.ceil(2.5 * radius_px)) + 2


def _spread_over_strokes(
    images: Sequence[np.ndarray],
    counts: Sequence[dict[str, float]],
    encoders: EncoderCalibration,
    bin_width: float = 0.05,
) -> list[np.ndarray]:
    """The sweep frames thinned to one per ``bin_width`` step of any rod's α.

    Frames taken while the rods rest at a wall would make the pixels the foosmen cover
    there look like scenery that never moves.
    """
    keep: dict[tuple[int, ...], np.ndarray] = {}
    for c, img in zip(counts, images, strict=True):
        a = np.clip(list(encoders.alphas(c).values()), 0.0, 1.0)
        keep.setdefault(tuple(np.floor(a / bin_width).astype(int).tolist()), img)
    return list(keep.values())


def _find_foosmen(
    images: dict[float, list[np.ndarray]],
    colour: ColourModel,
    undistort: Callable[[np.ndarray], np.ndarray],
    layout: Layout,
) -> tuple[np.ndarray, np.ndarray, dict[float, FoosmenIdentification]]:
    """The controlled foosmen at every rod position, in METHOD §3 order.

    Identification by invariants runs on every image; where it fails (a foosman merged
    with a wall in the picture, one hidden by a hand) the foosmen are predicted from the
    positions where it worked and looked for by colour near there. Returns pixels
    (M, 11, 2) with NaN where a foosman was not found, blob areas (M, 11), and the
    identifications that succeeded.
    """
    alphas = list(images)
    idents: dict[float, FoosmenIdentification] = {}
    areas: dict[float, np.ndarray] = {}
    failures: dict[float, TableLayoutError] = {}
    for a in alphas:
        try:
            idents[a], area = _identify(images[a][0], colour, undistort, layout, f"α = {a:g}")
            areas[a] = area
        except TableLayoutError as exc:
            failures[a] = exc
    ok = sorted(idents)
    if len(ok) < 2 or ok[-1] - ok[0] < 0.3:
        worst = failures.get(0.5) or next(iter(failures.values()))
        raise TableLayoutError(
            f"{worst} (the foosmen were identified at only {len(ok)} of {len(alphas)} rod positions)"
        ) from worst
    # α increases towards +Y: orders each rod's men (the mirror ambiguity, METHOD §5)
    ydirs = y_directions_from_sweep(idents[ok[0]], idents[ok[-1]])
    idents = {a: ident.with_y_direction(ydirs) for a, ident in idents.items()}
    n = layout.n_controlled_men
    uv = np.full((len(alphas), n, 2), np.nan)
    area = np.full((len(alphas), n), np.nan)
    known = {a: idents[a].uv_px for a in ok}
    for i, a in enumerate(alphas):
        if a in idents:
            uv[i] = idents[a].uv_px
            area[i] = areas[a][idents[a].candidate_index]
    # The others, nearest to an identified position first, each then known for the next:
    # every foosman predicted along its track in α and looked for by colour there.
    todo = [a for a in alphas if a not in idents]
    while todo:
        a = min(todo, key=lambda b: min(abs(b - k) for k in known))
        todo.remove(a)
        pred = _predict_men(known, ok, a)
        tracker = FoosmenTracker(colour, pred)
        res = tracker.update(Frame(images[a][0], 0.0, (0, 0, *images[a][0].shape[1::-1])), pred)
        i = alphas.index(a)
        uv[i], area[i] = res.uv_px, res.area_px
        known[a] = res.uv_px
    return uv, area, idents


def _predict_men(known: dict[float, np.ndarray], identified: list[float], a: float) -> np.ndarray:
    """(11, 2) pixels of the foosmen at rod position ``a`` from their pixels at the ``known``
    positions (α → (11, 2), NaN where not found): along each foosman's 1-D projective track
    in α where it was seen at three positions or more (:func:`~foosworld.calibration.sightings.track_at`:
    right also beyond the known positions, where a line is not); else linearly between the
    two ``identified`` positions (sorted) nearest ``a``."""
    ia = np.array(identified)
    j = int(np.clip(np.searchsorted(ia, a), 1, len(ia) - 1))
    w = (a - ia[j - 1]) / (ia[j] - ia[j - 1])
    pred = (1 - w) * known[identified[j - 1]] + w * known[identified[j]]
    ka = np.array(sorted(known))
    kuv = np.stack([known[k] for k in ka])  # (K, 11, 2)
    for m in range(kuv.shape[1]):
        seen = np.all(np.isfinite(kuv[:, m]), axis=1)
        if len(np.unique(ka[seen])) >= 3:
            p = track_at(ka[seen], kuv[seen, m], np.array([a]))[0]
            if np.all(np.isfinite(p)):
                pred[m] = p
    return pred


def _touching_scenery(
    static: np.ndarray, colour: ColourModel, images: Sequence[np.ndarray], uv_px: np.ndarray, gap_px: int = 3
) -> np.ndarray:
    """Sightings whose blob touches blanked team-coloured scenery, (M, 11) bool.

    A foosman seen against a wall of its own colour (wood and red, in an oblique view)
    loses the pixels the blanking took with the wall, a different part at every α: its
    centroid moves along the rod by up to a body width, which biases the cross-ratios
    (eq. 10) far more than leaving the sighting out does.
    """
    out = np.zeros(uv_px.shape[:2], bool)
    if not static.any():
        return out
    near = cv2.dilate(static.astype(np.uint8), np.ones((2 * gap_px + 1, 2 * gap_px + 1), np.uint8)) > 0
    for i, image in enumerate(images):
        mask = clean_mask(colour.mask(image))
        n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for j, uv in enumerate(uv_px[i]):
            if not np.all(np.isfinite(uv)):
                continue
            k = _component_at(lab, uv, 4 * gap_px)
            if k == 0:
                continue
            x0, y0, w, h = stats[k, :4]
            comp = lab[y0 : y0 + h, x0 : x0 + w] == k
            out[i, j] = bool(near[y0 : y0 + h, x0 : x0 + w][comp].any())
    return out


def _component_at(labels: np.ndarray, uv: np.ndarray, radius_px: int) -> int:
    """Label of the component at (or nearest within ``radius_px`` of) pixel ``uv``; 0 if none.

    A centroid can fall in a hole of its own blob (a rod across the foosman).
    """
    u, v = int(round(uv[0])), int(round(uv[1]))
    H, W = labels.shape
    r = int(radius_px)
    y0, x0 = max(v - r, 0), max(u - r, 0)
    win = labels[y0 : min(v + r + 1, H), x0 : min(u + r + 1, W)]
    ys, xs = np.nonzero(win)
    if len(xs) == 0:
        return 0
    i = int(np.argmin((xs + x0 - u) ** 2 + (ys + y0 - v) ** 2))
    return int(win[ys[i], xs[i]])


def _readmitted(
    touching: np.ndarray,
    hidden: np.ndarray,
    uv_px: np.ndarray,
    area_px: np.ndarray,
    alone: np.ndarray,
    whole_frac: float = 0.9,
) -> np.ndarray:
    """Sightings against blanked scenery to keep after all, (M, 11) bool.

    What the blanking takes from a foosman beside team-coloured scenery differs from one α
    to the next, and so does his blob's area; such sightings are left out of the
    cross-ratios. A foosman alone on his rod (``alone`` (11,): a one-man keeper) seen clear
    of the scenery at fewer than two positions (against the wall of his colour behind him
    in a low view, at every α) would leave his rod with no stroke: his touching sightings
    whose blob is about as large as his largest anywhere (``whole_frac``) lost little to the
    blanking, and are kept for him. Only then: a man of a longer rod has team mates to
    stand in for him, and keeping such sightings there made a reference table's ratios
    worse (EUTAFT pose 4: 0.0025 d_w against 0.0020).
    """
    seen = np.all(np.isfinite(uv_px), axis=-1) & ~hidden
    few = ((seen & ~touching).sum(axis=0) < 2) & np.asarray(alone, bool)
    largest = np.max(np.where(seen, area_px, -np.inf), axis=0, keepdims=True)
    with np.errstate(invalid="ignore"):
        whole = np.where(seen, area_px, 0.0) >= whole_frac * largest
    return touching & seen & few[None, :] & whole


def _partly_hidden(area_px: np.ndarray, keep_frac: float = 0.8) -> np.ndarray:
    """Sightings whose blob is much smaller than the same foosman's usual blob, (M, 11) bool.

    A foosman next to a wall, seen obliquely, is partly hidden by it: its blob centroid
    is then off the foosman's axis. The same foosman away from the walls shows its
    whole blob, so its median area over the positions is the reference.
    """
    ref = np.median(area_px, axis=0, keepdims=True)
    return area_px < keep_frac * ref


TEAM_COVER_MAX = 0.1
"""Share of the picture beyond which still scenery of the team's colour is not the team's
hardware but a surface (the field, a wall, the floor): eleven men and their bumpers and
handles cover a few per cent of a table's image even when it fills the picture."""


def _identify(
    image: np.ndarray,
    colour: ColourModel,
    undistort: Callable[[np.ndarray], np.ndarray],
    layout: Layout,
    what: str,
) -> tuple[FoosmenIdentification, np.ndarray]:
    """Foosmen in one image, and the area (px) of every candidate blob."""
    blobs = detect_colour_blobs(image, colour)
    if len(blobs) < layout.n_controlled_men:
        raise TableLayoutError(
            f"{what}: only {len(blobs)} blobs of the team colour, {layout.n_controlled_men} foosmen "
            "expected: is a foosman hidden (a hand over the table?), or the light too dim?"
        )
    try:
        return identify_foosmen(blobs.uv_px, undistort=undistort, layout=layout), blobs.area_px
    except TableLayoutError as exc:
        raise TableLayoutError(f"{what}: {exc}") from exc


def foosman_width(
    ident: FoosmenIdentification,
    undistort: Callable[[np.ndarray], np.ndarray],
    colour: ColourModel,
    image: np.ndarray,
) -> FoosmanWidth | None:
    """The midfield foosmen's width in pixels, for the ball's size (invariant 8).

    The width is the blob's minor axis (``sqrt(12 λ_min)`` of its pixel covariance, the
    width of a box): across the body whichever way it hangs in the picture, where a
    bounding box would include the body's length in an oblique view. None when the
    midfield rod or its blobs are not seen.
    """
    mid = ident.rods.get("midfield")
    if mid is None or len(mid.uv_px) < 2:
        return None
    und = undistort(mid.uv_px)
    spacing_px = float(np.linalg.norm(und[-1] - und[0]) / (len(und) - 1))
    mask = colour.mask(image)
    half = int(0.6 * spacing_px)
    widths = []
    for u, v in mid.uv_px.astype(int):
        y0, x0 = max(v - half, 0), max(u - half, 0)
        crop = mask[y0 : v + half, x0 : u + half]
        n, lab = cv2.connectedComponents(crop)
        k = lab[min(v - y0, lab.shape[0] - 1), min(u - x0, lab.shape[1] - 1)]
        if k == 0:
            continue
        ys, xs = np.nonzero(lab == k)
        if len(xs) < 10:
            continue
        lam_min = float(np.linalg.eigvalsh(np.cov(np.vstack([xs, ys]).astype(float)))[0])
        widths.append(float(np.sqrt(12.0 * lam_min)))
    if not widths:
        return None
    return FoosmanWidth(float(np.median(widths)), spacing_px)
