"""``coid report``: the paper's experiments in one document (Table II, Fig. 4 and Fig. 5).

For every method: the threshold is fit on the calibration runs (argmax of pooled F1, as
``coid evaluate``), then the method runs once on the report runs; the table, the PR curve, the
threshold study (the same grid on both data), the reliability diagram and the runtime come from
that pass. The noise studies rerun each method on an evenly spaced subset of the report pairs at
every noise level, with the threshold fit on the clean calibration data and kept fixed.

Writes ``OUT/report.md`` (figures linked from ``OUT/figures/``), ``OUT/report.html`` (the same
content, figures embedded) and ``OUT/report.json`` (every number). Same seed, same numbers
(timings excepted).
"""

from __future__ import annotations

import copy
import json
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coid.data import perturb
from coid.data.npz import PairSet, to_arrays
from coid.data.types import DataError
from coid.eval import metrics, plots, studies
from coid.eval.document import Document
from coid.eval.protocol import (
    _runs_text,
    check_disjoint,
    outcome,
    pair_counts,
    prepare_all,
    summarize,
)
from coid.match.base import Matcher
from coid.match.registry import available_methods, get_matcher

DEPTH_LEVELS = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0)
GNSS_LEVELS = (0.0, 0.6, 1.2, 1.8, 2.4, 3.0)
PAPER_GNSS_SIGMA = 1.2  # m per axis per vehicle, with 0.2 deg of yaw (paper Table I)
PAPER_YAW_DEG = 0.2

SECTIONS = ("Data and protocol", "Table II", "Precision-recall curves", "Depth-noise study",
            "GNSS-noise study", "Threshold study", "Qualitative results", "Runtime",
            "Confidence calibration", "Against the paper")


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


def threshold_label(m: Matcher) -> str:
    unit = getattr(m, "threshold_unit", None)
    if unit:
        return f"{m.threshold_name} ({unit})"
    if m.name == "hog":
        return "gate (HOG cosine distance)"
    return {"theta": "θ (SoftMax row std)", "p_min": "p_min (match probability)",
            "gate": "gate (m)"}.get(m.threshold_name, m.threshold_name)


def _set_threads(threads):
    """torch's CPU threads, where a learned method has imported torch."""
    torch = sys.modules.get("torch")
    if threads and torch is not None:
        torch.set_num_threads(threads)


def _prepare(m: Matcher, data: PairSet, bar, what: str, chunk: int = 256):
    """(pairs, prepared, seconds preparing), as ``protocol.prepare_all``, feeding ``bar``."""
    bar.set_postfix_str(f"{what} {m.name}", refresh=True)
    return prepare_all(m, data, what, chunk=chunk, bar=bar)


def _counts(m: Matcher, data: PairSet, threshold: float, bar, what: str):
    pairs, prepared, _ = _prepare(m, data, bar, what)
    out = np.zeros((len(pairs), 3), np.int64)
    for k, (pair, prep) in enumerate(zip(pairs, prepared)):
        out[k] = pair_counts(pair, m.decide(prep, threshold))
    return out, np.array([p.run for p in pairs])


def _sweep_point(counts, runs, n_boot, seed) -> tuple[float, float, float]:
    _, rc = studies.per_run(counts, runs)
    lo, hi = studies.bootstrap_prf(rc, n_boot, seed)
    return float(studies.prf_arrays(counts.sum(0))[2]), float(lo[2]), float(hi[2])


def subset(data: PairSet, max_pairs: int) -> PairSet:
    """Evenly spaced pairs of ``data`` (every run keeps its share), or all of them."""
    if not max_pairs or len(data) <= max_pairs:
        return data
    pos = np.unique(np.linspace(0, len(data) - 1, max_pairs).round().astype(np.int64))
    view = copy.copy(data)
    view.index = data.index[pos]
    return view


