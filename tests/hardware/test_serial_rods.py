"""SerialRods against a fake firmware on a pseudo-terminal: every command, faults, limits."""

from __future__ import annotations

import time

import pytest

pytest.importorskip("serial")

from foosworld.calibration.acquire import SweepSettings, calibrate_encoders  # noqa: E402
from foosworld.hardware.errors import DeviceError  # noqa: E402
from foosworld.hardware.safety import RodLimits  # noqa: E402
from foosworld.hardware.serial_rods import NoRods, SerialRods, format_command, open_rods  # noqa: E402
from foosworld.interfaces import Rods, WallClock  # noqa: E402
from foosworld.topology import ROLES  # noqa: E402


def _open(device, **kw) -> SerialRods:
    kw.setdefault("limits", RodLimits(min_interval_s=0.0))
    kw.setdefault("connect_timeout_s", 0.3)
    return SerialRods(device.port, **kw)


def _wait(rods: SerialRods, role: str, counts: float, timeout_s: float = 1.0) -> dict[str, float]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        now = rods.read_encoders()
        if abs(now[role] - counts) < 1:
            return now
        time.sleep(0.005)
    return rods.read_encoders()


def test_wire_format():
    assert format_command("drive", 0, -0.25) == "V 0 -250"
    assert format_command("move_to", 3, 1234.6) == "M 3 1235"
    assert format_command("set_angle", 1, 1.5708) == "A 1 1571"
    with pytest.raises(ValueError, match="unknown rod command"):
        format_command("jump", 0, 1)


def test_round_trip_of_every_command(device):
    rods = _open(device)
    assert isinstance(rods, Rods)
    assert rods.firmware == "P foosworld 1 4"
    assert rods.ping().startswith("P foosworld 1")
    assert rods.roles == ROLES
    start = rods.read_encoders()
    assert start == dict.fromkeys(ROLES, 1000.0)
    rods.move_to("keeper", 1500)
    assert _wait(rods, "keeper", 1500)["keeper"] == 1500
    rods.drive("defence", -0.5)  # towards α = 0: runs into its wall at -1000 and stalls there
    assert _wait(rods, "defence", -1000)["defence"] == -1000
    rods.set_angle("attack", 1.0)
    assert device.rods[3].angle_mrad == 1000
    rods.drive("midfield", 1.0)
    rods.stop()
    frozen = rods.read_encoders()
    time.sleep(0.05)
    assert rods.read_encoders() == frozen
    sent = [line.split()[0] for line in device.received]
    for op in ("P", "E?", "M", "V", "A", "S"):
        assert op in sent
    rods.close()


def test_the_wall_sweep_finds_the_fake_walls(device):
    rods = _open(device)
    enc = calibrate_encoders(rods, WallClock(), SweepSettings(speed=0.5, window_s=0.1, poll_s=0.01))
    for i, role in enumerate(ROLES):
        assert enc.p_left[role] == device.rods[i].lo
        assert enc.p_right[role] == device.rods[i].hi
    rods.close()


def test_a_device_that_stops_answering_is_a_clear_error(device):
    rods = _open(device)
    rods.read_encoders()
    device.silent = True
    with pytest.raises(
        DeviceError,
        match=rf"motor driver on {device.port} did not answer 'E\?' within 50 ms "
        r"\(2 tries\): check the cable and the firmware",
    ):
        rods.read_encoders()
    with pytest.raises(DeviceError, match="did not answer 'V 0 500'"):
        rods.drive("keeper", 0.5)
    assert rods.consecutive_failures == 2
    device.silent = False  # it comes back: the next command works again
    assert rods.read_encoders()["keeper"] == 1000
    assert rods.consecutive_failures == 0


def test_every_error_after_a_failure_names_the_first_one(device):
    """A driver that dies fails the clean-up's commands too; the error must say what failed first."""
    rods = _open(device)
    rods.read_encoders()
    device.silent = True
    first = rf"motor driver on {device.port} did not answer 'E\?' within 50 ms \(2 tries\)"
    with pytest.raises(DeviceError, match=rf"^{first}: check the cable and the firmware$"):
        rods.read_encoders()
    with pytest.raises(
        DeviceError,
        match=rf"^{first}.*\(and 1 command\(s\) after it failed too, the last: did not answer 'V 0 0'",
    ):
        rods.drive("keeper", 0.0)  # the sweep's clean-up
    with pytest.raises(
        DeviceError, match=rf"^{first}.*\(and 2 command\(s\) after it failed too, the last: .*'S'"
    ):
        rods.stop()  # and the stop on the way out
    device.silent = False  # it answers again: a new failure is a first one
    rods.read_encoders()
    device.garbage = "ERR overcurrent"
    with pytest.raises(DeviceError, match=r"^motor driver on .* refused 'S': overcurrent$"):
        rods.stop()
    device.garbage = None
    rods.close()


