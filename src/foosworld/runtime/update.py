"""World-model update (METHOD §7, part 3): notice a camera that moved, re-estimate, swap.

At a slow rate (default 2 Hz) a full frame is checked: the 11 controlled foosmen are
detected and compared with where the current model predicts them for the α's the
encoders report. When they disagree (the camera was bumped), the pose is re-estimated
by PnP from the detections — intrinsics and ratios are properties of the lens and the
table and stay — and the new model is swapped in. The play loop never waits for this:

* :class:`DeferredUpdater` (simulator): computes at once, publishes the result after a
  fixed *simulated* latency, so runs are deterministic per seed.
* :class:`ThreadedUpdater` (hardware): computes in a background thread and publishes
  when done.

An exception in a check is logged and the check is retried at the next period.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from foosworld.calibration.pose import PoseEstimate, solve_pose
from foosworld.runtime.model_ref import ModelRef
from foosworld.world import WorldModel

log = logging.getLogger(__name__)

FoosmenDetector = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(image BGR, predicted px (11, 2)) → detected px (11, 2), NaN rows where not found."""


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one model check."""

    time_s: float
    mismatch_px: float  # median distance detected ↔ predicted, NaN if too few seen
    n_seen: int
    new_world: WorldModel | None  # set when the pose was re-estimated
    message: str
    xyz_dw: np.ndarray | None = None  # (n, 3) model points of the foosmen compared
    uv_undistorted_px: np.ndarray | None = None  # (n, 2) where they were seen


@dataclass(frozen=True)
class UpdateSettings:
    period_s: float = 0.5  # 2 Hz
    mismatch_px: float = 4.0  # median foosman offset that means "the camera moved"
    min_seen: int = 6  # fewer visible foosmen (hands over the table): keep the model
    max_reprojection_px: float = 3.0  # a re-estimated pose must explain the detections this well
    latency_s: float = 0.05  # simulated compute latency of a check (DeferredUpdater)


def check_model(
    world: WorldModel,
    image: np.ndarray,
    alphas: Mapping[str, float],
    detect: FoosmenDetector,
    settings: UpdateSettings,
    time_s: float = 0.0,
    angles_rad: Mapping[str, float] | None = None,
    turning: Sequence[str] | None = None,
) -> CheckResult:
    """Compare detected with predicted foosmen; re-estimate the pose on a mismatch.

    ``alphas`` and ``angles_rad`` are the rods' state when ``image`` was taken; the
    rods in ``turning`` were changing angle then and are left out.
    """
    predicted = world.predict_foosmen_px(alphas, angles_rad)
    detected = np.asarray(detect(image, predicted), dtype=float)
    # Only foosmen whose rod holds its angle are compared: a rod still turning (a kick) is
    # not where its commanded angle says for a few frames.
    still = np.concatenate(
        [np.full(rod.n_men, rod.role not in (turning or ())) for rod in world.layout.controlled]
    )
    seen = np.all(np.isfinite(detected), axis=1) & still
    # Only hanging foosmen are compared. A turned foosman's blob is another shape (the
    # head above the axis swings one way, the body the other), too rough to tell a moved
    # camera from a modelling error; with too few hanging, the check waits for the next.
    angle = np.concatenate(
        [np.full(rod.n_men, float((angles_rad or {}).get(rod.role, 0.0))) for rod in world.layout.controlled]
    )
    seen = seen & (np.abs(angle) < 0.1)
    threshold = settings.mismatch_px
    n_seen = int(seen.sum())
    if n_seen < settings.min_seen:
        return CheckResult(
            time_s,
            float("nan"),
            n_seen,
            None,
            f"only {n_seen} of 11 foosmen visible on rods holding still; keeping the current model",
        )
    err = np.linalg.norm(detected[seen] - predicted[seen], axis=1)
    mismatch = float(np.median(err))
    xyz = world.foosmen_xyz(alphas, angles_rad)[seen]
    uv_und = world.camera.undistort(detected[seen])
    if mismatch <= threshold:
        return CheckResult(time_s, mismatch, n_seen, None, "model agrees with the image", xyz, uv_und)
    pose, n_used = _robust_pose(
        world.foosmen_xyz(alphas, angles_rad)[seen],
        world.camera.undistort(detected[seen]),
        world.camera.K,
        settings,
    )
    if pose.rms_px > settings.max_reprojection_px:
        return CheckResult(
            time_s,
            mismatch,
            n_seen,
            None,
            f"foosmen are {mismatch:.1f} px off but no pose explains them "
            f"({pose.rms_px:.1f} px); keeping the current model",
        )
    new_cam = world.camera.with_pose(pose.rvec, pose.tvec)
    return CheckResult(
        time_s,
        mismatch,
        n_seen,
        replace(world, camera=new_cam),
        f"camera moved: foosmen {mismatch:.1f} px off; pose re-estimated from {n_used} of them "
        f"({pose.rms_px:.2f} px reprojection)",
        xyz,
        uv_und,
    )


def _robust_pose(
    xyz: np.ndarray, uv: np.ndarray, K: np.ndarray, settings: UpdateSettings
) -> tuple[PoseEstimate, int]:
    """PnP that drops the worst sightings (a hand, a wall cutting a blob) while enough remain."""
    keep = np.ones(len(xyz), bool)
    while True:
        pose = solve_pose(xyz[keep], uv[keep], K)
        if pose.rms_px <= settings.max_reprojection_px or keep.sum() <= settings.min_seen:
            return pose, int(keep.sum())
        worst = np.argmax(np.linalg.norm(pose.residuals_px, axis=1))
        keep[np.nonzero(keep)[0][worst]] = False


class ModelUpdater:
    """What the play loop hands its full frames to (``submit``, ``poll``); it swaps a
    re-estimated model in when the camera clearly moved.

    A mismatch over twice the threshold is a bump: swap at once. A smaller one must be
    seen by two checks in a row — a bump persists; a transient mismatch (a hand passing,
    a rod still swinging) does not.

    After a move, the checks that follow (the camera stays where it was knocked to) add
    their sightings, at whatever α's the rods had, and the pose is re-solved over all of
    them: within a few checks it rests on many rod positions again, like the calibration's.
    """

    ref: ModelRef
    history: list[CheckResult]
    settings: UpdateSettings
    _moved_once: bool = False
    _since_move: list[tuple[np.ndarray, np.ndarray]] | None = None
    refine_checks: int = 8  # how many checks after a move still refine its pose

    def __init__(self, ref: ModelRef, detect: FoosmenDetector, settings: UpdateSettings | None = None):
        self.ref, self.detect = ref, detect
        self.settings = settings or UpdateSettings()
        self.history = []
        self.errors = 0

    def submit(
        self,
        image: np.ndarray,
        alphas: Mapping[str, float],
        time_s: float,
        angles_rad: Mapping[str, float] | None = None,
        turning: Sequence[str] = (),
    ) -> None:
        """Hand a full frame (and the α's, angles and turning rods at its time) to be checked.

        The loop never waits: the result is published by a later :meth:`poll`.
        """
        self._start(lambda: self._check(image, alphas, time_s, angles_rad, turning), time_s)

    def _start(self, check: Callable[[], CheckResult | None], time_s: float) -> None:
        """Run ``check`` (now, or in the background) for a frame taken at ``time_s``."""
        raise NotImplementedError

    def _check(
        self,
        image: np.ndarray,
        alphas: Mapping[str, float],
        time_s: float,
        angles_rad: Mapping[str, float] | None,
        turning: Sequence[str],
    ) -> CheckResult | None:
        """One check; an exception is logged and counted, and the next period retries."""
        try:
            return check_model(
                self.ref.current,
                image,
                dict(alphas),
                self.detect,
                self.settings,
                time_s,
                dict(angles_rad or {}),
                tuple(turning),
            )
        except Exception:  # the loop must go on
            self.errors += 1
            log.exception("world-model check failed at t=%.3f s; retrying next period", time_s)
            return None

    def poll(self, now_s: float) -> CheckResult | None:
        """Publish what has finished by ``now_s``; the check's result, or None."""
        raise NotImplementedError

    def _publish(self, result: CheckResult, now_s: float) -> None:
        self.history.append(result)
        if result.new_world is None:
            if np.isfinite(result.mismatch_px):
                self._moved_once = False
                self._refine(result)
            return
        if not self._moved_once and result.mismatch_px < 2.0 * self.settings.mismatch_px:
            self._moved_once = True
            return
        self._moved_once = False
        self.ref.swap(result.new_world)
        self._since_move = []
        if result.xyz_dw is not None and result.uv_undistorted_px is not None:
            self._since_move.append((result.xyz_dw, result.uv_undistorted_px))
        log.info("t=%.2f s: %s", now_s, result.message)

    def _refine(self, result: CheckResult) -> None:
        """Re-solve the moved camera's pose over every sighting since the move."""
        buf = self._since_move
        if buf is None or result.xyz_dw is None or result.uv_undistorted_px is None:
            return
        if len(buf) >= self.refine_checks:
            return
        buf.append((result.xyz_dw, result.uv_undistorted_px))
        xyz = np.vstack([b[0] for b in buf])
        uv = np.vstack([b[1] for b in buf])
        world = self.ref.current
        try:
            pose, _ = _robust_pose(xyz, uv, world.camera.K, self.settings)
        except Exception:  # a degenerate set: keep what we have
            log.exception("pose refinement after a camera move failed")
            return
        if pose.rms_px <= self.settings.max_reprojection_px:
            self.ref.swap(replace(world, camera=world.camera.with_pose(pose.rvec, pose.tvec)))


class DeferredUpdater(ModelUpdater):
    """Simulated-time updater: result published ``latency_s`` after the frame was taken."""

    def __init__(self, ref: ModelRef, detect: FoosmenDetector, settings: UpdateSettings | None = None):
        super().__init__(ref, detect, settings)
        self._pending: list[tuple[float, CheckResult]] = []

    def _start(self, check: Callable[[], CheckResult | None], time_s: float) -> None:
        result = check()
        if result is not None:
            self._pending.append((time_s + self.settings.latency_s, result))

    def poll(self, now_s: float) -> CheckResult | None:
        """Publish results that are due; returns the newest published one."""
        published = None
        while self._pending and self._pending[0][0] <= now_s:
            _, result = self._pending.pop(0)
            self._publish(result, now_s)
            published = result
        return published

    @property
    def busy(self) -> bool:
        return bool(self._pending)


class ThreadedUpdater(ModelUpdater):
    """Wall-clock updater for hardware: one check at a time in a daemon thread."""

    def __init__(self, ref: ModelRef, detect: FoosmenDetector, settings: UpdateSettings | None = None):
        super().__init__(ref, detect, settings)
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._done: list[CheckResult] = []

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _start(self, check: Callable[[], CheckResult | None], time_s: float) -> None:
        if self.busy:
            return  # the previous check is still running: skip, never queue up

        def work() -> None:
            result = check()
            if result is not None:
                with self._lock:
                    self._done.append(result)

        self._thread = threading.Thread(target=work, name="foosworld-update", daemon=True)
        self._thread.start()

    def poll(self, now_s: float) -> CheckResult | None:
        with self._lock:
            done, self._done = self._done, []
        for result in done:
            self._publish(result, now_s)
        return done[-1] if done else None
