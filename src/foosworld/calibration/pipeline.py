"""The initialisation sequence (METHOD §7, part 1): cold start → complete world model.

Only the two interfaces are used — frames from a :class:`FrameSource`, motors and
encoders through :class:`Rods`, time from a :class:`Clock` — so the same function
calibrates the simulator, a real table, or a recording. It never reads ground truth.

1. Encoder calibration (eq. 2); the sweep moves all 11 foosmen at once, and the frames
   grabbed meanwhile identify them by motion and teach the team colour (METHOD §5).
2. Rods to α = 0 (the L image), α = 1 (R) and a few positions between; foosmen found
   by colour and matched to rods by projective invariants in each.
3. Lens distortion λ from curved straight edges over several frames (eq. 6).
4. Focal length (eq. 7–9) and d_l/d_w (eq. 15–16) from the L and R rectangles; the
   result says when f is not observable instead of returning a wrong number.
5. Topology ratios from cross-ratios (eq. 10–14), the keeper by PnP and back-projection.
6. Extrinsics by SQPnP on all observations.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from foosworld.calibration.distortion import DistortionEstimate, estimate_distortion
from foosworld.calibration.encoders import EncoderCalibration, SweepSettings, calibrate_encoders
from foosworld.calibration.field import SpotDepth, find_centre_spot, with_blob_depth
from foosworld.calibration.focal import FocalEstimate, estimate_focal
from foosworld.calibration.pose import PoseEstimate, intrinsic_matrix, solve_pose
from foosworld.calibration.refine import MenObservations, RefineResult, RefineSettings, refine
from foosworld.calibration.sightings import centred_keeper, fit_sightings
from foosworld.camera import Camera, undistort_px
from foosworld.errors import CalibrationError
from foosworld.interfaces import Clock, Frame, FrameSource, Rods
from foosworld.topology import DEFAULT_LAYOUT, Layout, TableLayoutError, TopologyRatios
from foosworld.vision.blobs import clean_mask, detect_colour_blobs
from foosworld.vision.colour import ColourModel
from foosworld.vision.foosmen import FoosmenIdentification, identify_foosmen, y_directions_from_sweep
from foosworld.vision.tracking import FoosmenTracker
from foosworld.world import BLOB_DEPTH_OF_D_R, WorldModel, default_blob_depth

Progress = Callable[[str], None]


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
            "team_colour_hsv": [self.team_colour.hue_mean, self.team_colour.hue_spread],
        }


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


class _Stopwatch:
    """Adds up our own compute time, leaving out waits for rods and frames."""

    def __init__(self) -> None:
        self.total = 0.0

    def __enter__(self) -> _Stopwatch:
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        self.total += time.perf_counter() - self._t0


def _wait_settled(rods: Rods, clock: Clock, targets: dict[str, float], timeout_s: float) -> None:
    """Poll until every rod is at its target (or stalled at a wall), within a time bound."""
    t0 = clock.now()
    last: dict[str, float] | None = None
    span = {r: max(abs(t), 1.0) for r, t in targets.items()}
    while clock.now() - t0 < timeout_s:
        clock.sleep(0.05)
        now = rods.read_encoders()
        if last is not None and all(abs(now[r] - last[r]) < 1e-4 * span[r] + 2.0 for r in targets):
            return
        last = now
    # Not fatal: a rod still creeping gives a slightly blurred position, noted by the caller.


def _team_colour(background: np.ndarray, sweep: Sequence[np.ndarray], layout: Layout) -> ColourModel:
    """The team colour: the one colour that moved as 11 blobs during the sweep (METHOD §5)."""
    from foosworld.vision.motion import identify_team_by_motion

    return identify_team_by_motion(
        [background, *sweep], expected_count=layout.n_controlled_men, need_candidates=False
    ).colour


def calibrate(
    frames: FrameSource,
    rods: Rods,
    clock: Clock,
    settings: CalibrationSettings | None = None,
    progress: Progress | None = None,
) -> CalibrationResult:
    """Run the whole initialisation on a table (METHOD §7, part 1).

    Raises
    ------
    EncoderError, TableLayoutError, CalibrationError
        With a message that says what was seen and what to check.
    """
    cfg = settings or CalibrationSettings()
    layout = cfg.layout
    say = progress or (lambda msg: None)
    watch = _Stopwatch()
    t_start = time.perf_counter()
    W, H = frames.image_size_px
    pp = np.array([W / 2.0, H / 2.0])  # METHOD §4: principal point at the image centre

    # 1. encoders, and the motion that identifies the foosmen -------------------------
    say("encoders: driving every rod to its left wall, then its right (eq. 2)")
    background = frames.grab().image
    sweep_frames: list[np.ndarray] = []
    sweep_counts: list[dict[str, float]] = []
    last_capture = [-np.inf]

    def capture(counts: dict[str, float]) -> None:
        # Densely while the rods move, rarely while they rest against a wall: the
        # frames must show the foosmen spread over their strokes (motion, static mask).
        dt = clock.now() - last_capture[0]
        moved = not sweep_counts or any(abs(counts[r] - sweep_counts[-1][r]) > 2.0 for r in counts)
        if dt >= cfg.capture_period_s and (moved or dt >= cfg.rest_capture_period_s):
            last_capture[0] = clock.now()
            sweep_frames.append(frames.grab().image)
            sweep_counts.append(dict(counts))

    encoders = calibrate_encoders(rods, clock, cfg.sweep, on_poll=capture)
    say(f"identification: learning the team colour from {len(sweep_frames)} frames of motion")
    with watch:
        if cfg.team_colour is not None:
            colour = ColourModel.from_hex(cfg.team_colour)
        else:
            colour = _team_colour(background, sweep_frames, layout)

        # Team-coloured things that never moved (a wooden wall the colour of the team)
        # are not foosmen: blank them out before looking for foosmen by colour.
        static = _static_colour_mask(colour, _spread_over_strokes(sweep_frames, sweep_counts, encoders))

    # 2. the rods at L, R and between; foosmen by colour + invariants -------------------
    images: dict[float, list[np.ndarray]] = {}
    raw: dict[float, np.ndarray] = {}  # unblanked, for the lens: blanking would add edges
    for a in cfg.alphas:
        targets = {r: encoders.counts(r, a) for r in rods.roles}
        for r, c in targets.items():
            rods.move_to(r, c)
        _wait_settled(rods, clock, targets, cfg.settle_timeout_s)
        raw[a] = frames.grab().image
        images[a] = [_blank(raw[a], static)] + [
            _blank(frames.grab().image, static) for _ in range(cfg.frames_per_position - 1)
        ]
    if 0.0 not in images or 1.0 not in images:
        raise CalibrationError("calibration needs the L (α = 0) and R (α = 1) positions in settings.alphas")

    # 3. λ (eq. 6) from the still frames and some of the sweep ------------------------
    say("distortion: fitting circles to the curved images of straight edges (eq. 6)")
    with watch:
        pick = np.linspace(0, len(sweep_frames) - 1, min(len(sweep_frames), cfg.distortion_frames))
        lam_frames = [raw[0.0], raw[1.0]] + [sweep_frames[int(i)] for i in pick]
        distortion = estimate_distortion(lam_frames, tuple(pp))
        lam = distortion.lam

        def undistort(uv: np.ndarray) -> np.ndarray:
            return undistort_px(uv, lam, pp)

        say("identification: matching foosmen to rods by collinearity and cross-ratios (METHOD §5)")
        uv_all, area_all, idents = _find_foosmen(images, colour, undistort, layout)
        obs = tuple(Observation(a, uv_all[i], idents.get(a)) for i, a in enumerate(cfg.alphas))
        hidden = ~np.all(np.isfinite(uv_all), axis=-1) | _partly_hidden(area_all)
        # Blobs against blanked scenery lose a different part at every α: out of the
        # cross-ratios, which need the same point of every foosman (eq. 10).
        touching = _touching_scenery(static, colour, [images[a][0] for a in cfg.alphas], uv_all)
        uv_und = undistort(uv_all)
        notes: list[str] = []
        if hidden.any():
            notes.append(
                f"{int(hidden.sum())} partly hidden foosman sightings (at a wall, behind a rod) left out"
            )

        # 4. ratios from cross-ratios over every position (eq. 10–14, Beyond) ------------
        say("topology ratios from cross-ratios over every rod position (eq. 10–14)")
        fit = fit_sightings(np.array(cfg.alphas), uv_und, hidden | touching, layout)

        # 5. focal length and d_l (eq. 7–9, 15–16) on the virtual L/R images -------------
        say("focal length and table length from the L/R rectangles (eq. 7–9, 16)")
        # Real L/R sightings where fully visible; the homography's prediction where hidden.
        i_L, i_R = cfg.alphas.index(0.0), cfg.alphas.index(1.0)
        uv_L = np.where(hidden[i_L][:, None], fit.uv_L_px, uv_und[i_L])
        uv_R = np.where(hidden[i_R][:, None], fit.uv_R_px, uv_und[i_R])
        focal = estimate_focal(
            uv_L, uv_R, tuple(pp), layout=layout, noise_px=cfg.noise_px, known_focal_px=cfg.focal_px
        )
        f_px, focal_used = focal_to_use(focal, cfg.focal_px, W, H)
        if focal_used.startswith("unobservable"):
            notes.append(
                f"focal length not observable ({focal.reason}); using {f_px:.0f} px for the pose only. "
                "Give --focal-px, or tilt the camera so the table shows perspective in both directions."
            )
        d_l = float(focal.d_l)
        if not np.isfinite(d_l):
            raise CalibrationError("could not estimate the table length d_l/d_w from the L/R images")
        K = intrinsic_matrix(f_px, pp)
        ratios = fit.ratios(d_l, layout)

        # 6. extrinsics by SQPnP over every observation --------------------------------
        say("extrinsics by SQPnP on every observation")
        cam0 = Camera(f_px, (float(pp[0]), float(pp[1])), lam, image_size_px=(W, H))
        world0 = WorldModel(
            cam0,
            ratios,
            ball_radius_dw=_ball_radius_guess(
                idents, ratios, cam0, colour, images[0.5 if 0.5 in images else 0.0][0]
            ),
            layout=layout,
            encoders=encoders,
            focal_observable=focal.focal_observable,
            blob_depth_dw=default_blob_depth(ratios),
        )
        xyz = np.vstack([world0.foosmen_xyz(dict.fromkeys(rods.roles, o.alpha)) for o in obs])
        seen = ~hidden.reshape(-1)
        uv = uv_und.reshape(-1, 2)
        k = _keeper_row(layout)
        if k is not None:
            # the keeper's depth may differ from the others': fix it by invariant 6, then PnP
            others = seen & (np.arange(len(seen)) % layout.n_controlled_men != k)
            pose = solve_pose(xyz[others], uv[others], K)
            vis = ~(hidden | touching)[:, k]
            keeper = centred_keeper(
                K,
                pose.rvec,
                pose.tvec,
                np.array(cfg.alphas)[vis],
                uv_und[vis, k],
                world0.blob_z_dw,
                0.5 * ratios.d_r,
            )
            if keeper is not None:
                ratios = replace(ratios, s_k=keeper[0], delta_k=keeper[1])
                xyz = np.vstack(
                    [
                        WorldModel(
                            cam0, ratios, world0.ball_radius_dw, layout, blob_depth_dw=world0.blob_z_dw
                        ).foosmen_xyz(dict.fromkeys(rods.roles, o.alpha))
                        for o in obs
                    ]
                )
            else:
                notes.append("no blob depth centres the keeper's stroke (invariant 6); check the keeper")
        pose = solve_pose(xyz[seen], uv[seen], K)
        camera, refined = cam0.with_pose(pose.rvec, pose.tvec), None
        rms = pose.rms_px
        if cfg.refine:
            say(f"joint refinement over {len(obs)} rod positions (METHOD §8, Beyond)")
            men = MenObservations(
                alphas=np.array([[o.alpha] * len(layout.controlled) for o in obs]),
                uv_px=np.where(hidden[..., None], np.nan, np.stack([o.uv_px for o in obs])),
            )
            rs = RefineSettings(
                fix_focal=focal_used != "estimated",
                fix_lam=True,
                blob_z_over_dr=BLOB_DEPTH_OF_D_R,
                loss="soft_l1",
                noise_px=cfg.noise_px,
            )
            refined = refine(camera, ratios, men, settings=rs, layout=layout)
            if refined.success:
                camera, ratios, rms = refined.camera, refined.ratios, refined.rms_px
                notes.extend(refined.notes)
            else:
                notes.append("joint refinement did not converge; keeping the closed-form estimates")
        world = WorldModel(
            camera,
            ratios,
            world0.ball_radius_dw,
            layout,
            encoders,
            focal.focal_observable,
            default_blob_depth(ratios),
        )
        # 7. where the blobs really are: the centre spot, off the rod plane (METHOD §8, Beyond)
        spot = find_centre_spot(raw.get(0.5, raw[0.0]), world)
        if spot.blob_depth_dw is not None:
            world = with_blob_depth(world, spot.blob_depth_dw)
        else:
            notes.append(
                f"{spot.reason}; assuming foosman blobs {BLOB_DEPTH_OF_D_R:g} d_r below the rods "
                "(ball positions may be off by a few mm in oblique views)"
            )
    say(f"done: reprojection {rms:.2f} px over {int(seen.sum())} foosman sightings")
    return CalibrationResult(
        world,
        encoders,
        colour,
        distortion,
        focal,
        focal_used,
        pose,
        refined,
        obs,
        watch.total,
        time.perf_counter() - t_start,
        tuple(notes),
        static,
        *_spot_and_patch(spot, raw.get(0.5, raw[0.0])),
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
    h = int(np.ceil(2.5 * radius_px)) + 2
    x, y = int(round(u)), int(round(v))
    return image[max(y - h, 0) : y + h + 1, max(x - h, 0) : x + h + 1].copy()


def _static_colour_mask(colour: ColourModel, sweep: Sequence[np.ndarray], frac: float = 0.9) -> np.ndarray:
    """Pixels (H, W) bool that show the team colour in nearly every frame of the sweep.

    The frames are spread over the rods' strokes (:func:`_spread_over_strokes`), so a
    foosman covers any one pixel in a few of them only (a body width over the stroke);
    what stays team-coloured is scenery (walls, stickers, a team-coloured table edge).
    Scenery near the colour's edge would flicker in and out of the mask with the sensor
    noise: the frames are median-filtered first, and the mask's holes closed, then grown
    by a few pixels for the blur.
    """
    count = np.zeros(sweep[0].shape[:2], np.uint16)
    for img in sweep:
        count += colour.mask(cv2.medianBlur(img, 5)) > 0
    square = np.ones((5, 5), np.uint8)
    static = cv2.morphologyEx((count >= frac * len(sweep)).astype(np.uint8), cv2.MORPH_CLOSE, square)
    return cv2.dilate(static, square) > 0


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


def _blank(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    if not mask.any():
        return image
    out = image.copy()
    out[mask] = 0
    return out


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
    known_a = np.array(ok)
    known_uv = np.stack([idents[a].uv_px for a in ok])
    for i, a in enumerate(alphas):
        if a in idents:
            uv[i] = idents[a].uv_px
            area[i] = areas[a][idents[a].candidate_index]
            continue
        # predict every foosman by interpolating (or extrapolating) its track in α
        j = int(np.clip(np.searchsorted(known_a, a), 1, len(known_a) - 1))
        w = (a - known_a[j - 1]) / (known_a[j] - known_a[j - 1])
        pred = (1 - w) * known_uv[j - 1] + w * known_uv[j]
        tracker = FoosmenTracker(colour, pred)
        res = tracker.update(Frame(images[a][0], 0.0, (0, 0, *images[a][0].shape[1::-1])), pred)
        uv[i], area[i] = res.uv_px, res.area_px
    return uv, area, idents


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


def _keeper_row(layout: Layout) -> int | None:
    """Row of the (single-man) keeper among the controlled foosmen, if the layout has one."""
    row = 0
    for rod in layout.controlled:
        if rod.role == "keeper" and rod.n_men == 1:
            return row
        row += rod.n_men
    return None


def _partly_hidden(area_px: np.ndarray, keep_frac: float = 0.8) -> np.ndarray:
    """Sightings whose blob is much smaller than the same foosman's usual blob, (M, 11) bool.

    A foosman next to a wall, seen obliquely, is partly hidden by it: its blob centroid
    is then off the foosman's axis. The same foosman away from the walls shows its
    whole blob, so its median area over the positions is the reference.
    """
    ref = np.median(area_px, axis=0, keepdims=True)
    return area_px < keep_frac * ref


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


def focal_to_use(focal: FocalEstimate, known_focal_px: float | None, W: int, H: int) -> tuple[float, str]:
    """The focal length to build the camera with, and where it came from.

    A given focal length wins; else the estimate where it is observable (eq. 7–9); else a
    nominal guess (:func:`_nominal_focal`), said so: ``"known"``, ``"estimated"`` or
    ``"unobservable (nominal guess)"``.
    """
    if known_focal_px is not None:
        return float(known_focal_px), "known"
    if focal.focal_observable:
        return float(focal.f_px), "estimated"
    return _nominal_focal(focal, W, H), "unobservable (nominal guess)"


def _nominal_focal(focal: FocalEstimate, W: int, H: int) -> float:
    """When f is unobservable: the estimate if it is at least plausible, else a 50° lens.

    Only the pose (and with it the small ball-plane offset) depends on it; ratios and
    d_l do not, so the model stays usable. The result says it is a guess.
    """
    if np.isfinite(focal.f_px) and 0.3 * max(W, H) < focal.f_px < 5.0 * max(W, H):
        return float(focal.f_px)
    return 0.5 * max(W, H) / np.tan(np.radians(25.0))


def _ball_radius_guess(
    idents: dict[float, FoosmenIdentification],
    ratios: TopologyRatios,
    cam: Camera,
    colour: ColourModel,
    image: np.ndarray,
) -> float:
    """Ball radius in d_w from the foosmen's width (invariant 8: ball ≈ foosman width).

    The width is the blob's minor axis (``sqrt(12 λ_min)`` of its pixel covariance, the
    width of a box): across the body whichever way it hangs in the picture, where a
    bounding box would include the body's length in an oblique view. Refined later by
    the ball's own first identification.
    """
    ident = idents.get(0.5) or next(iter(idents.values()))
    mid = ident.rods.get("midfield")
    if mid is None or len(mid.uv_px) < 2:
        return 0.02
    und = cam.undistort(mid.uv_px)
    px_per_dw = np.linalg.norm(und[-1] - und[0]) / ((len(und) - 1) * ratios.delta_m)
    mask = colour.mask(image)
    half = int(0.6 * ratios.delta_m * px_per_dw)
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
        return 0.02
    return float(np.clip(0.5 * np.median(widths) / px_per_dw, 0.005, 0.9 * ratios.d_h))