def test_a_late_reply_is_not_taken_for_the_next_one(device):
    rods = _open(device, retries=0, timeout_s=0.03)
    device.reply_delay_s = 0.06
    with pytest.raises(DeviceError, match="did not answer"):
        rods.read_encoders()
    device.reply_delay_s = 0.0
    time.sleep(0.08)  # the late 'E …' arrives now; the next command discards it
    rods.move_to("keeper", 1200)  # would fail with "answered 'M 0 1200' with 'E …'" otherwise
    assert rods.read_encoders()["keeper"] >= 1000


def test_nothing_listening_on_the_port(device):
    device.silent = True
    with pytest.raises(DeviceError, match="no foosworld motor driver answers on .* within 0.3 s"):
        _open(device)


def test_unopenable_port():
    with pytest.raises(DeviceError, match="could not open the motor driver port /nonexistent/tty.*dialout"):
        SerialRods("/nonexistent/ttyUSB9")


@pytest.mark.parametrize(
    "garbage, match",
    [
        ("E 1 2", r"answered 'E\?' with 'E 1 2'; expected 'E' and 4 encoder counts"),
        ("E a b c d", "the counts must be numbers"),
        ("OK", r"answered 'E\?' with 'OK'"),
        ("ERR encoder 2 disconnected", "could not read the encoders: encoder 2 disconnected"),
    ],
)
def test_malformed_encoder_replies(device, garbage, match):
    rods = _open(device)
    device.garbage = garbage
    with pytest.raises(DeviceError, match=match):
        rods.read_encoders()


def test_malformed_and_refused_command_replies(device):
    rods = _open(device)
    device.garbage = "YES"
    with pytest.raises(DeviceError, match=r"answered 'M 0 5' with 'YES'; expected 'OK' or 'ERR <reason>'"):
        rods.move_to("keeper", 5)
    device.garbage = "ERR range: target outside the stroke"
    with pytest.raises(DeviceError, match="refused 'M 1 5': range: target outside the stroke"):
        rods.move_to("defence", 5)
    device.garbage = None
    device.no_newline = True
    with pytest.raises(DeviceError, match="must be one line ending in a newline"):
        rods.read_encoders()


def test_wrong_protocol_version(device):
    device.version = 2
    with pytest.raises(DeviceError, match="speaks foosworld protocol 2; this foosworld speaks 1"):
        _open(device)


def test_too_few_rods_on_the_driver(device):
    device.rods = device.rods[:2]
    with pytest.raises(DeviceError, match="drives 2 rods but 4 are configured"):
        _open(device)


def test_commands_are_range_limited_on_the_wire(device):
    rods = _open(device)
    rods.drive("keeper", 7.0)
    rods.set_angle("keeper", 10.0)
    rods.limiter.set_counts_range({"midfield": (-500.0, 2500.0)})
    rods.move_to("midfield", 99999)
    assert device.received[-3:] == ["V 0 1000", "A 0 3142", "M 2 2500"]
    with pytest.raises(ValueError, match="unknown rod 'goalie'"):
        rods.move_to("goalie", 0)
    with pytest.raises(ValueError, match="NaN"):
        rods.drive("keeper", float("nan"))


def test_commands_are_rate_limited_and_coalesced(device, clock):
    rods = _open(device, limits=RodLimits(min_interval_s=0.01), clock=clock)
    rods.move_to("keeper", 1100)
    rods.move_to("keeper", 1200)  # too soon: held back …
    rods.move_to("keeper", 1300)  # … and replaced
    rods.move_to("defence", 900)  # another rod is free
    assert [line for line in device.received if line.startswith("M")] == ["M 0 1100", "M 1 900"]
    clock.sleep(0.01)
    rods.read_encoders()  # any call sends what is due
    assert [line for line in device.received if line.startswith("M")][-1] == "M 0 1300"
    assert rods.limiter.n_coalesced == 1


def test_no_rods_accepts_everything_and_reports_fixed_counts():
    rods = NoRods(counts={"keeper": 12.0})
    assert isinstance(rods, Rods)
    rods.drive("keeper", 1.0)
    rods.move_to("attack", 5)
    rods.set_angle("defence", 0.3)
    rods.stop()
    assert rods.read_encoders() == {"keeper": 12.0, "defence": 0.0, "midfield": 0.0, "attack": 0.0}
    assert len(rods.commands) == 4
    with pytest.raises(ValueError, match="unknown rod"):
        rods.drive("striker", 0.0)


def test_open_rods_specs(device):
    assert isinstance(open_rods("none"), NoRods)
    rods = open_rods(f"serial:{device.port}@115200")
    assert isinstance(rods, SerialRods) and rods.port == device.port
    rods.close()
    with pytest.raises(ValueError, match="use 'none' .* or 'serial:PORT"):
        open_rods("usb0")
    with pytest.raises(ValueError, match="baud rate 'fast' is not a number"):
        open_rods("serial:/dev/ttyUSB0@fast")
