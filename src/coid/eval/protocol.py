"""The one evaluation engine: fit a matcher's threshold on calibration runs, report on others.

``evaluate`` is what ``coid evaluate``, ``coid table``, ``coid report`` (every study) and the
training loop's dev check call. The threshold (gate or θ) is the argmax of pooled F1 on the
calibration pairs over the matcher's ``grid()`` (the first on ties); calibration and report data
must not share a run; with no calibration the method's stored default is used, and the summary
says which (``threshold_source``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coid.data import executor
from coid.data.encounter import encounter
from coid.data.npz import PairSet, runs_text
from coid.data.progress import progress
from coid.data.types import CLASS_NAMES, DataError, Pair
from coid.eval import metrics, pose
from coid.matchers.base import Matcher

RANGE_BINS = (0.0, 15.0, 30.0, 45.0, 60.0, np.inf)


@dataclass
class Outcome:
    """One pair's result against its ground truth."""

    pair_id: int
    run: str
    gt: np.ndarray  # [g, 2]
    pred: np.ndarray  # [k, 2]
    confidence: np.ndarray  # [k]
    correct: np.ndarray  # [k] bool
    scores: np.ndarray  # [n, m]
    gt_matrix: np.ndarray  # [n, m] 0/1
    label_a: np.ndarray  # [n] class of a's objects
    range_a: np.ndarray  # [n] bird's-eye distance of a's objects from a's camera
    extra: dict = field(default_factory=dict)
    encounter: str = ""  # coid.data.encounter: same arm, crossing, opposite
    pose_error: object = None  # coid.eval.pose.PoseError; None where the truth defines no pose

    def counts(self) -> tuple[int, int, int]:
        return int(self.correct.sum()), len(self.pred), len(self.gt)


@dataclass
class Evaluation:
    """What ``evaluate`` returns: the summary (every number of ``coid evaluate --json``), each
    pair's outcome, and, where asked for (``keep``), the pairs and their prepared outputs (to
    scan other thresholds without rerunning the matcher); the threshold fit."""

    summary: dict
    outcomes: list[Outcome]
    pairs: list[Pair]
    prepared: list | None = None
    fit: dict | None = None  # fit_threshold's answer on the calibration data


def outcome(pair: Pair, m, with_encounter: bool = True, pose_truth: str = "fit") -> Outcome:
    gt = pair.ground_truth()
    return Outcome(pair.pair_id, pair.run, gt, m.pairs, m.confidence,
                   metrics.correct_flags(m.pairs, gt), m.scores, pair.gt_matrix(),
                   pair.a.labels_or_zeros(), np.linalg.norm(pair.a.bev, axis=1), m.extra,
                   encounter(pair) if with_encounter else "",
                   pose.pose_error(pair, m.extra.get("relative_pose"), pose_truth))


def counts_of(outcomes: list[Outcome]) -> np.ndarray:
    return np.array([o.counts() for o in outcomes], np.int64).reshape(-1, 3)


def prepare_all(matcher: Matcher, data: PairSet | list[Pair], desc: str, show: bool = True,
                chunk: int = 256, bar=None):
    """(pairs, prepared outputs, seconds spent preparing), in chunks of ``chunk`` pairs.

    ``bar``: a progress bar of the caller's to advance (and leave open) instead of a new one.
    """
    pairs, prepared, spent = [], [], 0.0
    for block, prep, seconds in prepare_blocks(matcher, data, desc, show, chunk, bar):
        pairs.extend(block)
        prepared.extend(prep)
        spent += seconds
    return pairs, prepared, spent


def prepare_blocks(matcher: Matcher, data: PairSet | list[Pair], desc: str, show: bool = True,
                   chunk: int = 256, bar=None):
    """Yields (pairs, prepared outputs, seconds) block by block, ``chunk`` pairs each (with
    ``--executor ray``, one block of all, prepared by Ray tasks)."""
    own_bar = bar is None
    if own_bar:
        bar = progress(None, len(data), desc, show)
    else:
        bar.set_postfix_str(desc, refresh=True)
    if executor.current().distributed:  # --executor ray: chunks of pairs as Ray tasks
        from coid.eval import distributed

        yield distributed.prepare_all(matcher, data, desc, bar, chunk)
    else:
        it = iter(data) if isinstance(data, list) else data.pairs()
        while True:
            block = [p for _, p in zip(range(chunk), it)]
            if not block:
                break
            for pair in block:
                matcher.check(pair)
            t0 = time.perf_counter()
            prepared = matcher.prepare_many(block)
            seconds = time.perf_counter() - t0
            bar.update(len(block))
            yield block, prepared, seconds
    if own_bar:
        bar.close()


