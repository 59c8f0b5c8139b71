"""Errors of real hardware that a user can act on (the message says what to check).

:class:`DeviceError` is defined in :mod:`foosworld.errors`, so that the CLI can name it
without loading the hardware package.
"""

from __future__ import annotations

from foosworld.errors import DeviceError

__all__ = ["DeviceError"]
