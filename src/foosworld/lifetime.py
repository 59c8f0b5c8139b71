"""Things that must be closed: motor drivers, cameras, recordings, video files, watchdogs.

``with thing:`` closes it on every exit — normal, Ctrl-C (KeyboardInterrupt) or an error.
If closing itself fails while an exception is already on its way (a driver that died is
both the error and the reason it cannot be stopped), the failure is logged and the first
exception propagates: it is the one that says what went wrong.
"""

from __future__ import annotations

import logging
from typing import Self

log = logging.getLogger(__name__)


class Closing:
    """Mixin: ``__enter__`` returns the object, ``__exit__`` calls :meth:`close` (see module)."""

    def close(self) -> None:
        raise NotImplementedError

    def closing_what(self) -> str:
        """What a failed close could not do, for the log (e.g. "stop the rods")."""
        return f"close the {type(self).__name__}"

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: object) -> None:
        try:
            self.close()
        except Exception:
            if exc is None:
                raise
            log.exception("could not %s while handling %s", self.closing_what(), type(exc).__name__)
