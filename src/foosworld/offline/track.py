"""Track the ball in a recorded video of any table, in table coordinates (issue #6, item 5).

No motors, no encoders: only the video. The sequence follows METHOD §7.1 with the
encoder sweep replaced by what play itself shows:

1. λ from curved straight edges over a few frames (eq. 6).
2. Team colours by motion, kept if their blobs hold the rod layout (:mod:`.teams`).
3. Foosmen of both teams in every frame by the invariants (METHOD §5); where that
   fails, by colour near their last positions (:class:`FoosmenTracker`).
4. Every controlled rod's extremes over the video stand in for the L and R images
   (:mod:`.walls`), checked by the wall-line invariant.
5. Ratios from cross-ratios (eq. 10–14) and the rod-plane homography
   (:func:`fit_sightings`); f and d_l from the L/R rectangles (eq. 7–9, 15–16), f
   reported *not estimated* when the view has too little perspective; pose by SQPnP
   (keeper depth by invariant 6); blob depth from the centre spot (METHOD §8, Beyond).
6. The ball: first by shape, then tracked by colour in ROIs (METHOD §5); each seen
   centre back-projected onto the ball plane (eq. 18–21).

What a video cannot give is said, not guessed: ``TrackResult.not_estimated`` names it
and ``notes`` says why.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from foosworld.calibration.distortion import DistortionEstimate, estimate_distortion
from foosworld.calibration.focal import FocalEstimate
from foosworld.calibration.pipeline import foosman_width
from foosworld.calibration.solve import Observations, Sightings, SolveSettings, solve
from foosworld.camera import distort_px, undistort_px
from foosworld.errors import CalibrationError
from foosworld.interfaces import Frame
from foosworld.offline.scene import Scene, analyse_scene
from foosworld.offline.segmodel import (
    SegmentModel,
    SegmentView,
    controlled_in_y_order,
    segment_model,
    segment_view,
)
from foosworld.offline.teams import Team, Teams, find_teams
from foosworld.offline.video import VideoError, VideoFrames
from foosworld.offline.walls import RodExtremes, WallCheck, check_walls, rod_extremes, usable_sightings
from foosworld.progress import Progress
from foosworld.topology import (
    DEFAULT_LAYOUT,
    ROLE_KEYS,
    Layout,
    TableLayoutError,
    controlled_slices,
)
from foosworld.vision.ball.identify import (
    BallIdentification,
    BallIdentificationError,
    centre_markings_px,
)
from foosworld.vision.ball.measure import full_frame_search
from foosworld.vision.ball.tracker import BallObservation, BallState, BallTracker, BallTrackerConfig
from foosworld.vision.blobs import detect_colour_blobs
from foosworld.vision.first_ball import find_ball
from foosworld.vision.foosmen import FoosmenIdentification, identify_foosmen
from foosworld.vision.motion import median_background
from foosworld.vision.scenery import blank
from foosworld.vision.tracking import FoosmenTracker
from foosworld.world import WorldModel


@dataclass(frozen=True)
class TrackSettings:
    """What ``track_video`` may assume.

    ``team_colour``: '#rrggbb' of the controlled team, or None (find both by motion).
    ``controlled_side``: image side (left/right/top/bottom) of the goal our team defends.
    ``focal_px``: a known focal length (else estimated, or reported not estimated).
    ``wall_tolerance``: largest distance (in the rod's foosman spacings) of a rod's
    extreme from the other rods' wall line before its stroke counts as not estimated.
    """

    team_colour: str | None = None
    controlled_side: str | None = None
    layout: Layout = field(default_factory=lambda: DEFAULT_LAYOUT)
    focal_px: float | None = None
    fps: float | None = None
    sample_frames: int = 20
    distortion_frames: int = 4
    ball_search_every: int = 5  # frames between shape searches until the ball is first found
    wall_tolerance: float = 0.12
    find_ball: bool = True  # the rods-first ball search of real footage (offline/realball.py)


@dataclass(frozen=True)
class FrameTrack:
    """One frame's result. Pixels distorted (as in the video); NaN rows: foosman not found.

    ``controlled_px``/``opponent_px``: (11, 2) METHOD §3 order (opponent: its own order).
    ``identified``: our 11 were found by the invariants in this frame (else tracked by colour).
    ``ball_px``/``ball_xy_dw``: the ball's centre when seen in this frame, else None.
    ``alphas``: our rods' α estimated from the foosmen (None where a rod was not seen).
    ``teams_found`` (0–2), ``in_view`` (the whole field in the picture), ``segment``: from
    the rods-first reading of the frame (:mod:`.scene`).
    """

    index: int
    time_s: float
    controlled_px: np.ndarray
    opponent_px: np.ndarray | None
    identified: bool
    rods_found: int
    ball: BallObservation | None
    ball_px: np.ndarray | None
    ball_xy_dw: np.ndarray | None
    alphas: dict[str, float | None]
    teams_found: int = 0
    in_view: bool = False
    segment: int = 0
    view: SegmentView | None = None  # the segment's rods, field and top view, for drawing


@dataclass(frozen=True)
class TrackResult:
    """The model a video allowed, the per-frame track, and what could not be estimated."""

    video: str
    image_size_px: tuple[int, int]
    fps: float
    lam: float
    lam_std: float | None
    teams: Teams | None
    focal: FocalEstimate | None
    focal_used: str
    world: WorldModel | None
    extremes: dict[str, RodExtremes]
    walls: WallCheck | None
    frames: tuple[FrameTrack, ...]
    not_estimated: tuple[str, ...]
    notes: tuple[str, ...]
    timing_s: dict[str, float]
    scene: Scene | None = None
    model_reason: str | None = None
    segment_models: dict[int, SegmentModel] = field(default_factory=dict)

    @property
    def rods_found(self) -> int:
        """Rods (both teams) whose foosmen were found in at least half of the frames.

        Without a model from the walls: the rod lines found in at least half of the frames.
        """
        n = len(self.frames)
        if self.world is None:
            return int(np.median([f.rods_found for f in self.frames])) if n else 0
        per_rod = np.zeros(2 * len(self.world.layout.controlled), int)
        for f in self.frames:
            per_rod += _rods_seen(f, self.world.layout)
        return int(np.sum(per_rod >= 0.5 * n))

    def to_json(self) -> dict[str, Any]:
        out = self._no_model_json()
        if self.world is not None:
            out.update(self._model_fields())
        out["segments"] = _segments_json(self)
        return out

    def _no_model_json(self) -> dict[str, Any]:
        """Every key of the result, with what depends on a world model left empty."""
        seg_hex = next((s.team_hex for s in self.scene.segments if s.in_view), None) if self.scene else None
        return {
            "video": self.video,
            "image_size_px": list(self.image_size_px),
            "fps": self.fps,
            "lambda": self.lam,
            "lambda_std": self.lam_std,
            "rods_found": self.rods_found,
            "controlled_color": seg_hex[0] if seg_hex else None,
            "opponent_color": seg_hex[1] if seg_hex else None,
            "controlled_side": None,
            "focal_px": None,
            "focal_used": self.focal_used,
            "ratios": None,
            "ball_radius_dw": None,
            "rvec": None,
            "tvec": None,
            "walls": {},
            "frames": [_frame_json(f) for f in self.frames],
            "not_estimated": list(self.not_estimated),
            "notes": list(self.notes),
            "timing_s": self.timing_s,
        }

    def _model_fields(self) -> dict[str, Any]:
        """The keys a world model fills (teams, camera, ratios, walls)."""
        assert self.world is not None and self.teams is not None and self.walls is not None
        cam = self.world.camera
        return {
            "controlled_color": self.teams.controlled.hex,
            "opponent_color": self.teams.opponent.hex if self.teams.opponent else None,
            "controlled_side": self.teams.controlled_side,
            "focal_px": float(cam.focal_px) if "focal_px" not in self.not_estimated else None,
            "ratios": self.world.ratios.as_dict(),
            "ball_radius_dw": self.world.ball_radius_dw,
            "rvec": cam.rvec.tolist(),
            "tvec": cam.tvec.tolist(),
            "walls": {
                role: {
                    "frames_L": e.frames_L.tolist(),
                    "frames_R": e.frames_R.tolist(),
                    "offset_L_spacings": _num(self.walls.offset_L.get(role)),
                    "offset_R_spacings": _num(self.walls.offset_R.get(role)),
                }
                for role, e in self.extremes.items()
            },
        }


def _frame_json(f: FrameTrack) -> dict[str, Any]:
    return {
        "index": f.index,
        "time_s": f.time_s,
        "ball_px": None if f.ball_px is None else [float(v) for v in f.ball_px],
        "ball_xy_dw": None if f.ball_xy_dw is None else [float(v) for v in f.ball_xy_dw],
        "ball_state": None if f.ball is None else str(f.ball.state),
        "rods_found": f.rods_found,
        "teams_found": f.teams_found,
        "in_view": f.in_view,
        "segment": f.segment,
        "foosmen_identified": f.identified,
        "alphas": {k: _num(v) for k, v in f.alphas.items()},
    }


def _segments_json(res: TrackResult) -> list[dict[str, Any]]:
    """Each stable shot: its λ, what the rods-first reading found, its model or why not."""
    if res.scene is None:
        return []
    single = len(res.scene.segments) == 1
    out = []
    for s in res.scene.segments:
        entry: dict[str, Any] = {
            "index": s.index,
            "frames": [s.start, s.stop],
            "in_view": s.in_view,
            "reason": s.reason,
            "lambda": s.lam,
            "lambda_std": s.lam_std,
            "lambda_source": s.lam_note,
            "team_colors": list(s.team_hex) if s.team_hex else None,
            "self_check": s.self_check(),
        }
        model = res.segment_models.get(s.index)
        if model is not None:
            entry.update(model.to_json())
            if model.ratios is None:
                entry["not_estimated"].setdefault("ratios", "no rod reached both its walls in this segment")
        elif res.world is not None and single:
            r = res.world.ratios.as_dict()
            entry.update(
                ratios=r,
                d_l=None if "d_l" in res.not_estimated else r.get("d_l"),
                rvec=res.world.camera.rvec.tolist(),
                tvec=res.world.camera.tvec.tolist(),
                model_source="the colour-by-motion pass (the rods-first reading did not verify this segment)",
                not_estimated=dict.fromkeys(res.not_estimated, "see notes"),
            )
        else:
            why = (
                "the whole field is not in the picture in this segment"
                if not s.in_view
                else res.model_reason or "no model from the walls in this segment"
            )
            entry.update(
                ratios=None,
                d_l=None,
                rvec=None,
                tvec=None,
                not_estimated={k: why for k in ("ratios", "d_l", "pose", "focal_px")},
            )
        out.append(entry)
    return out


def _num(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def _rods_seen(f: FrameTrack, layout: Layout) -> np.ndarray:
    """(8,) 1 where all of a rod's men were found: our rods, then the opponent's."""
    out = []
    for px in (f.controlled_px, f.opponent_px):
        for sl in controlled_slices(layout).values():
            out.append(int(px is not None and bool(np.all(np.isfinite(px[sl])))))
    return np.array(out)


# ---------------------------------------------------------------------------------------
# foosmen in every frame


@dataclass
class _TeamPass:
    """Per-frame foosmen of one team while the video is read."""

    team: Team
    layout: Layout
    undistort: Callable[[np.ndarray], np.ndarray]
    uv: list[np.ndarray] = field(default_factory=list)
    area: list[np.ndarray] = field(default_factory=list)
    identified: list[bool] = field(default_factory=list)
    first: FoosmenIdentification | None = None
    first_image: np.ndarray | None = None

    def add(self, index: int, image: np.ndarray, t_s: float) -> None:
        n = self.layout.n_controlled_men
        img = blank(image, self.team.static_mask)
        blobs = detect_colour_blobs(img, self.team.colour)
        uv, area, ok = np.full((n, 2), np.nan), np.full(n, np.nan), False
        try:
            ident = identify_foosmen(blobs.uv_px, undistort=self.undistort, layout=self.layout)
            if self.first is None:
                self.first, self.first_image = ident, image
            else:  # one order of the men along Y for the whole video (METHOD §5 mirror)
                ident = ident.with_y_direction(self.first.y_direction_px)
            uv, area, ok = ident.uv_px, blobs.area_px[ident.candidate_index], True
        except TableLayoutError:
            prev = next((p for p in reversed(self.uv) if np.all(np.isfinite(p))), None)
            if prev is not None:
                res = FoosmenTracker(self.team.colour, prev).update(
                    Frame(img, t_s, (0, 0, img.shape[1], img.shape[0]), index)
                )
                uv, area = res.uv_px, res.area_px
        self.uv.append(uv)
        self.area.append(area)
        self.identified.append(ok)


def _opponent_wall_points(
    tp: _TeamPass | None, undistort: Callable[[np.ndarray], np.ndarray], layout: Layout
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The opponent's multi-man rods at their walls, on our lines Y = 0 and Y = d_w.

    The opponent faces the other way, so its first man at its α = 0 wall is on our
    Y = d_w line and its last man at α = 1 on our Y = 0 line.
    """
    if tp is None or tp.first is None:
        return None, None
    uv = np.stack(tp.uv)
    und = undistort(uv.reshape(-1, 2)).reshape(uv.shape)
    ydirs = {r.role: tp.first.y_direction_px[r.role] for r in layout.controlled}
    ext = rod_extremes(und, usable_sightings(und, np.stack(tp.area), layout), ydirs, layout)
    multi = [r.role for r in layout.controlled if r.n_men >= 2 and r.role in ext]
    if not multi:
        return None, None
    return np.array([ext[r].uv_R_px[-1] for r in multi]), np.array([ext[r].uv_L_px[0] for r in multi])


# ---------------------------------------------------------------------------------------
# the model from the walls


@dataclass(frozen=True)
class WallModel:
    """The solver's answer for a video: the model, and what it could not estimate and why."""

    world: WorldModel
    focal: FocalEstimate
    focal_used: str
    notes: tuple[str, ...]
    not_estimated: tuple[str, ...]


def _world_from_walls(
    extremes: dict[str, RodExtremes],
    teams: Teams,
    ident: FoosmenIdentification,
    image: np.ndarray,
    lens: DistortionEstimate | None,
    size: tuple[int, int],
    cfg: TrackSettings,
) -> WallModel:
    """The rods' extremes as the L and R positions, through calibration's solver (METHOD §6–7)."""
    layout = cfg.layout
    W, H = size
    pp = np.array([W / 2.0, H / 2.0])  # METHOD §4
    lam = lens.lam if lens is not None else 0.0
    sl = controlled_slices(layout)
    missing = [r.role for r in layout.controlled if r.role not in extremes]
    if missing:
        raise CalibrationError(
            f"the {', '.join(missing)} rod(s) were never seen whole and upright: no wall positions, no model"
        )
    n = layout.n_controlled_men
    uv_L, uv_R = np.zeros((n, 2)), np.zeros((n, 2))
    for role, e in extremes.items():
        uv_L[sl[role]], uv_R[sl[role]] = e.uv_L_px, e.uv_R_px
    # the extremes are undistorted (they average many frames); the solver takes what the
    # camera saw
    seen_px = distort_px(np.stack([uv_L, uv_R]), lam, pp)
    obs = Observations(
        Sightings.all_seen([0.0, 1.0], seen_px),
        lens,
        (W, H),
        layout,
        cfg.focal_px,
        foosman_width(ident, lambda uv: undistort_px(uv, lam, pp), teams.controlled.colour, image),
        image,
    )
    # The wall positions average many frames, so pixel noise is what the homography leaves.
    sol = solve(obs, SolveSettings(noise_px=None))
    notes = (*sol.notes, f"pose: reprojection {sol.pose.rms_px:.2f} px over the {2 * n} wall sightings")
    return WallModel(sol.world, sol.focal, sol.focal_used, notes, sol.not_estimated)


# ---------------------------------------------------------------------------------------
# the ball


def find_ball_in(image: np.ndarray, world: WorldModel, teams: Teams) -> tuple[BallIdentification, WorldModel]:
    """First identification of the ball by shape (METHOD §5) and its radius in d_w.

    :func:`foosworld.vision.first_ball.find_ball`, with both teams' colours excluded.
    """
    exclude = [t.colour for t in (teams.controlled, teams.opponent) if t is not None]
    return find_ball(image, world, centre_markings_px(world.camera, world.ratios), exclude)


def _alphas(world: WorldModel, uv_px: np.ndarray) -> dict[str, float | None]:
    """Each controlled rod's α from its men's pixels (11, 2): Y on the blob plane, then §3."""
    out: dict[str, float | None] = {}
    r = world.ratios
    for rod in world.layout.controlled:
        p = uv_px[controlled_slices(world.layout)[rod.role]]
        if not np.all(np.isfinite(p)):
            out[rod.role] = None
            continue
        y = world.camera.backproject_to_plane(p, world.blob_z_dw)[:, 1]
        s, d = r.stroke(rod.role), r.spacing(rod.role)
        y0 = y - (d * np.arange(rod.n_men) if rod.n_men > 1 else d)
        out[rod.role] = float(np.mean(y0) / s)
    return out


def static_markings(
    background: np.ndarray, ball_colour: object, radius_px: float, world: WorldModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin, still things of the ball's colour (field lines, rods) and the field's colour.

    A ball on a field line merges with it, and at video frame rates the tracker's region of
    interest is wide enough to slide onto the line. Lines are thinner than the ball
    (invariant 8 makes the ball about a foosman wide): a morphological opening with a disc
    of the ball's size removes them from the ball-colour mask of the median background and
    keeps round, ball-sized marks (the centre spot, which the tracker already treats as a
    distractor). The rods, a rod's width about the model's rod axes, count as still too
    wherever the frame shows them (foosmen slide along them, so the median background
    does not always show the steel). Returns (lines (H, W) bool, rods (H, W) bool, field
    BGR (3,) uint8).
    """
    import cv2

    m = ball_colour.mask(background)  # type: ignore[attr-defined]
    k = max(3, int(round(1.4 * radius_px)) | 1)
    opened = cv2.morphologyEx(m, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    lines = cv2.dilate(cv2.subtract(m, opened), np.ones((3, 3), np.uint8)) > 0
    rods = np.zeros(background.shape[:2], np.uint8)
    ys = np.linspace(-0.1, 1.1, 40)
    for i in range(world.layout.n_rods):  # the rods (Z = 0): bright steel looks like a white ball
        axis = np.column_stack([np.full(len(ys), i * world.ratios.d_r), ys, np.zeros(len(ys))])
        pts = world.camera.project(axis)
        pts = pts[np.all(np.isfinite(pts), axis=1)].astype(np.int32)
        if len(pts) > 1:
            cv2.polylines(rods, [pts], False, 1, max(3, int(round(1.4 * radius_px))))
    inside = np.zeros(background.shape[:2], np.uint8)
    cv2.fillConvexPoly(inside, world.field_corners_px().astype(np.int32), 1)
    sel = (inside > 0) & ~lines & (rods == 0) & (m == 0)
    field_bgr = np.median(background[sel], axis=0).astype(np.uint8) if sel.any() else np.zeros(3, np.uint8)
    return lines, rods > 0, field_bgr


def _erase(
    image: np.ndarray, background: np.ndarray, lines: np.ndarray, rods: np.ndarray, field_bgr: np.ndarray
) -> np.ndarray:
    """The image with still line pixels (as in the background) and the rods painted in the field's colour."""
    import cv2

    still = cv2.absdiff(image, background).max(axis=2) < 40
    sel = (lines & still) | rods
    if not sel.any():
        return image
    out = image.copy()
    out[sel] = field_bgr
    return out


# ---------------------------------------------------------------------------------------
# the whole thing


def track_video(
    source: str | Path | Sequence[np.ndarray],
    settings: TrackSettings | None = None,
    progress: Progress | None = None,
    on_frame: Callable[[np.ndarray, FrameTrack, WorldModel | None], None] | None = None,
) -> TrackResult:
    """Estimate what the invariants allow from a video and track the ball in every frame.

    Parameters
    ----------
    source : a video file, or BGR frames (H, W, 3) uint8 in memory.
    on_frame : called with (image, frame result, world model) for every frame of the
        last pass, in order (e.g. to write an annotated video).

    Raises
    ------
    VideoError, TableLayoutError, CalibrationError
        With what was seen and what to try.
    """
    cfg = settings or TrackSettings()
    say = progress or (lambda m: None)
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    video = VideoFrames(source, cfg.fps)
    n_frames = len(video)
    if n_frames < 3:
        raise VideoError(f"{video.name} has {n_frames} frame(s); a few seconds of play are needed")
    W, H = video.image_size_px
    say(f"{video.name}: {n_frames} frames of {W}×{H} px at {video.fps:g} fps")
    res = _track(video, cfg, say, on_frame, timing, t0, n_frames)
    if video.ends_early is None:  # known after the first full pass
        return res
    say(video.ends_early)
    return replace(res, notes=(video.ends_early, *res.notes))


def _track(
    video: VideoFrames,
    cfg: TrackSettings,
    say: Progress,
    on_frame: Callable[[np.ndarray, FrameTrack, WorldModel | None], None] | None,
    timing: dict[str, float],
    t0: float,
    n_frames: int,
) -> TrackResult:
    """:func:`track_video` once the video is open: scene, then the models it allows."""
    say("scene: camera motion → stable segments; rods as 8 equally spaced lines; field; teams by the layout")
    scene = analyse_scene(video, n_frames, say, find_ball=cfg.find_ball)
    timing["scene"] = time.perf_counter() - t0
    if not any(s.rods_found == 8 for s in scene.segments) and not any(s.in_view for s in scene.segments):
        best = max(s.rods_found for s in scene.segments)
        say(f"scene: no football table found ({best} of 8 rods at most)")
    verified = [s for s in scene.segments if s.in_view and s.teams is not None]
    if verified and cfg.team_colour is None:
        # the rods-first reading found both teams by the layout: the colour-by-motion search
        # (which people's motion and resting rods defeat) is not needed
        say(f"teams: both found by the layout on the rods in {len(verified)} segment(s); per-segment models")
        t1 = time.perf_counter()
        models = {
            s.index: segment_model(scene, s, cfg.layout, cfg.wall_tolerance, cfg.focal_px) for s in verified
        }
        timing["models"] = time.perf_counter() - t1
        for m in models.values():
            done = [k for k in ("d_l", "pose") if k not in m.not_estimated]
            say(f"model: segment {m.index}: {', '.join(done) or 'no d_l or pose'} estimated")
        reason = "per-segment models from the rods-first reading: see segments"
        return _track_without_model(video, cfg, scene, timing, t0, reason, on_frame, models)
    if len(scene.segments) > 1:
        # one model from the walls needs one camera: per-segment models are not built yet
        reason = (
            f"the camera moved ({len(scene.segments)} segments): a model from the rods' wall "
            "positions needs one still camera, and per-segment models are not built yet"
        )
        say(f"model: not estimated ({reason})")
        return _track_without_model(video, cfg, scene, timing, t0, reason, on_frame)
    try:
        return _track_with_model(video, cfg, say, on_frame, scene, timing, t0)
    except (TableLayoutError, CalibrationError) as exc:
        say(f"model: not estimated ({exc})")
        return _track_without_model(video, cfg, scene, timing, t0, str(exc), on_frame)


def _scene_fields(scene: Scene, i: int) -> dict[str, Any]:
    fs = scene.frames[i]
    return {"teams_found": fs.teams_found, "in_view": fs.in_view, "segment": fs.segment}


def _track_without_model(
    video: VideoFrames,
    cfg: TrackSettings,
    scene: Scene,
    timing: dict[str, float],
    t0: float,
    reason: str,
    on_frame: Callable[[np.ndarray, FrameTrack, WorldModel | None], None] | None,
    models: dict[int, SegmentModel] | None = None,
) -> TrackResult:
    """What the rods-first reading gives: rods, teams, view, ball; per segment a model where
    its rods reached their walls (:mod:`.segmodel`), else none."""
    n = cfg.layout.n_controlled_men
    models = models or {}
    views = {s.index: segment_view(scene, s) for s in scene.segments}
    frames = []
    for fs in scene.frames:
        men = fs.men_px
        model = models.get(fs.segment)
        world = model.world if model is not None else None
        ours = men[0] if men is not None else np.full((n, 2), np.nan)
        alphas: dict[str, float | None] = {r.role: None for r in cfg.layout.controlled}
        ball_xy = None
        if world is not None and model is not None and men is not None:
            ours = controlled_in_y_order(ours, model, cfg.layout)
            alphas = _alphas(world, ours)
            if fs.ball_px is not None:
                ball_xy = world.ball_xy(np.asarray(fs.ball_px, float)[None])[0]
        frames.append(
            FrameTrack(
                fs.index,
                video.timestamp_s(fs.index),
                ours,
                men[1] if men is not None else None,
                False,
                fs.rods_found,
                None,
                fs.ball_px,
                ball_xy,
                alphas,
                fs.teams_found,
                fs.in_view,
                fs.segment,
                views.get(fs.segment),
            )
        )
    if on_frame is not None:
        for i, img in video:
            m = models.get(frames[i].segment)
            on_frame(img, frames[i], m.world if m is not None else None)
    segs = [s for s in scene.segments if s.in_view] or list(scene.segments)
    main = max(segs, key=lambda s: s.stop - s.start)
    notes = ["encoders: a video has no motors, so rod positions are given as α estimated from the image"]
    if models:
        notes.append(
            "teams from the rods-first reading (both layouts on the rods); ratios, d_l and pose per "
            "segment where its rods reached their walls (see segments), ball positions in table "
            "coordinates only where d_l and the pose are estimated"
        )
    else:
        notes.append(
            f"no model from the rods' wall positions ({reason}): ratios, d_l, f and pose not estimated, "
            "so no ball position in table coordinates"
        )
    notes += [f"segment {s.index} (frames {s.start}–{s.stop - 1}): {s.reason}" for s in scene.segments]
    if not any(s.in_view for s in scene.segments):
        best = max(s.rods_found for s in scene.segments)
        notes.insert(0, f"no football table in view: at most {best} of 8 rods, and no field with both teams")
    timing["total"] = time.perf_counter() - t0
    return TrackResult(
        video.name,
        video.image_size_px,
        video.fps,
        main.lam,
        main.lam_std,
        None,
        None,
        "not estimated",
        None,
        {},
        None,
        tuple(frames),
        ("encoders", "focal_px", "d_l", "ratios", "pose"),
        tuple(notes),
        {k: round(v, 3) for k, v in timing.items()},
        scene,
        reason,
        models,
    )


def _track_with_model(
    video: VideoFrames,
    cfg: TrackSettings,
    say: Progress,
    on_frame: Callable[[np.ndarray, FrameTrack, WorldModel | None], None] | None,
    scene: Scene,
    timing: dict[str, float],
    t0: float,
) -> TrackResult:
    """The model from the walls (the simulator-proven path), then the ball."""
    layout = cfg.layout
    n_frames = len(video)
    W, H = video.image_size_px
    pp = np.array([W / 2.0, H / 2.0])
    notes: list[str] = []
    not_estimated: list[str] = ["encoders"]
    notes.append("encoders: a video has no motors, so rod positions are given as α estimated from the image")
    samples = [img for _, img in video.sample(cfg.sample_frames)]

    # 1. λ (eq. 6) ------------------------------------------------------------------
    say("distortion: fitting circles to the curved images of straight edges (eq. 6)")
    pick = np.linspace(0, len(samples) - 1, min(len(samples), cfg.distortion_frames)).round().astype(int)
    lam_std: float | None
    lens: DistortionEstimate | None
    try:
        lens = estimate_distortion([samples[i] for i in pick], (float(pp[0]), float(pp[1])))
        lam, lam_std = float(lens.lam), float(lens.lam_std)
    except CalibrationError as exc:
        lens, lam, lam_std = None, 0.0, None
        not_estimated.append("lambda")
        notes.append(f"lens distortion not estimated ({exc}); assuming none")
    timing["distortion"] = time.perf_counter() - t0

    def undistort(uv: np.ndarray) -> np.ndarray:
        return undistort_px(uv, lam, pp)

    # 2. teams ------------------------------------------------------------------------
    say("teams: colours that move as 11 foosmen in the 1-2-3-5-5-3-2-1 layout (METHOD §5)")
    t1 = time.perf_counter()
    teams = find_teams(
        samples, team_colour=cfg.team_colour, controlled_side=cfg.controlled_side, layout=layout
    )
    notes.extend(teams.notes)
    timing["teams"] = time.perf_counter() - t1
    say(
        f"teams: ours {teams.controlled.hex} (defends the {teams.controlled_side} goal), "
        f"opponent {teams.opponent.hex if teams.opponent else 'not found'}"
    )

    # 3. foosmen in every frame -----------------------------------------------------------
    t1 = time.perf_counter()
    passes = [_TeamPass(teams.controlled, layout, undistort)]
    if teams.opponent is not None:
        passes.append(_TeamPass(teams.opponent, layout, undistort))
    for i, img in video:
        for tp in passes:
            tp.add(i, img, video.timestamp_s(i))
        if i % 100 == 0:
            say(f"foosmen: frame {i + 1}/{n_frames}")
    timing["foosmen"] = time.perf_counter() - t1
    ours = passes[0]
    if ours.first is None or ours.first_image is None:
        raise TableLayoutError(
            "the controlled team's foosmen were never identified by the invariants in any frame: "
            "is the whole table in view?"
        )
    uv_c = np.stack(ours.uv)
    area_c = np.stack(ours.area)
    n_ident = int(np.sum(ours.identified))
    say(f"foosmen: identified by the invariants in {n_ident}/{n_frames} frames, tracked in the others")

    # 4.–5. walls → model ----------------------------------------------------------------
    t1 = time.perf_counter()
    und = undistort(uv_c.reshape(-1, 2)).reshape(uv_c.shape)
    usable = usable_sightings(und, area_c, layout)
    ydirs = {r.role: ours.first.y_direction_px[r.role] for r in layout.controlled}
    extremes = rod_extremes(und, usable, ydirs, layout)
    more_L, more_R = _opponent_wall_points(passes[1] if len(passes) > 1 else None, undistort, layout)
    walls = check_walls(extremes, layout, more_L, more_R)
    for rod in layout.controlled:
        if rod.n_men < 2 or rod.role not in extremes:
            continue
        bad = [
            side
            for side, off in (("left", walls.offset_L.get(rod.role)), ("right", walls.offset_R.get(rod.role)))
            if off is not None and np.isfinite(off) and off > cfg.wall_tolerance
        ]
        if bad:
            key = ROLE_KEYS[rod.role]
            not_estimated.extend([f"s_{key}", f"delta_{key}"])
            notes.append(
                f"the {rod.role} rod never reached its {' and '.join(bad)} wall in the video (its extreme "
                f"is off the other rods' wall line by more than {cfg.wall_tolerance:g} spacings): "
                f"s_{key}, delta_{key} are lower/upper bounds, and ball positions may be biased"
            )
    say("model: ratios from cross-ratios at the walls (eq. 10–14), f and d_l (eq. 7–9, 16), pose (SQPnP)")
    model = _world_from_walls(extremes, teams, ours.first, ours.first_image, lens, (W, H), cfg)
    world, focal, focal_used = model.world, model.focal, model.focal_used
    notes.extend(model.notes)
    not_estimated.extend(model.not_estimated)
    timing["model"] = time.perf_counter() - t1

    # 6. the ball ---------------------------------------------------------------------------
    t1 = time.perf_counter()
    say("ball: first by shape, then by colour in a region of interest (METHOD §5)")
    tracker: BallTracker | None = None
    field_px = world.field_corners_px(margin_dw=0.02)
    results: list[FrameTrack] = []
    last_err: Exception | None = None
    opp = passes[1] if len(passes) > 1 else None
    background = median_background(samples)
    lines, rods, field_bgr = np.zeros((H, W), bool), np.zeros((H, W), bool), np.zeros(3, np.uint8)
    for i, img in video:
        t = video.timestamp_s(i)
        frame = Frame(img, t, (0, 0, W, H), i)
        obs: BallObservation | None = None
        if tracker is None and i % cfg.ball_search_every == 0:
            try:
                ident, world = find_ball_in(img, world, teams)
                tracker = BallTracker.from_identification(
                    ident, field_px, (W, H), timestamp_s=t, config=BallTrackerConfig(full_area_ratio=0.65)
                )
                lines, rods, field_bgr = static_markings(background, ident.colour, ident.radius_px, world)
                say(f"ball: found by shape in frame {i} (radius {ident.radius_px:.1f} px)")
            except BallIdentificationError as exc:
                last_err = exc
        if tracker is not None:
            frame = replace(frame, image=_erase(img, background, lines, rods, field_bgr))
            obs = tracker.update(frame)
            if obs.state == BallState.LOST:
                # offline the whole frame is at hand: look everywhere instead of tile by tile
                uv = full_frame_search(frame.image, tracker.colour, tracker.radius_px)
                if uv is not None:
                    tracker = BallTracker(
                        tracker.colour,
                        tracker.radius_px,
                        field_px,
                        (W, H),
                        uv_px=uv,
                        timestamp_s=t,
                        distractors_px=tracker.distractors_px,
                        config=tracker.config,
                    )
                    obs = replace(obs, state=BallState.FOUND, uv_px=uv, visible=True, partial=False)
        seen = obs is not None and obs.visible and obs.uv_px is not None
        ball_px = np.asarray(obs.uv_px, float) if seen and obs is not None and obs.uv_px is not None else None
        ball_xy = world.ball_xy(ball_px[None])[0] if ball_px is not None else None
        ft = FrameTrack(
            i,
            t,
            ours.uv[i],
            opp.uv[i] if opp is not None else None,
            ours.identified[i],
            0,
            obs,
            ball_px,
            ball_xy,
            _alphas(world, ours.uv[i]),
            **_scene_fields(scene, i),
        )
        ft = replace(ft, rods_found=int(_rods_seen(ft, layout).sum()))
        results.append(ft)
        if on_frame is not None:
            on_frame(img, ft, world)
    timing["ball"] = time.perf_counter() - t1
    if tracker is None:
        notes.append(f"the ball was never found by its shape: {last_err}")
    timing["total"] = time.perf_counter() - t0
    n_ball = sum(f.ball_px is not None for f in results)
    say(f"done: ball seen in {n_ball}/{n_frames} frames, {timing['total']:.1f} s")
    return TrackResult(
        video.name,
        (W, H),
        video.fps,
        lam,
        lam_std,
        teams,
        focal,
        focal_used,
        world,
        extremes,
        walls,
        tuple(results),
        tuple(dict.fromkeys(not_estimated)),
        tuple(notes),
        {k: round(v, 3) for k, v in timing.items()},
        scene,
    )
