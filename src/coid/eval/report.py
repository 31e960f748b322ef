"""``coid report``: the paper's experiments in one document (Table II, Fig. 4 and Fig. 5).

For every method: the threshold is fit on the calibration runs and the method runs once on the
report runs, both through the one engine (``protocol.evaluate``); the table, the PR curve, the
threshold study (the same grid on both data), the reliability diagram and the runtime come from
that pass. The noise studies rerun each method on an evenly spaced subset of the report pairs at
every noise level (``data.noise``), with the threshold fit on the clean calibration data and
kept fixed. The document itself is written section by section in ``sections.py``.

Writes ``OUT/report.md`` (figures linked from ``OUT/figures/``), ``OUT/report.html`` (the same
content, figures embedded) and ``OUT/report.json`` (every number). Same seed, same numbers
(timings excepted).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coid.data.jsonio import dumps
from coid.data.noise import NoiseSets, subset
from coid.data.npz import PairSet
from coid.data.progress import disabled_by_env
from coid.data.types import DataError
from coid.eval import plots, studies
from coid.eval.protocol import check_disjoint, evaluate, evaluate_authors, scan
from coid.eval.sections import (
    DEPTH_LEVELS,
    GNSS_LEVELS,
    PAPER_GNSS_SIGMA,
    PAPER_YAW_DEG,
    Context,
    document,
)
from coid.matchers.registry import available_methods, get_matcher


@dataclass
class ReportOptions:
    methods: list[str] | None = None  # default: every available method
    seed: int = 0
    depth_levels: tuple[float, ...] = DEPTH_LEVELS
    gnss_levels: tuple[float, ...] = GNSS_LEVELS
    yaw_deg_per_m: float = PAPER_YAW_DEG / PAPER_GNSS_SIGMA
    sweep_methods: list[str] | None = None  # default: all report methods
    sweep_max_pairs: int = 400  # 0: every report pair
    qualitative: int = 3
    qualitative_methods: list[str] | None = None
    n_boot: int = 1000
    threads: int | None = 1
    show: bool = True
    authors_protocol: bool = False  # Table II gains the authors'-protocol F1 column


@dataclass
class MethodResult:
    name: str
    threshold_name: str
    label: str
    needs_world: bool
    summary: dict
    outcomes: list
    report_curve: dict
    calib_curve: dict | None
    latency_ms: float
    auc_ci: tuple[float, float]
    reliability: dict
    depth: dict | None = None
    gnss: dict | None = None
    extra: dict = field(default_factory=dict)


def _set_threads(threads):
    """torch's CPU threads, where a learned method has imported torch."""
    torch = sys.modules.get("torch")
    if threads and torch is not None:
        torch.set_num_threads(threads)


def run_method(name: str, data: PairSet, calib: PairSet | None, opts: ReportOptions, bar,
               noise: NoiseSets | None) -> MethodResult:
    m = get_matcher(name)
    _set_threads(opts.threads)
    grid = np.asarray(m.grid(), np.float64)
    ev = evaluate(m, data, calib, n_boot=opts.n_boot, seed=opts.seed, bar=bar, keep=True)
    calib_curve = None
    if ev.fit is not None:
        calib_curve = studies.threshold_curve(ev.fit["counts"], ev.fit["runs"], grid,
                                              opts.n_boot, opts.seed)
    threshold, outcomes = ev.summary["threshold"], ev.outcomes
    runs = np.array([o.run for o in outcomes])
    bar.set_postfix_str(f"threshold scan {name}", refresh=True)
    rcounts = scan(m, ev.prepared, [o.gt for o in outcomes], grid)
    report_curve = studies.threshold_curve(rcounts, runs, grid, opts.n_boot, opts.seed)
    authors = None
    if opts.authors_protocol:  # from the same outputs; its own θ, chosen on the report pairs
        a = evaluate_authors(m, ev.pairs, prepared=ev.prepared, breakdown=False).summary
        authors = {k: a[k] for k in ("precision", "recall", "f1", "threshold",
                                     "threshold_source")}
        m.threshold = threshold
    ev.prepared = None
    conf = [o.confidence for o in outcomes]
    corr = [o.correct for o in outcomes]
    auc_ci = studies.ap_interval(conf, corr, np.array([len(o.gt) for o in outcomes]), runs,
                                 min(opts.n_boot, 500), opts.seed)
    rel = studies.reliability(conf, corr, runs, n_boot=opts.n_boot, seed=opts.seed)
    lat = studies.latency_ms(m, ev.pairs, threshold)
    res = MethodResult(name, m.threshold_name, m.threshold_label, m.needs_world, ev.summary,
                       outcomes, report_curve, calib_curve, lat, auc_ci, rel)
    if authors is not None:
        res.extra["authors_protocol"] = authors
    if noise is not None and (opts.sweep_methods is None or name in opts.sweep_methods):
        res.depth = _sweep(m, threshold, noise.depth, bar, "depth noise", opts)
        if noise.gnss and not m.needs_world:
            # the GNSS pose is no input: one pass stands for every level
            one = _sweep(m, threshold, {0.0: noise.gnss[min(noise.gnss)]}, bar, "GNSS noise",
                         opts)
            k = len(noise.gnss)
            res.gnss = {"levels": sorted(noise.gnss), "f1": one["f1"] * k, "lo": one["lo"] * k,
                        "hi": one["hi"] * k, "flat": True}
            bar.update(len(noise.gnss[min(noise.gnss)]) * (k - 1))
        elif noise.gnss:
            res.gnss = _sweep(m, threshold, noise.gnss, bar, "GNSS noise", opts)
    return res


