"""The current world model, swapped whole and atomically (METHOD §7, part 3).

The play loop reads :attr:`ModelRef.current` once per iteration and uses that one
object for the whole iteration, so it never mixes an old camera with new ratios. The
world-model update builds a new :class:`~foosworld.world.WorldModel` beside the old and
publishes it with :meth:`ModelRef.swap`; in Python a reference assignment is atomic, so
the loop needs no lock.
"""

from __future__ import annotations

from dataclasses import replace

from foosworld.world import WorldModel


class ModelRef:
    """Holds the model in use; ``swap`` publishes a newer one."""

    def __init__(self, world: WorldModel) -> None:
        self._world = world
        self.swaps = 0

    @property
    def current(self) -> WorldModel:
        return self._world

    def swap(self, world: WorldModel) -> WorldModel:
        """Publish ``world`` with the next version number; returns what was published."""
        published = replace(world, version=self._world.version + 1)
        self._world = published
        self.swaps += 1
        return published
