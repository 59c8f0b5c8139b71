"""Errors a user can act on. The CLI prints their message (which says what to fix) and exits 2."""

from __future__ import annotations

from foosworld.interfaces import FrameError
from foosworld.topology import TableLayoutError


class CalibrationError(RuntimeError):
    """Calibration could not produce a trustworthy model; the message says why and what to do."""


class EncoderError(CalibrationError):
    """A rod's encoder never changed or never settled during encoder calibration."""


def _device_error() -> type[Exception]:
    from foosworld.hardware.errors import DeviceError

    return DeviceError


UserError = (TableLayoutError, CalibrationError, FrameError, ValueError, FileNotFoundError, _device_error())
"""Exceptions the CLI reports as a one-line error instead of a traceback."""
