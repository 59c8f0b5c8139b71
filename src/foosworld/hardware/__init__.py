"""Real hardware behind the interfaces (``foosworld.interfaces``): cameras, motor drivers, safety.
The simulator (``foosworld.sim``) is the other implementation; recording and replay, which wrap
either, are in :mod:`foosworld.recording`.

* :mod:`.cameras` — :class:`OpenCVCamera`, :class:`ImageFolderSource`, :class:`GenICamCamera`,
  :func:`open_camera` (the ``--camera`` spec).
* :mod:`.serial_rods` — :class:`SerialRods` (foosworld motor protocol 1 over a serial port),
  :class:`NoRods`, :func:`open_rods` (the ``--rods`` spec).
* :mod:`.safety` — :class:`SafeRods`: range/rate limits, watchdog, stop on exit.
* :mod:`.fake_driver` — a software motor driver on a pseudo-terminal (tests, dry runs).

docs/hardware.md is the user's and the firmware writer's guide.
"""

from foosworld.hardware.cameras import GenICamCamera, ImageFolderSource, OpenCVCamera, open_camera
from foosworld.hardware.errors import DeviceError
from foosworld.hardware.safety import RodLimits, SafeRods, counts_range_from_walls
from foosworld.hardware.serial_rods import NoRods, SerialRods, open_rods

__all__ = [
    "DeviceError",
    "GenICamCamera",
    "ImageFolderSource",
    "NoRods",
    "OpenCVCamera",
    "RodLimits",
    "SafeRods",
    "SerialRods",
    "counts_range_from_walls",
    "open_camera",
    "open_rods",
]
