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
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from foosworld.calibration.pose import solve_pose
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
) -> CheckResult:
    """Compare detected with predicted foosmen; re-estimate the pose on a mismatch."""
    predicted = world.predict_foosmen_px(alphas)
    detected = np.asarray(detect(image, predicted), dtype=float)
    seen = np.all(np.isfinite(detected), axis=1)
    n_seen = int(seen.sum())
    if n_seen < settings.min_seen:
        return CheckResult(time_s, float("nan"), n_seen, None,
                           f"only {n_seen} of 11 foosmen visible; keeping the current model")
    err = np.linalg.norm(detected[seen] - predicted[seen], axis=1)
    mismatch = float(np.median(err))
    if mismatch <= settings.mismatch_px:
        return CheckResult(time_s, mismatch, n_seen, None, "model agrees with the image")
    pose = solve_pose(world.foosmen_xyz(alphas)[seen], world.camera.undistort(detected[seen]),
                      world.camera.K)
    if pose.rms_px > settings.max_reprojection_px:
        return CheckResult(
            time_s, mismatch, n_seen, None,
            f"foosmen are {mismatch:.1f} px off but no pose explains them "
            f"({pose.rms_px:.1f} px); keeping the current model",
        )
    new_cam = world.camera.with_pose(pose.rvec, pose.tvec)
    return CheckResult(
        time_s, mismatch, n_seen, replace(world, camera=new_cam),
        f"camera moved: foosmen {mismatch:.1f} px off; pose re-estimated "
        f"({pose.rms_px:.2f} px reprojection)",
    )


class DeferredUpdater:
    """Simulated-time updater: result published ``latency_s`` after the frame was taken."""

    def __init__(self, ref: ModelRef, detect: FoosmenDetector, settings: UpdateSettings | None = None):
        self.ref, self.detect = ref, detect
        self.settings = settings or UpdateSettings()
        self._pending: list[tuple[float, CheckResult]] = []
        self.history: list[CheckResult] = []
        self.errors = 0

    def submit(self, image: np.ndarray, alphas: Mapping[str, float], time_s: float) -> None:
        try:
            result = check_model(self.ref.current, image, alphas, self.detect, self.settings, time_s)
        except Exception:  # the loop must go on; log, count, retry next period
            self.errors += 1
            log.exception("world-model check failed at t=%.3f s; retrying next period", time_s)
            return
        self._pending.append((time_s + self.settings.latency_s, result))

    def poll(self, now_s: float) -> CheckResult | None:
        """Publish results that are due; returns the newest published one."""
        published = None
        while self._pending and self._pending[0][0] <= now_s:
            _, result = self._pending.pop(0)
            self.history.append(result)
            if result.new_world is not None:
                self.ref.swap(result.new_world)
                log.info("t=%.2f s: %s", now_s, result.message)
            published = result
        return published

    @property
    def busy(self) -> bool:
        return bool(self._pending)


class ThreadedUpdater:
    """Wall-clock updater for hardware: one check at a time in a daemon thread."""

    def __init__(self, ref: ModelRef, detect: FoosmenDetector, settings: UpdateSettings | None = None):
        self.ref, self.detect = ref, detect
        self.settings = settings or UpdateSettings()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._done: list[CheckResult] = []
        self.history: list[CheckResult] = []
        self.errors = 0

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def submit(self, image: np.ndarray, alphas: Mapping[str, float], time_s: float) -> None:
        if self.busy:
            return  # the previous check is still running: skip, never queue up

        def work() -> None:
            try:
                result = check_model(self.ref.current, image, dict(alphas), self.detect,
                                     self.settings, time_s)
            except Exception:
                self.errors += 1
                log.exception("world-model check failed; retrying next period")
                return
            with self._lock:
                self._done.append(result)

        self._thread = threading.Thread(target=work, name="foosworld-update", daemon=True)
        self._thread.start()

    def poll(self, now_s: float) -> CheckResult | None:
        with self._lock:
            done, self._done = self._done, []
        for result in done:
            self.history.append(result)
            if result.new_world is not None:
                self.ref.swap(result.new_world)
                log.info("%s", result.message)
        return done[-1] if done else None
