"""Recording and replay: format, replay semantics, and calibration live vs. from a recording."""

from __future__ import annotations

import json

import numpy as np
import pytest

from foosworld.hardware.serial_rods import NoRods
from foosworld.interfaces import Clock, Frame, FrameError, FrameSource, Rods
from foosworld.recording import FORMAT_NAME, Recorder, Replay


class CountingSource:
    """Frames whose pixel value is the sim time in centiseconds; fails on request."""

    def __init__(self, clock: Clock, size=(40, 30)) -> None:
        self.clock, self.size, self.fail, self.n = clock, size, False, 0

    @property
    def image_size_px(self) -> tuple[int, int]:
        return self.size

    def _image(self) -> np.ndarray:
        img = np.zeros((self.size[1], self.size[0], 3), np.uint8)
        img[:] = int(round(self.clock.now() * 100)) % 256
        img[0, :, 2] = np.arange(self.size[0])  # a ramp, to check crops
        return img

    def grab(self) -> Frame:
        if self.fail:
            raise FrameError("camera unplugged")
        self.n += 1
        return Frame(self._image(), self.clock.now(), (0, 0, *self.size), self.n)

    def grab_roi(self, x0: int, y0: int, w: int, h: int) -> Frame:
        f = self.grab()
        return Frame(f.image[y0 : y0 + h, x0 : x0 + w].copy(), f.timestamp_s, (x0, y0, w, h), f.index)


class CountingRods(NoRods):
    """Encoders that report the time in milliseconds."""

    def __init__(self, clock: Clock) -> None:
        super().__init__()
        self.clock = clock

    def read_encoders(self) -> dict[str, float]:
        return dict.fromkeys(self.roles, round(self.clock.now() * 1000.0))


def _session(tmp_path, clock, **kw):
    src, rods = CountingSource(clock), CountingRods(clock)
    rec = Recorder(tmp_path / "rec", src, rods, clock, **kw)
    return rec, src


def test_format_and_replay_semantics(tmp_path, clock):
    rec, src = _session(tmp_path, clock)
    with rec:
        rec.frames.grab()  # t = 0
        rec.rods.read_encoders()
        rec.rods.drive("keeper", -0.25)
        clock.sleep(0.1)
        rec.frames.grab_roi(5, 5, 10, 10)  # t = 0.1, an ROI only
        rec.frames.grab()  # t = 0.1, twice at one instant
        rec.frames.grab()
        clock.sleep(0.1)
        rec.rods.read_encoders()  # t = 0.2
        rec.rods.move_to("attack", 123.0)
        src.fail = True
        with pytest.raises(FrameError):
            rec.frames.grab()
        rec.rods.stop()
    meta = json.loads((tmp_path / "rec" / "meta.json").read_text())
    assert meta["format"] == FORMAT_NAME and meta["image_size_px"] == [40, 30]
    assert meta["roles"] == ["keeper", "defence", "midfield", "attack"] and meta["t_end"] == pytest.approx(
        0.2
    )
    assert meta["counts"] == {"frame": 3, "roi": 1, "encoders": 2, "command": 3, "frame_error": 1}
    events = [json.loads(line) for line in (tmp_path / "rec" / "events.jsonl").read_text().splitlines()]
    assert [e["kind"] for e in events][:3] == ["frame", "encoders", "command"]
    assert events[3]["roi_px"] == [5, 5, 10, 10] and (tmp_path / "rec" / events[3]["file"]).is_file()

    rp = Replay(tmp_path / "rec")
    assert isinstance(rp.frames, FrameSource) and isinstance(rp.rods, Rods)
    assert rp.frames.image_size_px == (40, 30) and rp.clock.now() == 0.0
    f = rp.frames.grab()
    assert f.timestamp_s == 0.0 and f.image[5, 5, 0] == 0
    assert rp.rods.read_encoders()["keeper"] == 0.0
    rp.rods.drive("keeper", -0.25)
    rp.clock.sleep(0.1)
    roi = rp.frames.grab_roi(6, 6, 4, 4)  # inside the recorded ROI
    assert roi.roi_px == (6, 6, 4, 4) and roi.image[0, 0, 0] == 10
    a, b = rp.frames.grab(), rp.frames.grab()  # simultaneous frames in recorded order
    assert (a.index, b.index) == (3, 4)  # (the ROI was index 2)
    c = rp.frames.grab_roi(30, 0, 20, 3)  # not in the ROI: cropped from a full frame, clipped
    assert c.roi_px == (30, 0, 10, 3) and list(c.image[0, :, 2]) == list(range(30, 40))
    rp.clock.sleep(0.04)  # t = 0.14: the reading at 0.2 is nearer than 0.0
    assert rp.rods.read_encoders()["keeper"] == 200.0
    assert rp.clock.now() == pytest.approx(0.2)  # the call "took" until the recorded reading
    with pytest.raises(FrameError, match=r"camera unplugged \(recorded 0.200 s into the session\)"):
        rp.frames.grab()
    with pytest.raises(ValueError, match="unknown rod"):
        rp.rods.move_to("striker", 1.0)
    assert [c[1:] for c in rp.recorded_commands] == [
        ("drive", "keeper", -0.25),
        ("move_to", "attack", 123.0),
        ("stop", None, None),
    ]
    assert rp.rods.commands[0][1:] == ("drive", "keeper", -0.25)


