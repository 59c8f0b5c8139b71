"""SafeRods: range and rate limits, the watchdog in simulated and wall time, stop on exit."""

from __future__ import annotations

import math
import time

import pytest

from foosworld.hardware.safety import RodLimits, SafeRods, counts_range_from_walls
from foosworld.hardware.serial_rods import NoRods
from foosworld.interfaces import Rods, WallClock


class LoggingRods(NoRods):
    """NoRods whose encoders can be set, so the wall guard has something to see."""

    def set_counts(self, **counts: float) -> None:
        self._counts.update(counts)


def _moves(inner: NoRods) -> list[tuple]:
    return [c for c in inner.commands if c[0] != "stop"]


def test_ranges_are_clipped(clock):
    inner = LoggingRods()
    rods = SafeRods(inner, clock, RodLimits(min_interval_s=0.0))
    assert isinstance(rods, Rods)
    rods.drive("keeper", -3.0)
    rods.set_angle("defence", -10.0)
    rods.move_to("attack", 1e9)  # walls unknown yet: passed on
    rods.set_counts_range(counts_range_from_walls({"attack": 4000.0}, {"attack": 100.0}))
    rods.move_to("attack", 1e9)
    rods.move_to("attack", -1e9)
    assert _moves(inner) == [
        ("drive", "keeper", -1.0),
        ("set_angle", "defence", -math.pi),
        ("move_to", "attack", 1e9),
        ("move_to", "attack", 4000.0),
        ("move_to", "attack", 100.0),
    ]
    assert rods.limiter.n_clipped == 4
    with pytest.raises(ValueError, match="unknown rod 'goalie': this table's controlled rods are keeper"):
        rods.drive("goalie", 0.1)
    with pytest.raises(ValueError, match="NaN"):
        rods.set_angle("keeper", float("nan"))
    with pytest.raises(ValueError, match="min < max"):
        rods.set_counts_range({"keeper": (5.0, 5.0)})


def test_no_drive_into_a_known_wall(clock):
    inner = LoggingRods()
    rods = SafeRods(inner, clock, RodLimits(min_interval_s=0.0), counts_range={"keeper": (0.0, 1000.0)})
    inner.set_counts(keeper=0.0)
    rods.read_encoders()
    rods.drive("keeper", -0.5)  # at the left wall already: refused (stalling heats the motor)
    rods.drive("keeper", 0.5)  # away from it: fine
    assert _moves(inner) == [("drive", "keeper", 0.0), ("drive", "keeper", 0.5)]


def test_rate_limit_holds_back_and_coalesces(clock):
    inner = LoggingRods()
    rods = SafeRods(inner, clock, RodLimits(min_interval_s=0.01))
    rods.move_to("keeper", 1.0)
    clock.sleep(0.004)
    rods.move_to("keeper", 2.0)
    rods.drive("keeper", 0.3)  # the same slide axis: replaces the held-back move
    rods.set_angle("keeper", 0.5)  # the angle axis is free
    rods.move_to("defence", 7.0)  # another rod is free
    assert _moves(inner) == [
        ("move_to", "keeper", 1.0),
        ("set_angle", "keeper", 0.5),
        ("move_to", "defence", 7.0),
    ]
    assert rods.limiter.pending == {("keeper", "slide"): ("drive", 0.3)}
    clock.sleep(0.006)
    rods.flush()
    assert _moves(inner)[-1] == ("drive", "keeper", 0.3)
    rods.drive("keeper", 0.3)  # already doing exactly that: not re-sent
    assert len(_moves(inner)) == 4 and rods.limiter.n_coalesced == 1


def test_stop_is_immediate_and_drops_held_back_commands(clock):
    inner = LoggingRods()
    rods = SafeRods(inner, clock, RodLimits(min_interval_s=0.01))
    rods.drive("keeper", 0.5)
    rods.drive("keeper", 0.9)
    rods.stop()
    clock.sleep(1.0)
    rods.flush()
    assert list(inner.commands) == [("drive", "keeper", 0.5), ("stop", None, None)]


def test_watchdog_in_simulated_time(clock):
    inner = LoggingRods()
    rods = SafeRods(inner, clock, RodLimits(min_interval_s=0.0))
    dog = rods.watchdog(0.1)
    assert dog._thread is None  # simulated clock: the loop calls check()
    for _ in range(5):
        dog.kick()
        rods.move_to("keeper", 10.0)
        clock.sleep(0.05)
        assert not dog.check()
    clock.sleep(0.2)  # the loop stalls
    assert dog.check()
    assert inner.commands[-1] == ("stop", None, None) and dog.n_trips == 1
    rods.drive("keeper", 1.0)  # refused until the loop kicks again
    assert inner.commands[-1] == ("stop", None, None) and rods.n_refused == 1
    dog.check()
    assert dog.n_trips == 1  # one stop per stall
    dog.kick()
    rods.drive("keeper", 1.0)
    assert inner.commands[-1] == ("drive", "keeper", 1.0)