def _sweep(m, threshold, sets: dict, bar, what, opts) -> dict:
    """F1 and its 95 % interval over runs at every noise level, the threshold fixed."""
    out = {"levels": [], "f1": [], "lo": [], "hi": []}
    for level in sorted(sets):
        s = evaluate(m, sets[level], threshold=threshold, n_boot=opts.n_boot, seed=opts.seed,
                     breakdown=False, bar=bar).summary
        lo, hi = s["ci95"]["f1"] if s["ci95"] else (float("nan"), float("nan"))
        for k, v in zip(("levels", "f1", "lo", "hi"), (float(level), s["f1"], lo, hi)):
            out[k].append(v)
    return out


def build_report(data: PairSet, calib: PairSet | None, out: str | os.PathLike,
                 opts: ReportOptions | None = None) -> Path:
    """Run every study and write the report; returns the path of ``report.md``."""
    opts = opts or ReportOptions()
    plots.require_matplotlib()
    out = Path(out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    if calib is not None:
        check_disjoint(data, calib)
    names = list(opts.methods or available_methods())
    if not names:
        raise DataError("no method to report")
    sweep_names = [n for n in names if opts.sweep_methods is None or n in opts.sweep_methods]
    unknown = sorted(set(opts.sweep_methods or []) - set(names))
    if unknown:
        raise DataError(f"--sweep-method {', '.join(unknown)}: not among the report's methods")
    started = time.perf_counter()
    sub = subset(data, opts.sweep_max_pairs)
    noise = (NoiseSets(sub, opts.depth_levels, opts.gnss_levels, opts.yaw_deg_per_m, opts.seed)
             if sweep_names and (opts.depth_levels or opts.gnss_levels) else None)
    n_levels = (len(noise.depth) + len(noise.gnss)) if noise else 0
    total = len(names) * (len(data) + (len(calib) if calib is not None else 0)) + \
        len(sweep_names) * n_levels * len(sub)
    results: dict[str, MethodResult] = {}
    with tqdm(total=total, desc="coid report", unit="pair",
              disable=not opts.show or disabled_by_env(), dynamic_ncols=True,
              mininterval=0.5) as bar:
        for name in names:
            results[name] = run_method(name, data, calib, opts, bar, noise)
    elapsed = time.perf_counter() - started
    doc = document(Context(data, calib, opts, results, noise, sub, figs, elapsed))
    (out / "report.md").write_text(doc.markdown(out))
    (out / "report.html").write_text(doc.html())
    (out / "report.json").write_text(dumps(_numbers(results, noise, opts, elapsed), indent=1))
    return out / "report.md"


def _numbers(results, noise, opts, elapsed) -> dict:
    keys = ("n_pairs", "n_truth", "precision", "recall", "f1", "auc", "auc_all_entries", "ci95",
            "ci95_note", "threshold", "threshold_name", "threshold_source", "pairs_per_s",
            "calibration_f1", "pose")
    return {"seed": opts.seed, "seconds": elapsed,
            "noise_notes": noise.notes if noise else {},
            "methods": {n: {"summary": {k: r.summary[k] for k in keys if k in r.summary},
                            "auc_ci95": r.auc_ci, "latency_ms": r.latency_ms,
                            "ece": r.reliability["ece"], "depth": r.depth, "gnss": r.gnss,
                            "threshold_best_on_report": r.report_curve["best"],
                            "threshold_best_f1_on_report": r.report_curve["best_f1"],
                            **({"authors_protocol": r.extra["authors_protocol"]}
                               if "authors_protocol" in r.extra else {})}
                        for n, r in results.items()}}
