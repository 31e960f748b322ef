"""Where a matcher's correspondence errors are: false positives and false negatives counted by
class, range, covisible count, encounter, whether the pair's pose was right, and their kind.

A false positive is a predicted pair (i, j) that is not a true one; a false negative a true pair
the answer does not hold. Both are grouped by a's object i (its class, its bird's-eye distance
from a's camera), or by the pair they belong to (its covisible count, encounter, pose). The kind
tells the errors apart by what would close them:

- ``swap``: a predicted (i, j) where i or j has another true partner (a wrong partner; the true
  pair of i, where it has one, is then also a false negative of kind ``swapped``);
- ``spurious``: a predicted (i, j) where neither has a true partner (two non-covisible objects);
- ``missed``: a true pair (i, j) where the answer matches neither i nor j;
- ``swapped``: a true pair whose i or j the answer matched elsewhere.

The pose is ``right`` where every truly matched object of a lies within ``pose_tol`` metres of
where the pose fit on the true pairs puts it (``coid.eval.pose``), ``wrong`` beyond, and
``undefined`` where the truth defines no pose (fewer than two true pairs) or the method returns
none.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import CLASS_NAMES

BY = ("class", "range", "covisible", "encounter", "pose", "kind", "run")
PER_PAIR = ("covisible", "encounter", "pose", "run")


def pose_state(o, tol: float) -> str:
    e = o.pose_error
    if e is None or not len(e.object_m) or not np.all(np.isfinite(e.object_m)):
        return "undefined"
    return "right" if float(e.object_m.max()) < tol else "wrong"


def errors_of(o) -> list[tuple[str, int, str]]:
    """[(``"fp"`` or ``"fn"``, a's object index, kind), ...] of one outcome."""
    true = {(int(i), int(j)) for i, j in o.gt}
    true_a, true_b = {i for i, _ in true}, {j for _, j in true}
    pred = {(int(i), int(j)) for i, j in o.pred}
    pred_a, pred_b = {i for i, _ in pred}, {j for _, j in pred}
    out = []
    for i, j in sorted(pred - true):
        out.append(("fp", i, "swap" if i in true_a or j in true_b else "spurious"))
    for i, j in sorted(true - pred):
        out.append(("fn", i, "swapped" if i in pred_a or j in pred_b else "missed"))
    return out


def _key(o, by: str, i: int, kind: str, pose_tol: float) -> str:
    if by == "class":
        return CLASS_NAMES.get(int(o.label_a[i]), str(int(o.label_a[i])))
    if by == "range":
        from coid.eval.protocol import RANGE_BINS, _range_name  # the F1 by range's bins

        return _range_name(int(np.digitize(o.range_a[i], RANGE_BINS[1:-1])))
    if by == "covisible":
        return str(len(o.gt)) if len(o.gt) < 8 else "8+"
    if by == "encounter":
        return o.encounter or "unknown"
    if by == "pose":
        return pose_state(o, pose_tol)
    if by == "kind":
        return kind
    return o.run


def breakdown(outcomes, by: str, pose_tol: float = 2.0) -> dict:
    """{group: {"fp", "fn", "true" (true pairs in the group), "pairs" (pairs with an object in
    it), "f1_lost" (the pooled F1 the group's errors cost: F1 with them removed minus F1)},
    ..., "all": {...}}. Kind groups errors only, so its "true" is that of all."""
    if by not in BY:
        raise ValueError(f"--by {by}: expected one of {', '.join(BY)}")
    rows: dict[str, dict] = {}
    tp = n_pred = n_true = 0
    for o in outcomes:
        c, k, g = o.counts()
        tp, n_pred, n_true = tp + c, n_pred + k, n_true + g
        seen = set()
        for i, _ in o.gt:
            key = _key(o, by, int(i), "", pose_tol) if by != "kind" else None
            if key is not None:
                row = rows.setdefault(key, _empty())
                row["true"] += 1
                seen.add(key)
        for what, i, kind in errors_of(o):
            key = _key(o, by, i, kind, pose_tol)
            rows.setdefault(key, _empty())[what] += 1
            seen.add(key)
        for key in seen:
            rows[key]["pairs"] += 1
    fp, fn = n_pred - tp, n_true - tp
    out = {}
    for key, row in sorted(rows.items()):
        row["f1_lost"] = _f1(tp + row["fn"], fp - row["fp"], fn - row["fn"]) - _f1(tp, fp, fn)
        out[key] = row
    out["all"] = {"fp": fp, "fn": fn, "true": n_true, "pairs": len(outcomes),
                  "f1_lost": 1.0 - _f1(tp, fp, fn)}
    return out


def _empty() -> dict:
    return {"fp": 0, "fn": 0, "true": 0, "pairs": 0}


def _f1(tp: int, fp: int, fn: int) -> float:
    return 2 * tp / max(2 * tp + fp + fn, 1)


def describe(tables: dict, pose_tol: float) -> list[str]:
    """The lines ``coid errors`` prints."""
    lines = []
    for by, rows in tables.items():
        lines.append(f"by {by}" + (f" (right: every true partner within {pose_tol:g} m)"
                                   if by == "pose" else ""))
        for key, r in sorted(rows.items(), key=lambda kv: (kv[0] == "all", kv[0])):
            of = "" if by == "kind" and key != "all" else f"of {r['true']:5d} true pairs "
            lines.append(f"  {key:12}\tFP {r['fp']:4d}\tFN {r['fn']:4d}\t{of}in {r['pairs']:4d} "
                         f"pairs\tF1 lost {r['f1_lost']:.4f}")
    return lines
