"""--rerun: a recording for the rerun viewer, or a clear message when rerun-sdk is missing."""

import sys

import numpy as np
import pytest

from foosworld.camera import Camera
from foosworld.topology import TopologyRatios
from foosworld.world import WorldModel

RATIOS = TopologyRatios.from_strokes(
    {"keeper": 0.277, "defence": 0.648, "midfield": 0.247, "attack": 0.416}, 1.64
)
WORLD = WorldModel(Camera(1152.0, (540.0, 720.0), 0.0), RATIOS, ball_radius_dw=1.5 / 64)


def test_missing_rerun_sdk_says_how_to_install(monkeypatch):
    from foosworld.rerun_log import check_available

    monkeypatch.setitem(sys.modules, "rerun", None)  # import fails as if not installed
    with pytest.raises(ValueError, match=r"pip install 'foosworld\[rerun\]'"):
        check_available()


def test_ticks_are_logged_to_an_rrd_file(tmp_path):
    pytest.importorskip("rerun", reason="rerun-sdk (the optional [rerun] extra) is not installed")
    from types import SimpleNamespace

    from foosworld.rerun_log import RerunLog

    log = RerunLog(tmp_path / "s.rrd")
    frames = SimpleNamespace(grab=lambda: SimpleNamespace(image=np.zeros((60, 80, 3), np.uint8)))
    for k in range(3):
        tick = SimpleNamespace(
            time_s=0.01 * k,
            ball_xy_dw=np.array([0.5 + 0.01 * k, 0.5]),
            alphas=dict.fromkeys(("keeper", "defence", "midfield", "attack"), 0.5),
            model_version=0,
            ball=SimpleNamespace(uv_px=np.array([10.0, 20.0])),
        )
        log.log_tick(tick, WORLD, frames)
    log.close()
    assert (tmp_path / "s.rrd").stat().st_size > 1000
    with pytest.raises(ValueError, match=r"\.rrd"):
        RerunLog(tmp_path / "s.txt")