def test_recorder_refuses_a_used_folder_and_replay_checks_the_format(tmp_path, clock):
    rec, _ = _session(tmp_path, clock, image_format="jpeg", jpeg_quality=80)
    rec.frames.grab()
    rec.close()
    assert next((tmp_path / "rec" / "frames").iterdir()).suffix == ".jpg"
    with pytest.raises(FileExistsError, match="not empty: choose a new folder"):
        _session(tmp_path, clock)
    _session(tmp_path, clock, overwrite=True)[0].close()
    with pytest.raises(FileNotFoundError, match="not a foosworld recording"):
        Replay(tmp_path)
    meta = tmp_path / "rec" / "meta.json"
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "format_version": 99}))
    with pytest.raises(ValueError, match="version 99; this foosworld reads foosworld-recording version 1"):
        Replay(tmp_path / "rec")
    with pytest.raises(ValueError, match="image_format"):
        _session(tmp_path / "x", clock, image_format="gif")


def test_a_missing_frame_file_is_a_frame_error(tmp_path, clock):
    rec, _ = _session(tmp_path, clock)
    with rec:
        rec.frames.grab()
    for p in (tmp_path / "rec" / "frames").iterdir():
        p.unlink()
    with pytest.raises(FrameError, match="could not read .*000000.png; is the recording complete"):
        Replay(tmp_path / "rec").frames.grab()


@pytest.fixture(scope="module")
def live_session(tmp_path_factory):  # type: ignore[no-untyped-def]
    """A simulated table (EUTAFT, pose 2, seed 0) calibrated live through the recorder (PNG
    frames): the recording's folder and the live result; read, never written, by its tests."""
    pytest.importorskip("mujoco")
    from foosworld.calibration.pipeline import calibrate
    from foosworld.sim.poses import reference_pose
    from foosworld.sim.profiles import load_profile
    from foosworld.sim.table import SimTable

    folder = tmp_path_factory.mktemp("live") / "session"
    profile = load_profile("eutaft")
    sim = SimTable("eutaft", reference_pose(2, profile), seed=0)
    try:
        with Recorder(folder, sim.frames, sim.rods, sim.clock, image_format="png") as rec:
            live = calibrate(rec.frames, rec.rods, rec.clock)
    finally:
        sim.close()
    return folder, live


