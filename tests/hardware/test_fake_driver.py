"""``python -m foosworld.hardware.fake_driver``: help without side effects; a driver until Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from foosworld.hardware.serial_rods import SerialRods

COMMAND = [sys.executable, "-m", "foosworld.hardware.fake_driver"]


def test_help_prints_usage_and_starts_no_driver():
    out = subprocess.run([*COMMAND, "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: python -m foosworld.hardware.fake_driver")
    assert "--rods serial:PORT" in out.stdout and "Ctrl-C" in out.stdout
    assert "fake foosworld motor driver on" not in out.stdout  # no pty was opened


def test_bad_options_are_refused():
    out = subprocess.run([*COMMAND, "--rods", "0"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--rods must be at least 1" in out.stderr


def test_it_runs_a_driver_until_ctrl_c():
    if not hasattr(os, "openpty"):
        pytest.skip("pseudo-terminals need a POSIX system")
    # a shell's background job inherits SIGINT ignored (so would the driver): as in a terminal
    restore = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    proc = subprocess.Popen([*COMMAND, "--rods", "4"], stdout=subprocess.PIPE, text=True, preexec_fn=restore)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("fake foosworld motor driver on /dev/"), line
        port = line.split()[5]
        rods = SerialRods(port)
        assert rods.firmware == "P foosworld 1 4"
        assert set(rods.read_encoders()) == {"keeper", "defence", "midfield", "attack"}
        rods.close()
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
    assert rc == 0
