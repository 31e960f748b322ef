"""JSON that every parser reads, for every command's machine-readable output."""

from __future__ import annotations

import json
import math

import numpy as np


def plain(v):
    """``v`` with numpy types and tuples made JSON's own, floats rounded to 12 significant
    digits (no 0.35000000000000003) and a non-finite float made null (JSON has no NaN)."""
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return float(f"{v:.12g}") if math.isfinite(v) else None
    return v


def dumps(obj, **kwargs) -> str:
    """``json.dumps`` of ``plain(obj)``; it never writes NaN or Infinity."""
    return json.dumps(plain(obj), allow_nan=False, **kwargs)