def test_calibration_live_and_from_its_recording_agree(live_session):
    """Acceptance: calibrate a simulated table through the recorder, then from the replay."""
    from foosworld.calibration.pipeline import calibrate

    folder, live = live_session
    replay = Replay(folder)
    again = calibrate(replay.frames, replay.rods, replay.clock)

    a, b = live.world, again.world
    assert b.camera.focal_px == pytest.approx(a.camera.focal_px, rel=0.01)
    assert b.camera.lam == pytest.approx(a.camera.lam, rel=0.02)
    ra, rb = a.ratios.as_dict(), b.ratios.as_dict()
    assert max(abs(ra[k] - rb[k]) for k in ra) < 0.002
    assert live.encoders.p_left == pytest.approx(again.encoders.p_left)
    # the consumer asked the replay for the same things at the same times as the live table
    assert [c[1:] for c in replay.rods.commands] == [c[1:] for c in replay.recorded_commands]
    assert np.allclose([c[0] for c in replay.rods.commands], [c[0] for c in replay.recorded_commands])


def test_calibrate_from_a_recording_matches_live(live_session, capsys):
    """``foosworld calibrate --recording DIR --json`` on the same recording: the live estimate."""
    from foosworld.cli import main

    folder, live = live_session
    assert main(["calibrate", "--recording", str(folder), "--json"]) == 0
    est = json.loads(capsys.readouterr().out)["estimate"]
    assert est["focal_px"] == pytest.approx(live.world.camera.focal_px, rel=1e-3)
    for k, v in live.world.ratios.as_dict().items():
        assert est["ratios"][k] == pytest.approx(v, abs=1e-3)


# -- the background writer ----------------------------------------------------------------
def _events(directory) -> list[dict]:
    return [json.loads(line) for line in (directory / "events.jsonl").read_text().splitlines()]


def test_writer_keeps_the_call_order_and_loses_nothing_at_a_moderate_rate(tmp_path, clock):
    rec, _ = _session(tmp_path, clock)
    expected = []
    with rec:
        for i in range(150):  # 1.5 s at 100 Hz: an ROI, encoders and a command every tick
            rec.frames.grab_roi(i % 30, 0, 10, 10)
            rec.rods.read_encoders()
            rec.rods.move_to("keeper", float(i))
            expected += ["roi", "encoders", "command"]
            if i % 50 == 0:
                rec.frames.grab()
                rec.note(f"tick {i}")
                expected += ["frame", "note"]
            clock.sleep(0.01)
        rec.flush()  # everything so far is on disk before close
        assert len(_events(tmp_path / "rec")) == len(expected)
    events = _events(tmp_path / "rec")
    assert [e["kind"] for e in events] == expected and rec.n_dropped == 0
    assert [e["seq"] for e in events if "seq" in e] == list(range(153))
    assert np.all(np.diff([e["t"] for e in events]) >= 0)
    assert [e["value"] for e in events if e["kind"] == "command"] == [float(i) for i in range(150)]
    assert len(list((tmp_path / "rec" / "frames").iterdir())) == 153
    assert json.loads((tmp_path / "rec" / "meta.json").read_text())["counts"] == {
        "roi": 150,
        "encoders": 150,
        "command": 150,
        "frame": 3,
        "note": 3,
    }