class NoiseSets:
    """The perturbed copies of the sweep subset, made once and shared by all methods."""

    def __init__(self, sub: PairSet, opts: ReportOptions):
        self.arrays = to_arrays(sub)
        self.source = f"{sub.source} (sweep subset)"
        self.notes = {}
        n = len(self.arrays["pos"])
        self.has_world = "pos_world" in self.arrays
        self.depth, self.gnss = {}, {}
        if self.has_world:
            poses = perturb.camera_poses(self.arrays)
            self.notes["pose_resid"] = float(poses[2].max()) if len(poses[2]) else 0.0
            self.notes["pose_source"] = ("stored GNSS poses" if "gnss_pose" in self.arrays
                                         else "orthogonal Procrustes fit of pos onto pos_world")
        else:
            poses = None
        eps = perturb.depth_normals(n, opts.seed)
        for s in opts.depth_levels:
            self.depth[s] = self._set(perturb.add_depth_noise(self.arrays, s, eps, poses))
        if self.has_world and ("pos_world_clean" in self.arrays or "actor_id" in self.arrays):
            ref, how = perturb.gnss_reference(self.arrays)
            self.notes["gnss_reference"] = how
            centres = perturb.camera_poses(ref)[1]
            z = perturb.gnss_normals(len(ref["graph_ptr"]) - 1, opts.seed)
            for s in opts.gnss_levels:
                self.gnss[s] = self._set(perturb.add_gnss_noise(
                    ref, s, s * opts.yaw_deg_per_m, z, centres))

    def _set(self, arrays) -> PairSet:
        return PairSet(arrays, self.source, feature_dim=None)


def _pick_pairs(outcomes, k: int, seed: int) -> list[int]:
    """``k`` pair positions drawn with ``seed``: one without an error where there is one, the
    rest among pairs with a wrong or missed match where there are such."""
    if k <= 0 or not outcomes:
        return []
    rng = np.random.default_rng([seed, 41])
    bad = [i for i, o in enumerate(outcomes) if (~o.correct).any() or o.correct.sum() < len(o.gt)]
    good = sorted(set(range(len(outcomes))) - set(bad))
    chosen = []
    if good:
        chosen.append(int(rng.choice(good)))
    pool = bad or [i for i in range(len(outcomes)) if i not in chosen]
    rest = rng.choice(pool, size=min(k - len(chosen), len(pool)), replace=False) if pool else []
    chosen += [int(i) for i in rest]
    return chosen[:k]


def run_method(name: str, data: PairSet, calib: PairSet | None, opts: ReportOptions, bar,
               noise: NoiseSets | None) -> MethodResult:
    m = get_matcher(name)
    _set_threads(opts.threads)
    grid = np.asarray(m.grid(), np.float64)
    calib_curve = None
    if calib is not None:
        cpairs, cprep, _ = _prepare(m, calib, bar, "calibrate")
        bar.set_postfix_str(f"threshold scan {name}", refresh=True)
        ccounts = studies.scan(m, cprep, [p.ground_truth() for p in cpairs], grid)
        calib_curve = studies.threshold_curve(ccounts, np.array([p.run for p in cpairs]), grid,
                                              opts.n_boot, opts.seed)
        del cprep
        threshold = calib_curve["best"]
        source = f"calibrated on runs {_runs_text(calib.runs())} of {calib.source}"
    else:
        threshold = float(m.threshold)
        source = "stored default"
    m.threshold = threshold

    pairs, prepared, spent = _prepare(m, data, bar, "evaluate")
    t0 = time.perf_counter()
    decided = [m.decide(p, threshold) for p in prepared]
    spent += time.perf_counter() - t0
    outcomes = [outcome(pair, d) for pair, d in zip(pairs, decided)]
    summary = summarize(outcomes, n_boot=opts.n_boot)
    summary.update({"method": name, "threshold_name": m.threshold_name,
                    "threshold": float(threshold), "threshold_source": source,
                    "pairs_per_s": len(pairs) / spent if spent > 0 else float("inf"),
                    "data": data.source, "runs": _runs_text(data.runs())})
    if calib_curve is not None:
        summary["calibration_f1"] = calib_curve["best_f1"]
    runs = np.array([o.run for o in outcomes])
    bar.set_postfix_str(f"threshold scan {name}", refresh=True)
    rcounts = studies.scan(m, prepared, [o.gt for o in outcomes], grid)
    report_curve = studies.threshold_curve(rcounts, runs, grid, opts.n_boot, opts.seed)
    del prepared
    conf = [o.confidence for o in outcomes]
    corr = [o.correct for o in outcomes]
    auc_ci = studies.ap_interval(conf, corr, np.array([len(o.gt) for o in outcomes]), runs,
                                 min(opts.n_boot, 500), opts.seed)
    rel = studies.reliability(conf, corr, runs, n_boot=opts.n_boot, seed=opts.seed)
    lat = studies.latency_ms(m, pairs, threshold)
    res = MethodResult(name, m.threshold_name, threshold_label(m), m.needs_world, summary,
                       outcomes, report_curve, calib_curve, lat, auc_ci, rel)

    sweep = opts.sweep_methods is None or name in opts.sweep_methods
    if noise is not None and sweep:
        res.depth = _sweep(m, threshold, noise.depth, bar, "depth noise", opts)
        if noise.gnss:
            if not m.needs_world:  # the GNSS pose is no input: one pass stands for every level
                one = _sweep(m, threshold, {0.0: noise.gnss[min(noise.gnss)]}, bar,
                             "GNSS noise", opts)
                k = len(noise.gnss)
                res.gnss = {"levels": sorted(noise.gnss), "f1": one["f1"] * k,
                            "lo": one["lo"] * k, "hi": one["hi"] * k, "flat": True}
                bar.update(len(noise.gnss[min(noise.gnss)]) * (k - 1))
            else:
                res.gnss = _sweep(m, threshold, noise.gnss, bar, "GNSS noise", opts)
    return res