def scan(matcher: Matcher, prepared: list, gts: list[np.ndarray], grid) -> np.ndarray:
    """[T, P, 3] per-pair counts at every threshold of ``grid``."""
    out = np.zeros((len(grid), len(prepared), 3), np.int64)
    for ti, t in enumerate(grid):
        for pi, (prep, gt) in enumerate(zip(prepared, gts)):
            out[ti, pi] = metrics.pair_counts(matcher.decide(prep, float(t)).pairs, gt)
    return out


def fit_threshold(matcher: Matcher, pairs: list[Pair], prepared: list) -> dict:
    """Scan the matcher's grid on calibration pairs; the argmax of pooled F1 wins (the first on
    ties). Also returns the per-pair counts [T, P, 3] and runs, for the report's bands."""
    grid = np.asarray(matcher.grid(), np.float64)
    gts = [p.ground_truth() for p in pairs]
    if not sum(len(g) for g in gts):
        runs = runs_text(sorted({p.run for p in pairs}))
        raise DataError(f"the calibration runs ({runs}) hold no true correspondence: a "
                        "threshold cannot be fit on them; calibrate on runs with covisible "
                        "objects, or give --threshold")
    counts = scan(matcher, prepared, gts, grid)
    threshold, f1, prf = best_on_grid(counts, grid)
    return {"threshold": threshold, "f1": f1, "grid": grid.tolist(),
            "grid_f1": [float(f) for f in prf[:, 2]], "counts": counts,
            "runs": np.array([p.run for p in pairs])}


def best_on_grid(counts: np.ndarray, grid) -> tuple[float, float, np.ndarray]:
    """The threshold of ``grid`` of the best pooled F1 over per-pair ``counts`` [T, P, 3] (the
    first on ties), that F1, and the pooled [T, 3] precision, recall and F1."""
    prf = metrics.prf_arrays(np.asarray(counts).sum(1))
    best = int(np.argmax(prf[:, 2]))
    return float(np.asarray(grid)[best]), float(prf[best, 2]), prf


def calibrate(matcher: Matcher, calib: PairSet, show: bool = True, bar=None) -> dict:
    pairs, prepared, _ = prepare_all(matcher, calib, f"calibrate {matcher.name}", show, bar=bar)
    return fit_threshold(matcher, pairs, prepared)


def check_disjoint(report: PairSet, calib: PairSet) -> None:
    """Refuse calibration data that shares runs with the report data: the same file, or
    another holding the same pairs (a copy, compared by content)."""
    same = Path(report.source).resolve() == Path(calib.source).resolve()
    shared = set(report.runs()) & set(calib.runs())
    if shared and not same:
        common = _fingerprints(report, shared) & _fingerprints(calib, shared)
        same = bool(common)
    if same and shared:
        raise DataError(f"calibration and report data share runs {sorted(shared)}: a threshold "
                        "must be fit on data the reported figure is not computed on")


def _fingerprints(ps: PairSet, runs: set) -> set[bytes]:
    """The bytes of each pair's positions, for the selected pairs of ``runs``."""
    pos, ptr, run_of = ps.array("pos"), ps.array("graph_ptr"), ps.pair_runs()
    return {b"".join(np.ascontiguousarray(pos[ptr[g]:ptr[g + 1]]).tobytes()
                     for g in ps.pair_graphs[k])
            for k in ps.index if run_of[k] in runs}


