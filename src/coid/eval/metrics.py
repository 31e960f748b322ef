"""CoID metrics as the paper defines them, pooled over pairs by default.

precision = correct retrieved / retrieved, recall = correct retrieved / ground-truth
correspondences, F1 their harmonic mean. Counting is per pair (``pair_counts``); figures pool
the counts. The 95 % intervals resample whole runs: frames of one run are consecutive and
correlated, so the run is the unit of resampling.
"""

from __future__ import annotations

import logging
import math

import numpy as np

log = logging.getLogger("coid")
MIN_RUNS_FOR_CI = 5  # below it the resamples are few: 4 runs give only 35 distinct ones


def correct_flags(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """[k] bool: which predicted index pairs [k, 2] are ground-truth pairs [g, 2]."""
    if len(pred) == 0 or len(gt) == 0:
        return np.zeros(len(pred), bool)
    key = lambda p: p[:, 0].astype(np.int64) * 1_000_003 + p[:, 1]  # noqa: E731
    return np.isin(key(pred), key(gt))


def pair_counts(pred: np.ndarray, gt: np.ndarray) -> tuple[int, int, int]:
    """(correct, retrieved, truth) of one pair's predicted [k, 2] against its truth [g, 2]."""
    return int(correct_flags(pred, gt).sum()), len(pred), len(gt)


def prf_arrays(counts: np.ndarray) -> np.ndarray:
    """[..., 3] (precision, recall, F1) of [..., 3] counts (correct, retrieved, truth); a rate
    with a zero denominator is 0."""
    c, n, g = (np.asarray(counts)[..., i].astype(np.float64) for i in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(n > 0, c / n, 0.0)
        r = np.where(g > 0, c / g, 0.0)
        f = np.where(p + r > 0, 2 * p * r / (p + r), 0.0)
    return np.stack([p, r, f], -1)


def prf(correct: float, retrieved: float, truth: float) -> tuple[float, float, float]:
    p, r, f = prf_arrays(np.array([correct, retrieved, truth]))
    return float(p), float(r), float(f)


def pooled(counts: np.ndarray) -> tuple[float, float, float]:
    """(precision, recall, F1) of [P, 3] per-pair counts (correct, retrieved, truth)."""
    return prf(*(np.asarray(counts).sum(0) if len(counts) else (0, 0, 0)))


def batch_averaged(counts: np.ndarray, batch: int = 500) -> tuple[float, float, float]:
    """The authors' evaluation (``test_rural_ours.py``): precision and recall pooled within each
    batch of ``batch`` pairs in file order, each averaged over the batches (P̄, R̄), and
    F1 = 2·P̄·R̄ / (P̄ + R̄), not the mean of the batches' F1. ``counts`` may be [..., P, 3]."""
    counts = np.asarray(counts)
    if counts.shape[-2] == 0:
        z = np.zeros(counts.shape[:-2])
        return (z, z, z) if z.ndim else (0.0, 0.0, 0.0)
    sums = np.stack([counts[..., i:i + batch, :].sum(-2)
                     for i in range(0, counts.shape[-2], batch)], -2)  # [..., batches, 3]
    prf_b = prf_arrays(sums)
    p, r = prf_b[..., 0].mean(-1), prf_b[..., 1].mean(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(p + r > 0, 2 * p * r / (p + r), 0.0)
    if f.ndim:
        return p, r, f
    return float(p), float(r), float(f)


def per_run(counts: np.ndarray, runs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(run names, [..., R, 3]) counts summed per run; ``counts`` is [..., P, 3]."""
    names, inv = np.unique(runs, return_inverse=True)
    out = np.zeros(counts.shape[:-2] + (len(names), counts.shape[-1]), np.int64)
    for k in range(len(names)):
        out[..., k, :] = counts[..., inv == k, :].sum(-2)
    return names, out


def bootstrap_prf(run_counts: np.ndarray, n_boot: int = 1000, seed: int = 0):
    """(low, high), each [..., 3], 95 % intervals of (P, R, F1) of [..., R, 3] per-run counts,
    whole runs resampled with replacement (the same draws for every leading index)."""
    n_runs = run_counts.shape[-2]
    if n_runs == 0:
        z = np.zeros(run_counts.shape[:-2] + (3,))
        return z, z
    draws = prf_arrays(run_counts[..., run_draws(n_runs, n_boot, seed), :].sum(-2))  # [..., B, 3]
    lo, hi = np.percentile(draws, [2.5, 97.5], axis=-2)
    return lo, hi


def run_draws(n_runs: int, n_boot: int, seed: int) -> np.ndarray:
    """[B, R] run indices of ``n_boot`` resamples of ``n_runs`` runs with replacement."""
    return np.random.default_rng(seed).integers(0, n_runs, (n_boot, n_runs))


def bootstrap_f1_difference(run_counts: np.ndarray, n_boot: int = 1000, seed: int = 0):
    """(low, high) 95 % interval of F1 of answer 1 minus F1 of answer 0, [2, R, 3] per-run
    counts of the same pairs, both answers resampled by the same draws of runs (paired; the
    draws of ``bootstrap_prf`` for the same seed)."""
    f = prf_arrays(run_counts[:, run_draws(run_counts.shape[-2], n_boot, seed), :].sum(-2))
    lo, hi = np.percentile(f[1, :, 2] - f[0, :, 2], [2.5, 97.5])
    return float(lo), float(hi)


def interval_note(n_runs: int) -> str | None:
    """Why an interval over ``n_runs`` runs is missing or rough, or None where it is neither: one
    run has a single resample (an interval of zero width says nothing), and n runs have only
    C(2n-1, n) distinct ones."""
    if n_runs < 2:
        return f"n/a ({n_runs} run{'s' if n_runs != 1 else ''})"
    if n_runs < MIN_RUNS_FOR_CI:
        return (f"{n_runs} runs: only {math.comb(2 * n_runs - 1, n_runs)} distinct resamples, "
                "the interval is rough")
    return None


def bootstrap_runs(counts: np.ndarray, runs: np.ndarray, n_boot: int = 1000, seed: int = 0):
    """95 % intervals of (precision, recall, F1) of [P, 3] per-pair counts, whole runs
    resampled; a dict name -> (low, high), or None with fewer than two runs (see
    ``interval_note``)."""
    _, rc = per_run(np.asarray(counts).reshape(-1, 3), np.asarray(runs))
    if rc.shape[-2] < 2:
        return None
    lo, hi = bootstrap_prf(rc, n_boot, seed)
    return {k: (float(lo[i]), float(hi[i])) for i, k in enumerate(("precision", "recall", "f1"))}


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
