"""Plain JSON values from numpy arrays, enums and nested containers; nested dicts flattened."""
from __future__ import annotations

import enum
from typing import Any

import numpy as np


def jsonable(v: Any) -> Any:
    """``v`` with arrays as lists, numpy scalars as Python numbers and enums as their values."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, enum.Enum):
        return v.value
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    return v


def flat(d: dict, prefix: str = "") -> dict:
    """Nested dicts as one level of dotted keys: ``{"a": {"b": 1}}`` -> ``{"a.b": 1}``."""
    out = {}
    for k, v in d.items():
        out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out