def evaluate(matcher: Matcher, data: PairSet | list[Pair], calib: PairSet | None = None,
             threshold: float | None = None, *, batch_average: bool = False, n_boot: int = 1000,
             breakdown: bool = True, seed: int = 0, show: bool = True, bar=None,
             keep: bool = False, prepared: list | None = None,
             pose_truth: str = "fit") -> Evaluation:
    """Fit (or take) the threshold, run the matcher on ``data`` and summarise it.

    ``n_boot`` 0 skips the intervals (drawn with ``seed``) and ``breakdown`` False the
    per-class, per-range and per-encounter rates (a training loop's quick check); ``keep`` keeps
    the prepared outputs; ``prepared`` gives them for ``data`` (a list of pairs then), computed
    by the caller. ``pose_truth``: what the pose figures are measured against (``pose.TRUTHS``).
    """
    fit = None
    if not len(data):
        raise DataError(f"{getattr(data, 'source', 'the report data')}: holds no pair")
    if threshold is not None:
        if not np.isfinite(threshold):
            raise DataError(f"threshold {threshold}: must be a finite number")
        source = "given"
    elif calib is not None:
        if isinstance(data, PairSet):
            check_disjoint(data, calib)
        fit = calibrate(matcher, calib, show, bar)
        threshold = fit["threshold"]
        source = f"calibrated on runs {runs_text(calib.runs())} of {calib.source}"
    else:  # the stored default of the weights this input takes (coid*: with or without HOG)
        first = data[0] if isinstance(data, list) else next(data.pairs(), None)
        threshold = matcher.threshold if first is None else matcher.threshold_for(first)
        source = "stored default"
    matcher.threshold = threshold

    # block by block: each block's pairs and prepared outputs are let go once decided (unless
    # kept), so that a large shard set is evaluated without sitting in memory whole
    blocks = prepare_blocks(matcher, data, f"evaluate {matcher.name}", show, bar=bar) \
        if prepared is None else [(list(data), prepared, 0.0)]
    pairs, kept, outcomes, spent = [], [], [], 0.0
    for block, prep, seconds in blocks:
        t0 = time.perf_counter()
        decided = [matcher.decide(p, threshold) for p in prep]
        spent += seconds + time.perf_counter() - t0
        outcomes.extend(outcome(pair, m, breakdown, pose_truth)
                        for pair, m in zip(block, decided))
        if keep:
            pairs.extend(block)
            kept.extend(prep)
    summary = summarize(outcomes, n_boot=n_boot, batch_average=batch_average,
                        breakdown=breakdown, seed=seed)
    runs = sorted({o.run for o in outcomes}) if isinstance(data, list) else data.runs()
    summary.update({"method": matcher.name, "threshold_name": matcher.threshold_name,
                    "threshold_label": matcher.threshold_label,
                    "threshold": float(threshold), "threshold_source": source,
                    "pairs_per_s": len(outcomes) / spent if spent > 0 else float("inf"),
                    "data": getattr(data, "source", "<pairs>"), "runs": runs_text(runs)})
    if fit is not None:
        summary["calibration_f1"] = fit["f1"]
    return Evaluation(summary, outcomes, pairs, kept if keep else None, fit)


AUTHORS_SOURCE = "chosen on the report set, not held out"
PROTOCOLS = ("coid", "authors")


def evaluate_authors(matcher: Matcher, data: PairSet | list[Pair], *, batch: int = 500,
                     breakdown: bool = True, show: bool = True, bar=None,
                     prepared: list | None = None, keep: bool = False,
                     pose_truth: str = "fit") -> Evaluation:
    """The authors' protocol (``test_rural_ours.py``): P and R per batch of ``batch`` pairs in
    file order, averaged over batches, F1 = 2·P̄·R̄/(P̄+R̄); the threshold swept over
    ``matcher.authors_grid()`` on these same pairs and the best kept (the first on ties). Its
    figure is optimistic by construction: no threshold is held out. The summary's precision,
    recall and f1 are those batch figures; ``pooled`` holds the pooled rates at that threshold.
    """
    if prepared is None:
        pairs, prepared, spent = prepare_all(matcher, data, f"evaluate {matcher.name}", show,
                                             bar=bar)
    else:
        pairs, spent = list(data), 0.0
    grid = np.asarray(matcher.authors_grid(), np.float64)
    counts = scan(matcher, prepared, [p.ground_truth() for p in pairs], grid)
    bp, br, bf = metrics.batch_averaged(counts, batch)
    best = int(np.argmax(bf))
    ev = evaluate(matcher, pairs, threshold=float(grid[best]), n_boot=0, breakdown=breakdown,
                  show=False, keep=keep, prepared=prepared, pose_truth=pose_truth)
    s = ev.summary
    s["pooled"] = {k: s[k] for k in ("precision", "recall", "f1")}
    s.update({"protocol": "authors", "precision": float(bp[best]), "recall": float(br[best]),
              "f1": float(bf[best]), "threshold_source": AUTHORS_SOURCE, "batch_pairs": batch,
              "authors_grid": grid.tolist(), "authors_grid_f1": [float(f) for f in bf],
              "pairs_per_s": len(pairs) / spent if spent > 0 else float("inf")})
    if isinstance(data, PairSet):
        s["data"], s["runs"] = data.source, runs_text(data.runs())
    return ev


