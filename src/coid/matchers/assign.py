"""One-to-one assignment of a cost matrix with a gate.

The gate belongs inside the assignment: Hungarian on costs clipped at the gate is the assignment
with a dustbin row and column of cost ``gate``, so an object with no partner never pulls a true
pair apart. ``filter-after`` (Hungarian on raw costs, then drop pairs over the gate) is kept only
to show how much worse it is.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from coid.data.types import Matches

ASSIGNMENTS = ("clipped", "filter-after")
BIG = 1e6  # stands in for a forbidden (infinite) cost; must stay finite for the solver


def assign(cost: np.ndarray, gate: float, mode: str = "clipped") -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns retrieved under ``gate`` from an [n, m] cost (inf = forbidden)."""
    if cost.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if mode == "clipped":
        solve = np.minimum(cost, gate)
    elif mode == "filter-after":
        solve = np.minimum(cost, BIG)
    else:
        raise ValueError(f"unknown assignment {mode!r}, expected one of {ASSIGNMENTS}")
    r, c = linear_sum_assignment(solve)
    keep = cost[r, c] < gate
    return r[keep].astype(np.int64, copy=False), c[keep].astype(np.int64, copy=False)


def gated_matches(cost: np.ndarray, gate: float, mode: str = "clipped", extra=None) -> Matches:
    """Matches from a cost matrix: confidence 1 - cost/gate, scores -cost."""
    r, c = assign(cost, gate, mode)
    conf = np.clip(1.0 - cost[r, c] / gate, 0.0, 1.0) if len(r) else np.zeros(0)
    return Matches(np.stack([r, c], 1), conf, -np.minimum(cost, BIG), extra or {})


def hungarian(Y: np.ndarray, rows: np.ndarray | None = None, extra: dict | None = None
              ) -> Matches:
    """One-to-one matches maximising ΣY_ij over ``rows`` (all rows by default); confidence Y_ij."""
    rows = np.arange(len(Y)) if rows is None else rows
    extra = {} if extra is None else extra
    if len(rows) == 0 or Y.shape[1] == 0:
        return Matches(np.zeros((0, 2), np.int64), np.zeros(0), Y, extra)
    r, c = linear_sum_assignment(-Y[rows].astype(np.float64))
    pairs = np.stack([rows[r], c], 1).astype(np.int64)
    return Matches(pairs, Y[pairs[:, 0], pairs[:, 1]].astype(np.float64), Y, extra)


def confident_hungarian(Y: np.ndarray, tau: float) -> Matches:
    """Hungarian on every row, then matches with Y_ij < τ dropped: the only threshold a
    matcher without covisibility handling can have (τ = 0 keeps them all)."""
    m = hungarian(Y)
    keep = m.confidence >= tau
    return Matches(m.pairs[keep], m.confidence[keep], Y, m.extra)