def test_watchdog_thread_stops_a_stalled_loop():
    inner = LoggingRods()
    with SafeRods(inner, WallClock()) as rods:
        dog = rods.watchdog(0.03)
        assert dog._thread is not None
        rods.drive("keeper", 0.2)
        t0 = time.monotonic()
        while dog.n_trips == 0 and time.monotonic() - t0 < 2.0:
            time.sleep(0.005)
        assert dog.tripped
        assert ("stop", None, None) in inner.commands
    assert not dog._thread.is_alive()


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_context_manager_stops_on_any_exit(clock, exc):
    inner = LoggingRods()
    with pytest.raises(exc):
        with SafeRods(inner, clock) as rods:
            rods.drive("attack", 1.0)
            raise exc()
    assert inner.commands[-1] == ("stop", None, None)


def test_a_failing_stop_does_not_hide_the_original_error(clock):
    class Broken(LoggingRods):
        def stop(self) -> None:
            raise OSError("driver gone")

    with pytest.raises(KeyboardInterrupt):
        with SafeRods(Broken(), clock):
            raise KeyboardInterrupt
    with pytest.raises(OSError, match="driver gone"):
        with SafeRods(Broken(), clock):
            pass


def test_invalid_limits():
    with pytest.raises(ValueError, match="invalid rod limits"):
        RodLimits(max_velocity=2.0)


# -- with the fake motor driver on a pseudo-terminal ---------------------------------------
def _serial(device):
    from foosworld.hardware.serial_rods import SerialRods

    return SerialRods(device.port, timeout_s=0.5, limits=RodLimits(min_interval_s=0.0))


def _wait_for(predicate, timeout_s: float = 2.0) -> None:
    """Poll until ``predicate()``; a bound against hanging, not a measurement."""
    t0 = time.monotonic()
    while not predicate() and time.monotonic() - t0 < timeout_s:
        time.sleep(0.005)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_ctrl_c_or_an_error_stops_the_real_motors(device, exc):
    with pytest.raises(exc):
        with SafeRods(_serial(device), WallClock()) as rods:
            rods.drive("keeper", 0.5)
            rods.move_to("attack", 4000.0)
            rods.set_angle("midfield", 1.0)
            assert device.rods[0].velocity == 0.5 and device.rods[3].target == 4000.0
            raise exc()
    assert device.received[-1] == "S"
    assert all(r.velocity == 0.0 and r.target is None for r in device.rods)
    before = [r.position for r in device.rods]
    device.handle("E?")  # time passes on the device: nothing moves any more
    assert [r.position for r in device.rods] == before


def test_watchdog_stops_the_real_motors_when_the_loop_stalls(device):
    with SafeRods(_serial(device), WallClock()) as rods:
        dog = rods.watchdog(0.2)
        dog.kick()
        rods.drive("keeper", 0.3)
        _wait_for(lambda: dog.tripped and device.rods[0].velocity == 0.0)  # the loop "hangs"
        assert dog.tripped and device.received[-1] == "S" and device.rods[0].velocity == 0.0
        rods.drive("keeper", 0.3)  # refused while tripped: nothing reaches the driver
        assert device.received[-1] == "S" and rods.n_refused == 1
        dog.kick()
        rods.drive("keeper", 0.3)
        assert device.received[-1] == "V 0 300" and device.rods[0].velocity == 0.3


def test_limits_reach_the_wire(device):
    rods = SafeRods(_serial(device), WallClock(), RodLimits(max_velocity=0.5))
    rods.set_counts_range({"keeper": (0.0, 3000.0)})
    rods.drive("defence", -2.0)
    rods.move_to("keeper", 99999.0)
    rods.set_angle("attack", 10.0)
    assert device.received[-3:] == ["V 1 -500", "M 0 3000", "A 3 3142"]
    rods.close()


def test_a_quiet_host_stops_the_rods_until_its_next_call(clock):
    """kick_on_calls (calibration: no loop to kick it): silence stops, the next call resumes."""
    inner = LoggingRods()
    rods = SafeRods(inner, clock, RodLimits(min_interval_s=0.0))
    dog = rods.watchdog(1.0, kick_on_calls=True)
    rods.drive("keeper", -0.25)
    for _ in range(50):  # a sweep: polling every 10 ms keeps it quiet
        clock.sleep(0.01)
        rods.read_encoders()
        assert not dog.check()
    clock.sleep(1.5)  # the host hangs (a camera that never returns)
    assert dog.check() and inner.commands[-1] == ("stop", None, None)
    rods.move_to("keeper", 10.0)  # the next command is obeyed, no kick needed
    assert inner.commands[-1] == ("move_to", "keeper", 10.0) and rods.n_refused == 0