def summarize(outcomes: list[Outcome], n_boot: int = 1000, batch_average: bool = False,
              breakdown: bool = True, seed: int = 0) -> dict:
    counts = counts_of(outcomes)
    p, r, f = metrics.pooled(counts)
    conf = np.concatenate([o.confidence for o in outcomes]) if outcomes else np.zeros(0)
    corr = np.concatenate([o.correct for o in outcomes]) if outcomes else np.zeros(0, bool)
    n_truth = int(counts[:, 2].sum())
    _, _, ap = metrics.pr_curve(conf, corr, n_truth)
    all_s = np.concatenate([o.scores.ravel() for o in outcomes]) if outcomes else np.zeros(0)
    all_y = np.concatenate([o.gt_matrix.ravel() for o in outcomes]) if outcomes else np.zeros(0)
    out = {"n_pairs": len(outcomes), "n_truth": n_truth, "n_retrieved": int(counts[:, 1].sum()),
           "n_correct": int(counts[:, 0].sum()), "precision": p, "recall": r, "f1": f, "auc": ap,
           "auc_all_entries": metrics.average_precision_all_entries(all_s, all_y)}
    if n_boot:
        runs = np.array([o.run for o in outcomes])
        out["ci95"] = metrics.bootstrap_runs(counts, runs, n_boot, seed)
        note = metrics.interval_note(len(set(runs.tolist())))
        if note:
            out["ci95_note"] = note
    if batch_average:
        bp, br, bf = metrics.batch_averaged(counts)
        out["batch_averaged"] = {"precision": bp, "recall": br, "f1": bf}
    pose_summary = pose.of_outcomes(outcomes)
    if pose_summary is not None:  # methods that return relative_pose: RRE, RTE, success
        out["pose"] = pose_summary
    if breakdown:
        for by in ("class", "range", "encounter"):
            out[f"by_{by}"] = rates_by(outcomes, by)
    return out


def rates_by(outcomes: list[Outcome], by: str) -> dict:
    """Precision, recall, F1 per class (of vehicle a's object), per range bin or per encounter."""
    def key(o, idx):
        if by == "encounter":
            return [o.encounter] * len(idx)
        if by == "class":
            return [CLASS_NAMES.get(int(v), str(int(v))) for v in o.label_a[idx]]
        bins = np.digitize(o.range_a[idx], RANGE_BINS[1:-1])
        return [_range_name(b) for b in bins]

    acc: dict[str, list[int]] = {}
    for o in outcomes:
        for k, ok in zip(key(o, o.pred[:, 0]), o.correct):
            c = acc.setdefault(k, [0, 0, 0])
            c[0] += int(ok)
            c[1] += 1
        for k in key(o, o.gt[:, 0]):
            acc.setdefault(k, [0, 0, 0])[2] += 1
    return {k: dict(zip(("precision", "recall", "f1"), metrics.prf(*v)), n_truth=v[2])
            for k, v in sorted(acc.items())}


def _range_name(b: int) -> str:
    lo, hi = RANGE_BINS[b], RANGE_BINS[b + 1]
    return f"{lo:.0f}-{hi:.0f} m" if np.isfinite(hi) else f">{lo:.0f} m"
