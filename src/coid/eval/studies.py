"""The numbers behind the report's figures: threshold curves, reliability bins, latency, and their
95 % bootstrap intervals over runs (the run is the unit of resampling, as in the table).
"""

from __future__ import annotations

import time

import numpy as np

from coid.data.types import Pair
from coid.eval import metrics
from coid.eval.protocol import best_on_grid
from coid.matchers.base import Matcher


def threshold_curve(counts: np.ndarray, runs: np.ndarray, grid: np.ndarray,
                    n_boot: int, seed: int) -> dict:
    """Pooled P, R, F1 over ``grid`` with bootstrap bands; ``best`` is the threshold that
    ``protocol.fit_threshold`` picks from the same counts (``best_on_grid``)."""
    best, best_f1, pooled = best_on_grid(counts, grid)
    _, rc = metrics.per_run(counts, runs)
    lo, hi = metrics.bootstrap_prf(rc, n_boot, seed)
    return {"grid": np.asarray(grid, float), "prf": pooled, "lo": lo, "hi": hi,
            "best": best, "best_f1": best_f1}


def ap_interval(confidence: list[np.ndarray], correct: list[np.ndarray], n_truth: np.ndarray,
                runs: np.ndarray, n_boot: int = 1000,
                seed: int = 0) -> tuple[float, float] | None:
    """95 % interval of the average precision (AUC), runs resampled; one entry per pair; None
    with fewer than two runs (one run has a single resample)."""
    names, inv = np.unique(runs, return_inverse=True)
    if len(names) < 2:
        return None
    conf = [np.concatenate([confidence[i] for i in np.flatnonzero(inv == k)] or [np.zeros(0)])
            for k in range(len(names))]
    corr = [np.concatenate([correct[i] for i in np.flatnonzero(inv == k)] or [np.zeros(0, bool)])
            for k in range(len(names))]
    truth = np.array([n_truth[inv == k].sum() for k in range(len(names))])
    rng = np.random.default_rng(seed)
    aps = []
    for _ in range(n_boot):
        d = rng.integers(0, len(names), len(names))
        aps.append(metrics.pr_curve(np.concatenate([conf[k] for k in d]),
                                    np.concatenate([corr[k] for k in d]),
                                    int(truth[d].sum()))[2])
    lo, hi = np.percentile(aps, [2.5, 97.5])
    return float(lo), float(hi)


def reliability(confidence: list[np.ndarray], correct: list[np.ndarray], runs: np.ndarray,
                n_bins: int = 10, n_boot: int = 1000, seed: int = 0) -> dict:
    """Retrieved matches binned by confidence: mean confidence, observed precision (with a
    bootstrap band over runs), count per bin, and the expected calibration error."""
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    rows = []
    for conf, ok in zip(confidence, correct):
        b = np.clip(np.digitize(conf, edges[1:-1]), 0, n_bins - 1)
        c = np.zeros((n_bins, 3))
        np.add.at(c[:, 0], b, ok.astype(float))
        np.add.at(c[:, 1], b, 1.0)
        np.add.at(c[:, 2], b, conf)
        rows.append(c)
    per_pair = np.stack(rows) if rows else np.zeros((0, n_bins, 3))
    tot = per_pair.sum(0)
    n = tot[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        prec = np.where(n > 0, tot[:, 0] / n, np.nan)
        mean_conf = np.where(n > 0, tot[:, 2] / n, np.nan)
    names, inv = np.unique(runs, return_inverse=True)
    lo = hi = np.full(n_bins, np.nan)
    if len(names):
        rc = np.stack([per_pair[inv == k].sum(0) for k in range(len(names))])  # [R, bins, 3]
        idx = np.random.default_rng(seed).integers(0, len(names), (n_boot, len(names)))
        s = rc[idx].sum(1)  # [B, bins, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            draws = np.where(s[..., 1] > 0, s[..., 0] / s[..., 1], np.nan)
        ok = n > 0
        lo, hi = np.full(n_bins, np.nan), np.full(n_bins, np.nan)
        if ok.any():
            lo[ok], hi[ok] = np.nanpercentile(draws[:, ok], [2.5, 97.5], axis=0)
    total = n.sum()
    ece = float(np.nansum(n / max(total, 1) * np.abs(prec - mean_conf))) if total else 0.0
    return {"edges": edges, "confidence": mean_conf, "precision": prec, "lo": lo, "hi": hi,
            "count": n.astype(int), "ece": ece}


def latency_ms(matcher: Matcher, pairs: list[Pair], threshold: float, n: int = 20) -> float:
    """Median milliseconds of one pair's prepare + decide, over up to ``n`` pairs, after a
    warm-up."""
    if not pairs:
        return float("nan")
    chosen = pairs[:n]
    matcher.decide(matcher.prepare(chosen[0]), threshold)
    times = []
    for p in chosen:
        t0 = time.perf_counter()
        matcher.decide(matcher.prepare(p), threshold)
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))
