"""Record a session's frames, encoder readings and commands; replay it deterministically.

It wraps any :class:`~foosworld.interfaces.FrameSource` and :class:`~foosworld.interfaces.Rods`
— the simulator's as well as real hardware's — so it lives beside both, not inside either.


:class:`Recorder` wraps a :class:`FrameSource` and a :class:`Rods` (:class:`RecordingFrames`,
:class:`RecordingRods`) and writes everything that passes through them to a folder;
:class:`Replay` reads the folder back as a FrameSource + Rods + Clock, so calibration (or
tracking) runs offline on a live session, with the same results.

Format (version 1; docs/hardware.md has it in full)::

    DIR/meta.json        {"format": "foosworld-recording", "format_version": 1, "software": …,
                          "image_size_px": [W, H], "roles": [...], "image_format": "png",
                          "t_start": …, "t_end": …, "counts": {kind: n}, …}
    DIR/events.jsonl     one JSON object a line, in the order things happened; every one has
                         "t" (the session clock, seconds, when the call returned) and "kind":
      frame        {"seq", "index", "timestamp_s", "roi_px": [0, 0, W, H], "file"}
      roi          same, "roi_px" the clipped region, plus "request_px" as asked
      frame_error  {"request": "grab"|"roi", "request_px"?, "message"}
      encoders     {"counts": {role: raw counts}}
      command      {"op": "drive"|"move_to"|"set_angle"|"stop", "role", "value"}
      error        {"op", "message"}   (a rod call that raised)
      frame_dropped  as frame/roi without "seq" and "file", "request": "grab"|"roi"
                   (the writer was behind: see below)
      note         {"message"}
    DIR/frames/000000.png …   one image per frame event ("file" is relative to DIR)

Writing. A background thread encodes the images and writes the lines, in call order; the
caller only stamps the time, copies the image and enqueues (a few µs for an ROI, about a
millisecond for a full frame). Events are never dropped; a frame is, when the images
waiting for the writer would exceed ``max_pending_mb`` — then a ``frame_dropped`` event
takes its place and the drop is counted and logged. A writer failure is logged when it
happens and raised by ``Recorder.close`` (:class:`RecordingError`).

Replay semantics. The replay clock starts at ``t_start`` and advances only as the consumer
sleeps (and, if a looked-up event lies later than now, to that event: the live call took
that long). ``grab`` returns the recorded full frame nearest in time, ``grab_roi`` the
nearest recorded frame or ROI that contains the request, cropped to it; ``read_encoders`` the
nearest reading. Several events at one instant (the simulator grabs and reads without time
passing) are handed out in their recorded order. Commands are accepted, checked and logged,
never acted on. A simulator recording therefore replays exactly; a wall-clock one replays
the same data at nearly the same moments.
"""

from foosworld.recording.record import (
    FORMAT_NAME,
    FORMAT_VERSION,
    Recorder,
    RecordingError,
    RecordingFrames,
    RecordingRods,
)
from foosworld.recording.replay import Replay, ReplayClock, ReplayFrames, ReplayRods

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Recorder",
    "RecordingError",
    "RecordingFrames",
    "RecordingRods",
    "Replay",
    "ReplayClock",
    "ReplayFrames",
    "ReplayRods",
]
