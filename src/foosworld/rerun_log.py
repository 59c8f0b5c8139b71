"""``--rerun FILE.rrd``: a recording for the rerun viewer (frames, ball track, rods, world model).

rerun-sdk is an optional extra (``pip install 'foosworld[rerun]'``); without it the
option says so and nothing else changes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

INSTALL_HINT = (
    "--rerun needs the optional rerun-sdk: pip install 'foosworld[rerun]' (or pip install rerun-sdk)"
)


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise ValueError(INSTALL_HINT) from None
    return rr


def check_available() -> None:
    """ValueError with the install hint when rerun-sdk is missing."""
    _rerun()


class RerunLog:
    """Logs each play-loop tick (and every ``frame_every_s`` a camera frame) to an .rrd file."""

    def __init__(self, path: Path, frame_every_s: float = 0.2) -> None:
        rr = _rerun()
        if path.suffix != ".rrd":
            raise ValueError(f"--rerun {path}: the file must end in .rrd")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.rr = rr
        rr.init("foosworld", spawn=False)
        rr.save(str(path))
        self.path = path
        self.frame_every_s = frame_every_s
        self._next_frame_s = -np.inf
        self._track: list[np.ndarray] = []

    def log_tick(self, tick: Any, world: Any, frames: Any = None, sim: Any = None) -> None:
        rr = self.rr
        rr.set_time("sim_time", duration=float(tick.time_s))
        if tick.ball_xy_dw is not None:
            xy = np.asarray(tick.ball_xy_dw, float)
            self._track = [*self._track[-200:], xy]
            rr.log("table/ball", rr.Points2D([xy], radii=[world.ball_radius_dw]))
            rr.log("table/ball_track", rr.LineStrips2D([np.array(self._track)]))
        alphas = dict(tick.alphas)
        men = world.foosmen_xyz(alphas)[:, :2]
        rr.log("table/foosmen", rr.Points2D(men, radii=[world.ball_radius_dw]))
        for role, a in alphas.items():
            rr.log(f"rods/{role}/alpha", rr.Scalars(float(a)))
        rr.log("world/version", rr.Scalars(float(tick.model_version)))
        if tick.time_s >= self._next_frame_s:
            self._next_frame_s = tick.time_s + self.frame_every_s
            image = None
            if sim is not None:
                image = sim.render(noise=False)[0]
            elif frames is not None:
                image = frames.grab().image
            if image is not None:
                img = rr.Image(np.ascontiguousarray(image[..., ::-1]))
                rr.log("camera/image", img.compress(jpeg_quality=80) if hasattr(img, "compress") else img)
            if tick.ball.uv_px is not None:
                rr.log("camera/ball", rr.Points2D([tick.ball.uv_px], radii=[4.0]))

    def close(self) -> None:
        try:
            self.rr.disconnect()
        except Exception:  # an older rerun-sdk: the file is flushed at exit
            pass