def _sweep(m, threshold, sets: dict, bar, what, opts) -> dict:
    out = {"levels": [], "f1": [], "lo": [], "hi": []}
    for level in sorted(sets):
        counts, runs = _counts(m, sets[level], threshold, bar, f"{what} {level:g}:")
        f, lo, hi = _sweep_point(counts, runs, opts.n_boot, opts.seed)
        for k, v in zip(("levels", "f1", "lo", "hi"), (float(level), f, lo, hi)):
            out[k].append(v)
    return out


# -- the document ------------------------------------------------------------------------------
def _r(v: float) -> str:
    return f"{v:.3f}"


def _ci(s: dict, key: str) -> str:
    lo, hi = s["ci95"][key]
    return f"{s[key]:.3f} ({lo:.3f}-{hi:.3f})"


def _nearest(levels, x):
    levels = np.asarray(levels)
    return int(np.argmin(np.abs(levels - x))) if len(levels) else None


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
    noise = NoiseSets(sub, opts) if sweep_names and (opts.depth_levels or opts.gnss_levels) \
        else None
    n_levels = (len(noise.depth) + len(noise.gnss)) if noise else 0
    total = len(names) * (len(data) + (len(calib) if calib is not None else 0)) + \
        len(sweep_names) * n_levels * len(sub)
    results: dict[str, MethodResult] = {}
    with tqdm(total=total, desc="coid report", unit="pair", disable=not opts.show,
              dynamic_ncols=True, mininterval=0.5) as bar:
        for name in names:
            results[name] = run_method(name, data, calib, opts, bar, noise)
    elapsed = time.perf_counter() - started
    doc = _document(data, calib, opts, results, noise, sub, figs, elapsed)
    (out / "report.md").write_text(doc.markdown(out))
    (out / "report.html").write_text(doc.html())
    (out / "report.json").write_text(json.dumps(_numbers(results, noise, opts, elapsed),
                                                indent=1, default=_plain))
    return out / "report.md"


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(type(v))


def _numbers(results, noise, opts, elapsed) -> dict:
    keys = ("n_pairs", "n_truth", "precision", "recall", "f1", "auc", "auc_all_entries", "ci95",
            "threshold", "threshold_name", "threshold_source", "pairs_per_s", "calibration_f1")
    return {"seed": opts.seed, "seconds": elapsed,
            "noise_notes": noise.notes if noise else {},
            "methods": {n: {"summary": {k: r.summary[k] for k in keys if k in r.summary},
                            "auc_ci95": r.auc_ci, "latency_ms": r.latency_ms,
                            "ece": r.reliability["ece"], "depth": r.depth, "gnss": r.gnss,
                            "threshold_best_on_report": r.report_curve["best"],
                            "threshold_best_f1_on_report": r.report_curve["best_f1"]}
                        for n, r in results.items()}}


