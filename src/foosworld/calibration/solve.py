"""Calibration's solver (METHOD §6–7, steps 3–7): observations in, world model out.

Pure: it is given what was seen — foosmen at known rod positions, the edge arcs for λ, the
image size, the layout, optionally a known f — and returns the world model with its
uncertainties and what could not be estimated. No I/O, no clock, no device interface:
:func:`foosworld.calibration.pipeline.calibrate` (rods driven to known encoder counts) and
:func:`foosworld.offline.track.track_video` (the rods' extremes in a video standing in for
the walls) build their observations each their own way and call the same solver.

1. λ from the edge arcs (eq. 6, :func:`~foosworld.calibration.distortion.combine_arcs`) —
   first, and on its own, because finding the foosmen (collinearity, cross-ratios) needs
   straight lines: the observations carry the lens solved.
2. Strokes, spacings and the rod-plane homography from cross-ratios over every position
   (eq. 10–14, :func:`~foosworld.calibration.sightings.fit_sightings`).
3. f and d_l from the (virtual) L and R rectangles (eq. 7–9, 15–16); f is said to be not
   observable rather than guessed silently.
4. The pose by SQPnP, the keeper's blob depth by invariant 6; optionally the joint
   refinement (METHOD §8, Beyond).
5. The blob depth from the centre spot (METHOD §8, Beyond), when the image shows it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from foosworld.calibration.distortion import DistortionEstimate
from foosworld.calibration.field import SpotDepth, find_centre_spot, with_blob_depth
from foosworld.calibration.focal import FocalEstimate, estimate_focal
from foosworld.calibration.pose import PoseEstimate, intrinsic_matrix, solve_pose
from foosworld.calibration.refine import MenObservations, RefineResult, RefineSettings, refine
from foosworld.calibration.sightings import (
    MIN_ALPHA_SPAN,
    SightingsFit,
    centred_keeper,
    fit_sightings,
    off_track,
)
from foosworld.calibration.vanishing import VanishingFocal, focal_from_vanishing_points, track_lines, x_lines
from foosworld.camera import PRINCIPAL_POINT_STD_FRAC, Camera, undistort_px
from foosworld.errors import CalibrationError
from foosworld.topology import DEFAULT_LAYOUT, Layout, TopologyRatios, controlled_slices
from foosworld.world import BLOB_DEPTH_OF_D_R, EncoderCalibration, WorldModel, default_blob_depth

LENS_MISFIT_MAX_PX = 5.0
"""Edges left this far from straight by the one-parameter division model (the arcs' λ trending
with their radius) make f's pixel-noise error bars untrustworthy: f is then a guess. Above what
the estimate gives for exact division lenses (0–2 px on the simulator's tables: edge blur and
localisation make a small trend of their own); a Brown–Conrady k1 = −0.2 lens gives 58 px."""

BALL_RADIUS_RANGE_DW = (0.019, 0.035)
"""The ball radii real tables have, in d_w: balls of 31-36 mm on tables 53-76 cm wide (the
foosmen's reach, METHOD §3). Invariant 8's "about a foosman's width" is the estimate; a width
outside this range comes from a figure whose blob is not as wide as the ball (a slim chest, a
man seen edge-on), and the first identification would then look for a ball half its size."""

DEFAULT_BALL_RADIUS_DW = float(np.sqrt(BALL_RADIUS_RANGE_DW[0] * BALL_RADIUS_RANGE_DW[1]))
"""The ball radius assumed when the foosmen's width cannot be measured (the middle of
:data:`BALL_RADIUS_RANGE_DW`, 1.8 cm on a 70 cm table); the ball's own first identification
replaces it."""


@dataclass(frozen=True)
class Sightings:
    """The controlled foosmen seen at M rod positions (all rods at the same α each time).

    ``alphas`` (M,); ``uv_px`` (M, 11, 2) *distorted* pixels, METHOD §3 order, NaN where a
    foosman was not found. ``partly_hidden`` (M, 11): blobs cut by a wall or a rod, left out
    everywhere. ``off_axis`` (M, 11): blobs whose centroid slid along the rod (cut by blanked
    scenery), left out of the cross-ratios and the keeper's stroke but kept for the pose.
    ``readmitted`` (M, 11): blobs against blanked scenery kept all the same, because their
    foosman was seen clear of it at fewer than two positions (None: none).
    """

    alphas: np.ndarray
    uv_px: np.ndarray
    partly_hidden: np.ndarray
    off_axis: np.ndarray
    readmitted: np.ndarray | None = None

    @staticmethod
    def all_seen(alphas: Sequence[float], uv_px: np.ndarray) -> Sightings:
        """Sightings with nothing known to be hidden (NaN rows still count as not found)."""
        uv = np.asarray(uv_px, float)
        none = np.zeros(uv.shape[:2], bool)
        return Sightings(np.asarray(alphas, float), uv, none, none.copy())


@dataclass(frozen=True)
class FoosmanWidth:
    """The midfield foosmen's width as seen: ``width_px`` (median minor axis of their blobs)
    where neighbours are ``spacing_px`` apart (undistorted). Invariant 8: ball ≈ foosman width."""

    width_px: float
    spacing_px: float


@dataclass(frozen=True)
class Observations:
    """Everything the solver is given.

    ``lens``: λ solved from the edge arcs (:func:`~foosworld.calibration.distortion.combine_arcs`),
    or None when it could not be (then λ = 0, and the caller says so). ``centre_image``: a
    BGR frame in which to look for the centre spot (None: keep the assumed blob depth).
    ``encoders``: the wall counts, if the rods were driven (None for a video).
    """

    sightings: Sightings
    lens: DistortionEstimate | None
    image_size_px: tuple[int, int]
    layout: Layout = DEFAULT_LAYOUT
    known_focal_px: float | None = None
    foosman_width: FoosmanWidth | None = None
    centre_image: np.ndarray | None = None
    encoders: EncoderCalibration | None = None


@dataclass(frozen=True)
class SolveSettings:
    """``noise_px``: least detection noise assumed for f's uncertainty; None: the rod-plane
    homography's own residual (at least 0.05 px), for sightings that average many frames.
    ``refine``: add the joint least-squares refinement (METHOD §8, Beyond).
    ``principal_point_std_frac``: how far (1 σ, a fraction of the image's width and height) the
    principal point may lie from the image centre that METHOD §4 assumes; f's error bars include
    what that moves f by (:func:`with_principal_point`). 0: the centre is known (the original's
    protocol, and the simulator's reference cameras)."""

    noise_px: float | None = 0.3
    refine: bool = False
    principal_point_std_frac: float = PRINCIPAL_POINT_STD_FRAC


@dataclass(frozen=True)
class Solution:
    """The world model and how it was found.

    ``not_estimated``: quantities the observations could not give (``"focal_px"``, ``"d_l"``);
    ``notes``: why, and what else a user should know.
    """

    world: WorldModel
    lens: DistortionEstimate | None
    fit: SightingsFit
    focal: FocalEstimate
    focal_used: str
    pose: PoseEstimate
    refined: RefineResult | None
    spot: SpotDepth | None
    n_used: int
    notes: tuple[str, ...]
    not_estimated: tuple[str, ...]
    vanishing: VanishingFocal | None = None

    @property
    def rms_px(self) -> float:
        return self.refined.rms_px if self.refined is not None else self.pose.rms_px


VANISHING_AGREE_SIGMA = 3.0
"""Eq. 9's f and the vanishing points' f further apart than this many of their combined
standard deviations: one of eq. 9's assumptions fails (eq. 12, or a foosman taken off its
rod), and eq. 9's error bars do not hold."""


def checked_by_vanishing_points(focal: FocalEstimate, vanishing: VanishingFocal) -> FocalEstimate:
    """Eq. 9's f, reported not observable when the vanishing points disagree with it.

    The two share the principal point (METHOD §4) but not eq. 12: eq. 9's rectangle is only a
    rectangle where the rods reach equally far, the vanishing points' lines are parallel in
    any case (:mod:`foosworld.calibration.vanishing`). Without a usable vanishing-point f
    (too few lines, too little perspective) eq. 9 stands as it is.
    """
    if not (np.isfinite(vanishing.f_px) and np.isfinite(vanishing.f_std_px)):
        return focal
    sigma = float(np.hypot(focal.f_std_px, vanishing.f_std_px))
    gap = abs(focal.f_px - vanishing.f_px)
    if gap <= VANISHING_AGREE_SIGMA * sigma:
        return focal
    return replace(
        focal,
        focal_observable=False,
        reason=f"the rod rectangles (eq. 9) give f = {focal.f_px:.0f} ± {focal.f_std_px:.0f} px, the "
        f"vanishing points of the rods and the table's sides "
        f"{vanishing.f_px:.0f} ± {vanishing.f_std_px:.0f} px "
        f"({gap / sigma:.1f} σ apart): the table's rods reach unequally far (eq. 12), or foosmen were "
        "taken off their rods",
    )


PRINCIPAL_POINT_MAX_REL_STD = 0.03
"""f with the principal point's share in its error bars is reported observable up to this
relative std (as eq. 9's own pixel-noise std, :func:`~foosworld.calibration.focal.estimate_focal`)."""


def with_principal_point(
    focal: FocalEstimate,
    uv_L: np.ndarray,
    uv_R: np.ndarray,
    pp: np.ndarray,
    pp_std_px: np.ndarray,
    layout: Layout,
) -> FocalEstimate:
    """Eq. 9's f with the principal point's uncertainty in its error bars.

    Eq. 7–9 (and the vanishing points alike) take the principal point at the image centre;
    a real camera's lies a few pixels to a few percent off it. Moving it by one σ in u and in
    v moves f by ``∂f/∂p·σ``: large where the table's X or Y vanishing point lies far out (a
    tilt mostly about one axis), small in views with strong perspective both ways. That share
    joins f's std in quadrature; f stays observable only if the total is within
    :data:`PRINCIPAL_POINT_MAX_REL_STD`.
    """
    shifts = []
    for d in ((pp_std_px[0], 0.0), (0.0, pp_std_px[1])):
        moved = estimate_focal(uv_L, uv_R, tuple(pp + np.array(d)), layout=layout, n_samples=40)
        shifts.append(moved.f_px - focal.f_px if np.isfinite(moved.f_px) else np.inf)
    share = math.hypot(shifts[0], shifts[1])
    total = float(np.hypot(focal.f_std_px, share))
    if total <= PRINCIPAL_POINT_MAX_REL_STD * focal.f_px:
        return replace(focal, f_std_px=total)
    return replace(
        focal,
        f_std_px=total,
        focal_observable=False,
        reason=f"f = {focal.f_px:.0f} ± {total:.0f} px ({total / focal.f_px:.1%} > "
        f"{PRINCIPAL_POINT_MAX_REL_STD:.0%}): a principal point {pp_std_px[0]:.0f} px / "
        f"{pp_std_px[1]:.0f} px off the image centre (METHOD §4 assumes it there) moves f by "
        f"{share:.0f} px in this view; give the focal length if known, or tilt the camera so "
        "the table shows perspective in both directions",
    )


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


def ball_radius_guess(width: FoosmanWidth | None, ratios: TopologyRatios) -> float:
    """Ball radius in d_w from the foosmen's width (invariant 8: ball ≈ foosman width).

    The midfield men are δ_m apart, so their spacing in pixels gives the scale there; the
    result is kept within the radii of real balls (:data:`BALL_RADIUS_RANGE_DW`). Refined
    later by the ball's own first identification.
    """
    if width is None:
        return DEFAULT_BALL_RADIUS_DW
    px_per_dw = width.spacing_px / ratios.delta_m
    lo, hi = BALL_RADIUS_RANGE_DW
    return float(np.clip(0.5 * width.width_px / px_per_dw, lo, min(hi, 0.9 * ratios.d_h)))


def _man_name(layout: Layout, row: int) -> str:
    """``"defence man 2"`` for row ``row`` of the controlled foosmen (METHOD §3 order, 1-based)."""
    start = 0
    for rod in layout.controlled:
        if row < start + rod.n_men:
            return rod.role if rod.n_men == 1 else f"{rod.role} man {row - start + 1}"
        start += rod.n_men
    raise IndexError(row)


def keeper_row(layout: Layout) -> int | None:
    """Row of the (single-man) keeper among the controlled foosmen, if the layout has one."""
    row = 0
    for rod in layout.controlled:
        if rod.role == "keeper" and rod.n_men == 1:
            return row
        row += rod.n_men
    return None


MAX_RMS_OF_SPACING = 0.25
"""A pose that misses the foosmen by more than this share of their image spacing (RMS against
the median gap between neighbours on a rod, in the L and R images) does not describe one table:
the blobs taken for foosmen were not all foosmen."""


def _check_fit(rms_px: float, fit: SightingsFit, layout: Layout) -> None:
    """Refuse a model whose reprojection shows the identification was wrong (METHOD §2: a table
    that breaks an invariant gets a clear error, never a silently wrong model)."""
    sl = controlled_slices(layout)
    gaps = []
    for rod in layout.controlled:
        if rod.n_men > 1:
            for uv in (fit.uv_L_px, fit.uv_R_px):
                gaps.append(np.linalg.norm(np.diff(uv[sl[rod.role]], axis=0), axis=1))
    spacing = float(np.median(np.concatenate(gaps))) if gaps else np.inf
    if rms_px > MAX_RMS_OF_SPACING * spacing:
        raise CalibrationError(
            f"the foosmen found do not fit one table: the pose misses them by {rms_px:.0f} px on average, "
            f"{rms_px / spacing:.0%} of the men's spacing in the image ({spacing:.0f} px); the blobs taken "
            "for foosmen were not all foosmen (the other team's colour close to ours, or the ball's?): "
            "give the team colour (--team-color #RRGGBB), or light the table so the two teams look different"
        )


def solve(obs: Observations, settings: SolveSettings | None = None) -> Solution:
    """The world model from observations (METHOD §7, part 1, steps 3–7).

    Raises
    ------
    CalibrationError
        With what was seen and what to change (too few sightings, no table length).
    """
    cfg = settings or SolveSettings()
    layout = obs.layout
    W, H = obs.image_size_px
    pp = np.array([W / 2.0, H / 2.0])  # METHOD §4: principal point at the image centre
    lam = obs.lens.lam if obs.lens is not None else 0.0
    s = obs.sightings
    alphas = np.asarray(s.alphas, float)
    if not (np.any(alphas == 0.0) and np.any(alphas == 1.0)):
        raise CalibrationError("calibration needs the foosmen at the L (α = 0) and R (α = 1) positions")
    uv_all = np.asarray(s.uv_px, float)
    hidden = ~np.all(np.isfinite(uv_all), axis=-1) | np.asarray(s.partly_hidden, bool)
    off_axis = np.asarray(s.off_axis, bool)
    uv_und = undistort_px(uv_all, lam, pp)
    notes: list[str] = []
    not_estimated: list[str] = []
    if hidden.any():
        notes.append(
            f"{int(hidden.sum())} partly hidden foosman sightings (at a wall, behind a rod) left out"
        )
    if s.readmitted is not None and s.readmitted.any():
        rows = sorted({_man_name(layout, int(j)) for j in np.flatnonzero(s.readmitted.any(axis=0))})
        notes.append(
            f"{int(s.readmitted.sum())} sightings beside scenery of the team's colour kept "
            f"({', '.join(rows)}): seen clear of it at fewer than two positions, and whole there "
            "(their blob as large as anywhere); the ratios of their rods may be off by a few "
            "thousandths of d_w"
        )
    stray = off_track(alphas, uv_und, hidden | off_axis, layout)
    if stray.any():
        hidden = hidden | stray
        rows = sorted({_man_name(layout, int(j)) for j in np.flatnonzero(stray.any(axis=0))})
        notes.append(
            f"{int(stray.sum())} foosman sightings off their foosman's track left out ({', '.join(rows)}): "
            "another blob of the team colour was taken for it there (a bumper, a handle, a hand?)"
        )

    # ratios from cross-ratios over every position (eq. 10–14, Beyond) -------------------
    fit = fit_sightings(alphas, uv_und, hidden | off_axis, layout)
    for rod in layout.controlled:
        span = fit.spans[rod.role]
        if rod.n_men > 1 and span < MIN_ALPHA_SPAN:
            notes.append(
                f"the {rod.role} rod's cross-ratios come from positions only {span:.2f} apart in α (its men "
                "were hidden further out): its stroke and spacing are less certain"
            )

    # f and d_l (eq. 7–9, 15–16) on the virtual L/R images --------------------------------
    # Real L/R sightings where fully visible; the homography's prediction where hidden.
    i_L, i_R = int(np.flatnonzero(alphas == 0.0)[0]), int(np.flatnonzero(alphas == 1.0)[0])
    uv_L = np.where(hidden[i_L][:, None], fit.uv_L_px, uv_und[i_L])
    uv_R = np.where(hidden[i_R][:, None], fit.uv_R_px, uv_und[i_R])
    noise_px = cfg.noise_px if cfg.noise_px is not None else max(0.05, float(fit.rms_px))
    known = obs.known_focal_px
    focal = estimate_focal(uv_L, uv_R, tuple(pp), layout=layout, noise_px=noise_px, known_focal_px=known)
    misfit = obs.lens.misfit_px if obs.lens is not None else 0.0
    if misfit > LENS_MISFIT_MAX_PX and focal.focal_observable and known is None:
        # f's error bars describe pixel noise in a division-model image; with edges this far
        # from straight they are not trustworthy: never report such an f as observable
        focal = replace(
            focal,
            focal_observable=False,
            reason=f"the lens does not follow the one-parameter division model (eq. 4–5): the edge arcs' "
            f"λ changes with their distance from the image centre, and one λ leaves edges up to "
            f"{misfit:.0f} px from straight (a strong wide-angle or fisheye lens), so f = "
            f"{focal.f_px:.0f} px is only a guess",
        )
    vanishing = None
    if focal.focal_observable and known is None and obs.centre_image is not None:
        vanishing = focal_from_vanishing_points(
            x_lines(obs.centre_image, lam, pp, fit.homography),
            track_lines(uv_und, hidden | off_axis),
            (W, H),
        )
        focal = checked_by_vanishing_points(focal, vanishing)
    if focal.focal_observable and known is None and cfg.principal_point_std_frac > 0:
        pp_std = cfg.principal_point_std_frac * np.array([W, H], float)
        focal = with_principal_point(focal, uv_L, uv_R, pp, pp_std, layout)
    f_px, focal_used = focal_to_use(focal, known, W, H)
    if focal_used.startswith("unobservable"):
        if not focal.d_l_observable and np.isfinite(focal.f_px):
            # eq. 16 with the best (if uncertain) f beats the image aspect of a tilted view
            again = estimate_focal(
                uv_L, uv_R, tuple(pp), layout=layout, noise_px=noise_px, known_focal_px=f_px
            )
            focal = replace(focal, d_l=again.d_l)
        not_estimated.append("focal_px")
        notes.append(
            f"focal length not estimated ({focal.reason}); using {f_px:.0f} px for the pose only: ball "
            "positions are then exact on the rod plane and off by the parallax of the ball's height "
            "above it. Give the focal length if known, or tilt the camera so the table shows "
            "perspective in both directions."
        )
    d_l = float(focal.d_l)
    if not np.isfinite(d_l):
        raise CalibrationError("could not estimate the table length d_l/d_w from the rods' L/R positions")
    if not focal.d_l_observable:
        not_estimated.append("d_l")
        notes.append(
            f"d_l/d_w = {d_l:.3f} depends on the focal length that could not be estimated (eq. 16): "
            "ball X may be scaled by its error"
        )
    K = intrinsic_matrix(f_px, pp)
    ratios = fit.ratios(d_l, layout)

    # extrinsics by SQPnP over every observation; the keeper by invariant 6 ---------------
    cam0 = Camera(f_px, (float(pp[0]), float(pp[1])), lam, image_size_px=(W, H))
    r_ball = ball_radius_guess(obs.foosman_width, ratios)
    z_blob = default_blob_depth(ratios)
    roles = [r.role for r in layout.controlled]

    def xyz_of(r: TopologyRatios) -> np.ndarray:
        w = WorldModel(cam0, r, r_ball, layout, blob_depth_dw=z_blob)
        return np.vstack([w.foosmen_xyz(dict.fromkeys(roles, float(a))) for a in alphas])

    xyz = xyz_of(ratios)
    n = layout.n_controlled_men
    seen = ~hidden.reshape(-1)
    uv = uv_und.reshape(-1, 2)
    k = keeper_row(layout)
    if k is not None:
        # the keeper's depth may differ from the others': fix it by invariant 6, then PnP
        others = seen & (np.arange(len(seen)) % n != k)
        pose = solve_pose(xyz[others], uv[others], K)
        vis = ~(hidden | off_axis)[:, k]
        keeper = centred_keeper(
            K, pose.rvec, pose.tvec, alphas[vis], uv_und[vis, k], z_blob, 0.5 * ratios.d_r
        )
        if keeper is not None:
            ratios = replace(ratios, s_k=keeper[0], delta_k=keeper[1])
            xyz = xyz_of(ratios)
        else:
            notes.append("no blob depth centres the keeper's stroke (invariant 6); check the keeper")
    pose = solve_pose(xyz[seen], uv[seen], K)
    _check_fit(pose.rms_px, fit, layout)
    camera, refined = cam0.with_pose(pose.rvec, pose.tvec), None
    if cfg.refine:
        men = MenObservations(
            alphas=np.repeat(alphas[:, None], len(layout.controlled), axis=1),
            uv_px=np.where(hidden[..., None], np.nan, uv_all),
        )
        rs = RefineSettings(
            fix_focal=focal_used != "estimated",
            fix_lam=True,
            blob_z_over_dr=BLOB_DEPTH_OF_D_R,
            loss="soft_l1",
            noise_px=noise_px,
        )
        refined = refine(camera, ratios, men, settings=rs, layout=layout)
        if refined.success:
            camera, ratios = refined.camera, refined.ratios
            notes.extend(refined.notes)
        else:
            notes.append("joint refinement did not converge; keeping the closed-form estimates")
    world = WorldModel(
        camera, ratios, r_ball, layout, obs.encoders, focal.focal_observable, default_blob_depth(ratios)
    )

    # where the blobs really are: the centre spot, off the rod plane (METHOD §8, Beyond) ----
    spot = None
    if obs.centre_image is not None:
        spot = find_centre_spot(obs.centre_image, world)
        if spot.blob_depth_dw is not None:
            world = with_blob_depth(world, spot.blob_depth_dw)
        else:
            notes.append(
                f"{spot.reason}; assuming foosman blobs {BLOB_DEPTH_OF_D_R:g} d_r below the rods "
                "(ball positions may be off by a few mm in oblique views)"
            )
    return Solution(
        world,
        obs.lens,
        fit,
        focal,
        focal_used,
        pose,
        refined,
        spot,
        int(seen.sum()),
        tuple(notes),
        tuple(dict.fromkeys(not_estimated)),
        vanishing,
    )
