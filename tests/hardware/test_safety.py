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
