"""Make the synthetic-scene painters (``vision_synth``, ``ball_synthetic``) importable by the vision tests."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