def _document(data, calib, opts, results, noise, sub, figs, elapsed) -> Document:
    doc = Document("coid report")
    first = next(iter(results.values())).summary
    n_truth = first["n_truth"]
    cal_text = (f"runs {_runs_text(calib.runs())} of `{calib.source}` ({len(calib)} pairs)"
                if calib is not None else "none: each method's stored default threshold")

    doc.heading("Data and protocol")
    doc.para(f"Report data: runs {_runs_text(data.runs())} of `{data.source}` ({len(data)} pairs, "
             f"{n_truth} true correspondences). Calibration data: {cal_text}. Each method's "
             "threshold (gate or θ) is the argmax of pooled F1 on the calibration data and is "
             "then kept fixed for every figure below, the noise studies included. Rates are "
             "pooled over pairs; every 95 % interval resamples whole runs (1,000 draws unless "
             f"stated), so a report on few runs carries a wide interval. Seed {opts.seed}; "
             f"made in {elapsed:.0f} s on {os.cpu_count()} CPU cores "
             f"({platform.machine()}), torch threads {opts.threads or 'default'}.")

    # Table II
    doc.heading("Table II")
    rows = []
    for r in results.values():
        s = r.summary
        rows.append([f"`{r.name}`", _ci(s, "precision"), _ci(s, "recall"), _ci(s, "f1"),
                     f"{s['auc']:.3f} ({r.auc_ci[0]:.3f}-{r.auc_ci[1]:.3f})",
                     _r(s["auc_all_entries"]), f"{s['threshold']:.3g}",
                     f"{s['pairs_per_s']:,.0f}"])
    doc.para("Precision, recall and F1 with their 95 % intervals over runs; AUC is the average "
             "precision of the retrieved matches ranked by confidence (interval over runs), "
             "'AUC all' ranks every score-matrix entry as the authors' code does. The threshold "
             "column gives the fitted value; pairs/s is the report pass (prepare and decide).")
    doc.table(["method", "precision", "recall", "F1", "AUC", "AUC all", "threshold", "pairs/s"],
              rows)
    doc.para("Thresholds: " + "; ".join(f"`{r.name}` {r.label} = {r.summary['threshold']:.3g}"
                                         for r in results.values()) + ".")

    # PR curves
    doc.heading("Precision-recall curves")
    curves = {}
    for r in results.values():
        conf = np.concatenate([o.confidence for o in r.outcomes])
        corr = np.concatenate([o.correct for o in r.outcomes])
        p, rec, ap = metrics.pr_curve(conf, corr, n_truth)
        curves[r.name] = {"precision": p, "recall": rec, "auc": ap, "auc_ci": r.auc_ci,
                          "op": (r.summary["recall"], r.summary["precision"])}
    f = plots.pr_curves(curves, figs / "pr_curves.png")
    doc.para("All methods on one plot (paper Fig. 5a: AUC 0.79 for DMGM, 0.64 for DGMC, 0.60 "
             "for BDGM). The retrieved matches of each method are taken by falling confidence; "
             "recall counts every true correspondence, so each curve ends at its operating "
             "point.")
    doc.figure(f, "Precision-recall curves, AUC (95 % interval over runs) in the legend")

    # noise studies
    sweep_names = [n for n, r in results.items() if r.depth is not None]
    sub_text = (f"{len(sub)} of the {len(data)} report pairs, evenly spaced over the report "
                f"runs ({_runs_text(sub.runs())})" if len(sub) < len(data)
                else f"all {len(data)} report pairs")
    skipped = [n for n in results if n not in sweep_names]
    skip_text = (f" Not swept (by `--sweep-method`): {', '.join(skipped)}." if skipped else "")
    doc.heading("Depth-noise study")
    if noise is None or not sweep_names:
        doc.para("Not run (no method selected for the sweeps, or no level given).")
    else:
        how = noise.notes.get("pose_source", "no world positions")
        doc.para(f"Paper Fig. 5b. On {sub_text}, each object's range from its camera is moved by "
                 "σ·ε metres along its camera ray (ε standard normal, one draw per object and "
                 "seed, reused at every σ, so the curve is smooth); the world positions move "
                 f"with it through the graph's camera pose ({how}; largest residual of "
                 f"pos_world = R pos + t: {noise.notes.get('pose_resid', 0):.1e} m). Thresholds "
                 f"fixed at their calibrated values.{skip_text}")
        sweeps = {n: results[n].depth for n in sweep_names}
        f = plots.noise_study(sweeps, figs / "depth_noise.png",
                              "added depth noise σ along the camera ray (m)",
                              "F1 against depth noise (band: 95 % over runs)",
                              mark=(0.5, "paper: robust to 0.5 m"))
        doc.figure(f, "F1 against added depth noise")
        _sweep_table(doc, sweeps, "σ")
    doc.heading("GNSS-noise study")
    if noise is None or not noise.gnss or not sweep_names:
        doc.para("Not run (the data has no world positions, or no ground truth to remove the "
                 "recorded GNSS error with, or no method selected).")
    else:
        ref = noise.notes["gnss_reference"]
        cad_like = "clean" not in ref
        doc.para(
            f"Paper Fig. 5c. On {sub_text}: first the relative GNSS error is removed ({ref}), "
            "then every vehicle (every graph) gets a fresh rigid pose error: N(0, σ) metres on "
            f"world x and on y and N(0, {opts.yaw_deg_per_m:.3g}·σ) degrees of yaw about its "
            f"camera (the paper's {PAPER_GNSS_SIGMA} m with {PAPER_YAW_DEG} deg at σ = "
            f"{PAPER_GNSS_SIGMA} m), drawn once per seed and scaled with σ. σ is per vehicle "
            "and per axis, as in the paper; the relative error of a pair is √2 larger. "
            + ("This is the first of the two approaches the issue allows: the recorded error "
               "(about 1.2 m per vehicle) is replaced, not added to; at σ = 0 the alignment "
               "fits the true pairs themselves, slightly better than the true poses would. The "
               "triangles on the right edge give each method's F1 on the same pairs as "
               "recorded. " if cad_like else "")
            + f"Methods without a GNSS input are computed once (dashed).{skip_text}")
        sweeps = {n: results[n].gnss for n in sweep_names}
        reference = {n: results[n].depth["f1"][0] for n in sweep_names
                     if results[n].depth and results[n].depth["levels"][0] == 0.0} \
            if cad_like else None
        k = opts.yaw_deg_per_m
        f = plots.noise_study(sweeps, figs / "gnss_noise.png",
                              "GNSS noise σ per vehicle, on world x and on y (m)",
                              "F1 against GNSS noise (band: 95 % over runs)",
                              mark=(PAPER_GNSS_SIGMA, "paper's σ, 1.2 m"),
                              top_axis=(((lambda x: x * k), (lambda y: y / k)),
                                        "yaw noise σ (deg)") if k else None,
                              reference=reference)
        doc.figure(f, "F1 against GNSS noise")
        _sweep_table(doc, sweeps, "σ", reference)

    # threshold study
    doc.heading("Threshold study")
    tc = {n: {"label": r.label, "fitted": r.summary["threshold"], "report": r.report_curve,
              "calib": r.calib_curve, "theta_like": r.threshold_name == "theta"}
          for n, r in results.items()}
    f = plots.threshold_study(tc, figs / "threshold.png")
    doc.para("Paper Fig. 5d. Each method's own grid of thresholds, scanned on the report data "
             "(solid, F1 band 95 % over runs) and on the calibration data (dashed F1, where "
             "there is one); the dotted line is the fitted threshold. For θ (the SoftMax row "
             "std of DMGM) the paper's best, 0.13, is marked.")
    doc.figure(f, "F1, precision and recall against the threshold")
    doc.table(["method", "threshold", "fitted", "F1 at fitted (calibration)",
               "best on report data", "F1 there", "F1 at fitted (report)"],
              [[f"`{n}`", r.label, f"{r.summary['threshold']:.3g}",
                _r(r.calib_curve["best_f1"]) if r.calib_curve else "-",
                f"{r.report_curve['best']:.3g}", _r(r.report_curve["best_f1"]),
                _r(r.summary["f1"])] for n, r in results.items()])

    # qualitative
    doc.heading("Qualitative results")
    q_names = opts.qualitative_methods or _default_qualitative(results)
    q_names = [n for n in q_names if n in results]
    picks = _pick_pairs(results[q_names[0]].outcomes, opts.qualitative, opts.seed) \
        if q_names else []
    doc.para(f"Paper Fig. 4. {len(picks)} pairs of the report data drawn with seed {opts.seed} "
             "(one without an error where there is one, the others among pairs with an error), "
             f"for {', '.join(f'`{n}`' for n in q_names)}. Left and middle: the two views, "
             "objects at their pixel positions (on a blank 1920x1080 canvas where the data has "
             "no rendered frame; filled: matched, hollow: unmatched); lines join matched "
             "objects, green when right, red when wrong, orange dashed for a true "
             "correspondence the method missed. Right: both vehicles' objects in the world "
             "frame with the same lines, squares at the cameras.")
    for name in q_names:
        for i in picks:
            pair = data.pair(int(data.index[i]))
            o = results[name].outcomes[i]
            f = plots.qualitative(pair, o, name, figs / f"pair_{name}_{pair.pair_id}.png",
                                  _images(data, int(data.index[i])), _centres(pair))
            doc.figure(f, f"{name} on pair {pair.pair_id}: {int(o.correct.sum())} correct, "
                          f"{int((~o.correct).sum())} wrong, {len(o.gt)} true")

    # runtime
    doc.heading("Runtime")
    doc.para(f"On this machine ({os.cpu_count()} CPU cores, torch threads "
             f"{opts.threads or 'default'}): one pair's prepare and decide (median over 20 "
             "report pairs, after a warm-up) and the throughput of the report pass (batches "
             "of 256 pairs for the networks). Timings vary with the machine's load; they are "
             "the only numbers a rerun with the same seed does not repeat.")
    doc.table(["method", "one pair (ms)", "pairs/s (batched)"],
              [[f"`{n}`", f"{r.latency_ms:.2f}", f"{r.summary['pairs_per_s']:,.0f}"]
               for n, r in results.items()])

    # reliability
    doc.heading("Confidence calibration")
    f = plots.reliability({n: r.reliability for n, r in results.items()},
                          figs / "reliability.png")
    doc.para("The retrieved matches of each method in ten confidence bins: the observed "
             "precision in each (95 % interval over runs) against the bin's mean confidence; "
             "on the diagonal a confidence is a probability. ECE is the match-weighted mean gap. "
             "Only `coid`'s confidence is trained as a probability; the gated matchers report "
             "1 - cost / gate and DMGM its SoftMax entry.")
    doc.figure(f, "Reliability diagrams")
    doc.table(["method", "ECE", "matches"],
              [[f"`{n}`", _r(r.reliability["ece"]), str(int(r.reliability["count"].sum()))]
               for n, r in results.items()])

    doc.heading("Against the paper")
    doc.para("The paper's claims on its test split, and this data's values from the studies "
             "above (read off the nearest levels).")
    doc.table(["method", "F1 at depth σ 0 → 0.5 m", "F1 at GNSS σ 1.2 → 3 m (relative)",
               "best threshold (calibration)"], _paper_rows(results, opts))
    return doc


