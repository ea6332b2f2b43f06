"""Conversion of results to JSON-ready data (numpy arrays, NaN/Inf, complex, enums, results)."""

from __future__ import annotations

import enum

import numpy as np

__all__ = ["jsonable"]


def jsonable(v):
    """Recursively turn ``v`` into JSON-ready data; non-finite floats become ``None``.

    Enumerations become their values, objects with a ``to_dict()`` (lqempc's
    results) their dictionaries.
    """
    if isinstance(v, enum.Enum):
        return jsonable(v.value)
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (complex, np.complexfloating)):
        return float(v.real) if abs(v.imag) < 1e-14 else {"re": float(v.real), "im": float(v.imag)}
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (np.floating, float)):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if hasattr(v, "to_dict") and callable(v.to_dict):
        return jsonable(v.to_dict())
    return v
