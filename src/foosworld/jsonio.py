"""Results as JSON: plain Python values from numpy arrays, numpy scalars and non-finite floats.

JSON has no NaN or infinity (``json.dumps`` would write the invalid tokens ``NaN`` and
``Infinity``), so a quantity that was not estimated becomes ``null``.
"""

from __future__ import annotations

import dataclasses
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


def fields_dict(obj: Any, rename: dict[str, str] | None = None) -> dict[str, Any]:
    """A dataclass as a JSON-ready dict, one key per field (keys renamed by ``rename``); a
    field that holds a dataclass or a tuple of them is expanded the same way, by its own
    ``as_dict`` where it has one."""
    names = rename or {}
    return {names.get(f.name, f.name): _field_value(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def _field_value(v: Any) -> Any:
    if hasattr(v, "as_dict"):
        return v.as_dict()
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return fields_dict(v)
    if isinstance(v, list | tuple):
        return [_field_value(x) for x in v]
    return json_safe(v)