def _paper_rows(results, opts) -> list[list[str]]:
    rows = []
    for n, r in results.items():
        d = g = "-"
        if r.depth:
            i0, i5 = _nearest(r.depth["levels"], 0.0), _nearest(r.depth["levels"], 0.5)
            d = (f"{r.depth['f1'][i0]:.3f} → {r.depth['f1'][i5]:.3f} "
                 f"(at {r.depth['levels'][i5]:g} m)")
        if r.gnss:
            a, b = _nearest(r.gnss["levels"], PAPER_GNSS_SIGMA), _nearest(r.gnss["levels"], 3.0)
            fa, fb = r.gnss["f1"][a], r.gnss["f1"][b]
            rel = f"{100 * (fb - fa) / fa:+.1f} %" if fa else "n/a"
            g = f"{fa:.3f} → {fb:.3f} ({rel})"
        best = r.calib_curve["best"] if r.calib_curve else r.summary["threshold"]
        rows.append([f"`{n}`", d, g, f"{r.label} = {best:.3g}"])
    rows.append(["paper (DMGM)", "robust to 0.5 m", "-2.5 %", "θ = 0.13"])
    return rows


def _default_qualitative(results) -> list[str]:
    best = max(results, key=lambda n: results[n].summary["f1"])
    return [best] + (["dmgm"] if "dmgm" in results and best != "dmgm" else [])


