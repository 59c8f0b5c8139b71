"""Errors a user can act on. The CLI prints their message (which says what to fix) and exits 2."""

from __future__ import annotations

from foosworld.interfaces import FrameError
from foosworld.topology import TableLayoutError


class CalibrationError(RuntimeError):
    """Calibration could not produce a trustworthy model; the message says why and what to do."""


class EncoderError(CalibrationError):
    """A rod's encoder never changed or never settled during encoder calibration."""


UserError = (TableLayoutError, CalibrationError, FrameError, ValueError, FileNotFoundError)
"""Exceptions the CLI reports as a one-line error instead of a traceback."""
