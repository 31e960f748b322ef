"""CoID metrics as the paper defines them, pooled over pairs by default.

precision = correct retrieved / retrieved, recall = correct retrieved / ground-truth
correspondences, F1 their harmonic mean. Counting is per pair; figures pool the counts.
"""

from __future__ import annotations

import numpy as np


def correct_flags(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """[k] bool: which predicted index pairs [k, 2] are ground-truth pairs [g, 2]."""
    if len(pred) == 0 or len(gt) == 0:
        return np.zeros(len(pred), bool)
    key = lambda p: p[:, 0].astype(np.int64) * 1_000_003 + p[:, 1]  # noqa: E731
    return np.isin(key(pred), key(gt))


def prf(correct: float, retrieved: float, truth: float) -> tuple[float, float, float]:
    p = correct / retrieved if retrieved else 0.0
    r = correct / truth if truth else 0.0
    f = 2 * p * r / (p + r) if p + r else 0.0
    return p, r, f


def pooled(counts: np.ndarray) -> tuple[float, float, float]:
    """(precision, recall, F1) of [P, 3] per-pair counts (correct, retrieved, truth)."""
    c, n, g = counts.sum(0) if len(counts) else (0, 0, 0)
    return prf(c, n, g)


def batch_averaged(counts: np.ndarray, batch: int = 500) -> tuple[float, float, float]:
    """The authors' evaluation: P, R and F1 per batch of ``batch`` pairs, averaged over batches."""
    rows = [pooled(counts[i:i + batch]) for i in range(0, len(counts), batch)]
    return tuple(float(v) for v in np.mean(rows, axis=0)) if rows else (0.0, 0.0, 0.0)


def pr_curve(confidence: np.ndarray, correct: np.ndarray, n_truth: int):
    """Precision and recall as the retrieved matches are taken by falling confidence.

    Returns (precision [k], recall [k], average precision). Recall counts every ground-truth
    pair, so the curve ends at the operating point's recall; AP is sum (R_k - R_k-1) P_k.
    """
    order = np.argsort(-confidence, kind="stable")
    hits = correct[order].astype(np.float64)
    tp = np.cumsum(hits)
    precision = tp / np.arange(1, len(hits) + 1)
    recall = tp / max(n_truth, 1)
    ap = float(np.sum(np.diff(np.concatenate([[0.0], recall])) * precision))
    return precision, recall, ap


def average_precision_all_entries(scores: np.ndarray, labels: np.ndarray) -> float:
    """The authors' variant: every score-matrix entry ranked against its 0/1 label (as
    scikit-learn's average_precision_score does, ties broken by grouping)."""
    if labels.sum() == 0:
        return 0.0
    order = np.argsort(-scores, kind="stable")
    s, y = scores[order], labels[order].astype(np.float64)
    last = np.r_[np.flatnonzero(np.diff(s)), len(s) - 1]  # end of each tie group
    tp = np.cumsum(y)[last]
    precision = tp / (last + 1)
    recall = tp / y.sum()
    return float(np.sum(np.diff(np.concatenate([[0.0], recall])) * precision))


def bootstrap_runs(counts: np.ndarray, runs: np.ndarray, n_boot: int = 1000, seed: int = 0):
    """95 % intervals of (precision, recall, F1), resampling whole runs with replacement.

    Frames of one run are consecutive and correlated, so the run is the unit of resampling.
    Returns a dict name -> (low, high).
    """
    names = np.unique(runs)
    per_run = (np.stack([counts[runs == r].sum(0) for r in names]) if len(names)
               else np.zeros((0, 3)))
    rng = np.random.default_rng(seed)
    draws = np.array([pooled(per_run[rng.integers(0, len(names), len(names))])
                      for _ in range(n_boot)]) if len(names) else np.zeros((1, 3))
    lo, hi = np.percentile(draws, [2.5, 97.5], axis=0)
    return {k: (float(lo[i]), float(hi[i])) for i, k in enumerate(("precision", "recall", "f1"))}
