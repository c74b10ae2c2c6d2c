"""Values as strict JSON: NaN and infinities become null (JSON has no such numbers)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["column_list", "finite_or_none"]


def finite_or_none(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, NumPy scalars and arrays as
    Python numbers and lists, mappings and sequences converted item by item."""
    if isinstance(value, np.ndarray):
        return column_list(value) if value.ndim == 1 else [finite_or_none(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_none(v) for v in value]
    return value


def column_list(values) -> list:
    """A 1-D numeric array as a list of floats, None where not finite."""
    a = np.asarray(values, dtype=float)
    out = a.tolist()
    bad = np.flatnonzero(~np.isfinite(a))
    for i in bad.tolist():
        out[i] = None
    return out
