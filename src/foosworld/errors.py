"""Errors a user can act on. The CLI prints their message (which says what to fix) and exits 2.

They live here, outside the device packages, so that naming an error never loads the
simulator or the hardware drivers (the seam of :mod:`foosworld.interfaces`).
"""

from __future__ import annotations

from foosworld.interfaces import FrameError
from foosworld.topology import TableLayoutError


class CalibrationError(RuntimeError):
    """Calibration could not produce a trustworthy model; the message says why and what to do."""


class EncoderError(CalibrationError):
    """A rod's encoder never changed or never settled during encoder calibration."""


class DeviceError(RuntimeError):
    """A motor driver could not be opened, did not answer, answered nonsense or refused a command."""


UserError = (TableLayoutError, CalibrationError, FrameError, ValueError, FileNotFoundError, DeviceError)
"""Exceptions the CLI reports as a one-line error instead of a traceback."""
