"""Results as JSON: plain Python values from numpy arrays, numpy scalars and non-finite floats.

JSON has no NaN or infinity (``json.dumps`` would write the invalid tokens ``NaN`` and
``Infinity``), so a quantity that was not estimated becomes ``null``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def json_safe(x: Any) -> Any:
    """``x`` with dicts (keys as strings), lists, tuples and arrays made plain, NaN/inf → None."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, np.generic):
        return json_safe(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