def _images(ps: PairSet, k: int):
    from coid.sim.view import _image_path

    out = []
    for g in (2 * k, 2 * k + 1):
        try:
            p = _image_path(ps, Path(ps.source), g)
        except (OSError, ValueError, KeyError):
            p = None
        out.append(p if p is not None and p.exists() else None)
    return tuple(out)


def _centres(pair):
    out = []
    for o in (pair.a, pair.b):
        if o.gnss_pose is not None:
            out.append(np.asarray(o.gnss_pose)[:2, 3])
        elif o.pos_world is not None and len(o) >= 3:
            # CAD's cameras are level: fix the sign by the one the data has (det -1 on CAD)
            r_free, _ = perturb.procrustes(o.pos, o.pos_world)
            out.append(perturb.procrustes(o.pos, o.pos_world, np.linalg.det(r_free))[1][:2])
        else:
            return None
    return out


def _sweep_table(doc: Document, sweeps: dict, sym: str, reference: dict | None = None):
    levels = next(iter(sweeps.values()))["levels"]
    head = ["method"] + [f"{sym} = {v:g} m" for v in levels]
    if reference:
        head.append("as recorded")
    rows = []
    for n, s in sweeps.items():
        row = [f"`{n}`"] + [_r(v) for v in s["f1"]]
        if reference:
            row.append(_r(reference[n]) if n in reference else "-")
        rows.append(row)
    doc.table(head, rows)
