"""JSON that every parser reads, for every command's machine-readable output."""

from __future__ import annotations

import json
import math
from pathlib import Path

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


SCHEMAS = Path(__file__).resolve().parent / "schema"  # observation and answer, JSON Schema


def answer(method: str, threshold: float, pairs, confidence, n_a: int, n_b: int,
           relative_pose: dict | None = None, correct=None) -> dict:
    """One pair's answer in the form of ``schema/answer.schema.json``: its matches, each with a
    confidence (and, given ``correct``, whether it is a true one), and each side's objects left
    unmatched (non-covisible)."""
    rows = [{"a": int(i), "b": int(j), "confidence": float(c)}
            for (i, j), c in zip(np.asarray(pairs).reshape(-1, 2), confidence, strict=True)]
    if correct is not None:
        for row, ok in zip(rows, correct, strict=True):
            row["correct"] = bool(ok)
    out = {"method": method, "threshold": float(threshold), "matches": rows,
           "non_covisible_a": sorted(set(range(n_a)) - {r["a"] for r in rows}),
           "non_covisible_b": sorted(set(range(n_b)) - {r["b"] for r in rows})}
    if relative_pose is not None:
        out["relative_pose"] = relative_pose
    return out