def test_a_slow_writer_drops_frames_but_never_events(tmp_path, clock, monkeypatch, caplog):
    """The writer is held up (a gate, not a clock): frames beyond the queue bound are dropped."""
    import threading

    import foosworld.recording.record as recording

    gate = threading.Event()
    real = recording._imwrite
    monkeypatch.setattr(recording, "_imwrite", lambda *a: gate.wait(10.0) and real(*a))
    frame_bytes = 40 * 30 * 3
    rec, _ = _session(tmp_path, clock, max_pending_mb=3.5 * frame_bytes / 1e6)  # room for 3 frames
    with rec:
        for i in range(10):
            rec.frames.grab()
            rec.rods.drive("keeper", i / 10)
            clock.sleep(0.01)
        assert rec.n_dropped == 7
        gate.set()
    assert "the writer is behind" in caplog.text and "7 frame(s) dropped" in caplog.text
    events = _events(tmp_path / "rec")
    assert [e["kind"] for e in events] == ["frame", "command"] * 3 + ["frame_dropped", "command"] * 7
    assert [e["index"] for e in events if e["kind"].startswith("frame")] == list(range(1, 11))
    assert events[6]["request"] == "grab" and "file" not in events[6]
    assert len(list((tmp_path / "rec" / "frames").iterdir())) == 3
    meta = json.loads((tmp_path / "rec" / "meta.json").read_text())
    assert meta["counts"] == {"frame": 3, "frame_dropped": 7, "command": 10}
    rp = Replay(tmp_path / "rec")  # a recording with drops still replays
    rp.clock.sleep(0.05)
    assert rp.frames.grab().index == 3  # the nearest frame that was kept
    assert len(rp.recorded_commands) == 10


def test_a_writer_error_is_logged_and_raised_on_close(tmp_path, clock, monkeypatch, caplog):
    import foosworld.recording.record as recording

    monkeypatch.setattr(recording, "_imwrite", lambda *a: False)
    rec, _ = _session(tmp_path, clock)
    rec.frames.grab()  # the caller is not interrupted ...
    rec.rods.stop()
    with pytest.raises(recording.RecordingError, match=r"incomplete: could not write .*000000.png"):
        rec.flush()
    assert "writing failed" in caplog.text
    with pytest.raises(recording.RecordingError, match="is the disk full"):
        rec.close()  # ... but the end of the recording says so
    assert [e["kind"] for e in _events(tmp_path / "rec")] == ["command"]  # no dangling frame event
    assert json.loads((tmp_path / "rec" / "meta.json").read_text())["t_end"] is not None
    with pytest.raises(KeyboardInterrupt):  # leaving on another exception: that one is kept
        with _session(tmp_path / "b", clock)[0] as rec2:
            rec2.frames.grab()
            raise KeyboardInterrupt


def test_a_rod_error_is_raised_again_in_the_replay_with_the_time_into_the_session(tmp_path):
    """Live, the driver fails on a reading (then on the clean-up command); the replay does too."""
    from fakes import ManualClock
    from foosworld.hardware.errors import DeviceError

    clock = ManualClock(4450.0)  # a wall clock's reading: not what a user wants to be told

    class DyingRods(CountingRods):
        dead = False

        def read_encoders(self) -> dict[str, float]:
            if self.dead:
                raise DeviceError("motor driver on /dev/ttyUSB0 did not answer 'E?'")
            return super().read_encoders()

        def drive(self, role: str, velocity: float) -> None:
            if self.dead:
                raise DeviceError("motor driver on /dev/ttyUSB0 did not answer 'V 0 0'")

    rods = DyingRods(clock)
    with Recorder(tmp_path / "rec", CountingSource(clock), rods, clock) as rec:
        rec.rods.read_encoders()
        rec.rods.drive("keeper", -0.25)
        clock.sleep(0.2)
        rods.dead = True
        with pytest.raises(DeviceError):
            rec.rods.read_encoders()
        with pytest.raises(DeviceError):
            rec.rods.drive("keeper", 0.0)
    rp = Replay(tmp_path / "rec")
    rp.rods.read_encoders()
    rp.rods.drive("keeper", -0.25)  # recorded as a command: accepted
    rp.clock.sleep(0.2)
    with pytest.raises(DeviceError, match=r"did not answer 'E\?' \(recorded 0\.200 s into the session\)$"):
        rp.rods.read_encoders()
    with pytest.raises(DeviceError, match=r"did not answer 'V 0 0' \(recorded 0\.200 s into the session\)$"):
        rp.rods.drive("keeper", 0.0)
    rp.rods.drive("keeper", 0.0)  # each recorded failure is raised once
