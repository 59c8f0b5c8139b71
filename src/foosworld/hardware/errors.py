"""Errors of real hardware that a user can act on (the message says what to check)."""

from __future__ import annotations


class DeviceError(RuntimeError):
    """A motor driver could not be opened, did not answer, answered nonsense or refused a command."""
