"""foosworld: an invariant-based, self-calibrating world model and player for football tables.

The pipeline, one sub-package a stage (see docs/architecture.md):
``topology`` → ``camera`` → ``calibration`` → ``vision`` → ``world`` → ``control`` →
``runtime``, with ``sim`` and ``hardware`` as two implementations of ``interfaces``.
"""

__version__ = "0.1.0"
