"""The report's document, one function per section (``SECTIONS``, in order), each writing its
text, tables and figures from the methods' results into a ``Document``."""

from __future__ import annotations

import os
import platform
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coid.data.npz import runs_text
from coid.eval import metrics, plots
from coid.eval.document import Document
from coid.eval.draw import camera_centres

DEPTH_LEVELS = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0)
GNSS_LEVELS = (0.0, 0.6, 1.2, 1.8, 2.4, 3.0)
PAPER_GNSS_SIGMA = 1.2  # m per axis per vehicle, with 0.2 deg of yaw (paper Table I)
PAPER_YAW_DEG = 0.2


@dataclass
class Context:
    """Everything a section reads: the data, the options, each method's ``MethodResult``."""

    data: object  # PairSet of the report runs
    calib: object  # PairSet of the calibration runs, or None
    opts: object  # ReportOptions
    results: dict
    noise: object  # NoiseSets, or None
    sub: object  # the sweep subset
    figs: Path
    elapsed: float

    @property
    def sweep_names(self) -> list[str]:
        return [n for n, r in self.results.items() if r.depth is not None]

    def sub_text(self) -> str:
        if len(self.sub) < len(self.data):
            return (f"{len(self.sub)} of the {len(self.data)} report pairs, evenly spaced over "
                    f"the report runs ({runs_text(self.sub.runs())})")
        return f"all {len(self.data)} report pairs"

    def skip_text(self) -> str:
        skipped = [n for n in self.results if n not in self.sweep_names]
        return f" Not swept (by `--sweep-method`): {', '.join(skipped)}." if skipped else ""


def _r(v: float) -> str:
    return f"{v:.3f}"


def _ci(s: dict, key: str) -> str:
    if not s.get("ci95"):
        return f"{s[key]:.3f}, {s.get('ci95_note', 'n/a')}"
    lo, hi = s["ci95"][key]
    return f"{s[key]:.3f} ({lo:.3f}-{hi:.3f})"


def _auc_ci(auc: float, ci, note: str) -> str:
    return f"{auc:.3f} ({ci[0]:.3f}-{ci[1]:.3f})" if ci else f"{auc:.3f}, {note}"


def _nearest(levels, x):
    levels = np.asarray(levels)
    return int(np.argmin(np.abs(levels - x))) if len(levels) else None


def data_and_protocol(doc: Document, c: Context) -> None:
    n_truth = next(iter(c.results.values())).summary["n_truth"]
    cal_text = (f"runs {runs_text(c.calib.runs())} of `{c.calib.source}` ({len(c.calib)} pairs)"
                if c.calib is not None else "none: each method's stored default threshold")
    doc.para(f"Report data: runs {runs_text(c.data.runs())} of `{c.data.source}` "
             f"({len(c.data)} pairs, {n_truth} true correspondences). Calibration data: "
             f"{cal_text}. Each method's threshold (gate or θ) is the argmax of pooled F1 on "
             "the calibration data and is then kept fixed for every figure below, the noise "
             "studies included. Rates are pooled over pairs; every 95 % interval resamples "
             f"whole runs ({c.opts.n_boot:,} draws), so a report on few runs carries a wide "
             f"interval. Seed {c.opts.seed}; made in {c.elapsed:.0f} s on {os.cpu_count()} CPU "
             f"cores ({platform.machine()}), torch threads {c.opts.threads or 'default'}.")


def table_ii(doc: Document, c: Context) -> None:
    rows = []
    authors = c.opts.authors_protocol
    for r in c.results.values():
        s = r.summary
        rows.append([f"`{r.name}`", _ci(s, "precision"), _ci(s, "recall"), _ci(s, "f1"),
                     _auc_ci(s["auc"], r.auc_ci, s.get("ci95_note", "n/a")),
                     _r(s["auc_all_entries"]), f"{s['threshold']:.3g}",
                     f"{s['pairs_per_s']:,.0f}"])
        if authors:
            a = r.extra["authors_protocol"]
            rows[-1].insert(4, f"{a['f1']:.3f} (at {a['threshold']:.3g})")
    doc.para("Precision, recall and F1 with their 95 % intervals over runs; AUC is the average "
             "precision of the retrieved matches ranked by confidence (interval over runs), "
             "'AUC all' ranks every score-matrix entry as the authors' code does. The threshold "
             "column gives the fitted value; pairs/s is the report pass (prepare and decide).")
    if authors:
        doc.para("'F1 authors' is the authors' protocol (their test_rural_ours.py): precision "
                 "and recall per batch of 500 report pairs in file order, averaged over batches, "
                 "F1 = 2·P̄·R̄/(P̄+R̄), at the threshold that maximises it on the report pairs "
                 "themselves (DMGM: θ over 0-0.5 in steps of 0.01), so it is not held out and "
                 "reads high. Every other figure of this report is coid's protocol.")
    head = ["method", "precision", "recall", "F1", "AUC", "AUC all", "threshold", "pairs/s"]
    if authors:
        head.insert(4, "F1 authors")
    doc.table(head, rows)
    doc.para("Thresholds: " + "; ".join(f"`{r.name}` {r.label} = {r.summary['threshold']:.3g}"
                                         for r in c.results.values()) + ".")


def pr_curves(doc: Document, c: Context) -> None:
    curves = {}
    for r in c.results.values():
        conf = np.concatenate([o.confidence for o in r.outcomes])
        corr = np.concatenate([o.correct for o in r.outcomes])
        p, rec, ap = metrics.pr_curve(conf, corr, r.summary["n_truth"])
        curves[r.name] = {"precision": p, "recall": rec, "auc": ap, "auc_ci": r.auc_ci,
                          "ci_note": r.summary.get("ci95_note", "n/a"),
                          "op": (r.summary["recall"], r.summary["precision"])}
    f = plots.pr_curves(curves, c.figs / "pr_curves.png")
    doc.para("All methods on one plot. Here the retrieved matches of each method are taken by "
             "falling confidence and recall counts every true correspondence, so each curve ends "
             "at its operating point, and its AUC (coid's) is the average precision along it. "
             "The paper's Fig. 5a figures (AUC 0.79 for DMGM, 0.64 for DGMC, 0.60 for BDGM) rank "
             "every score-matrix entry instead, as the authors' code does: compare them with "
             "Table II's 'AUC all' column, not with these curves.")
    doc.figure(f, "Precision-recall curves, AUC (95 % interval over runs) in the legend")


def depth_noise(doc: Document, c: Context) -> None:
    if c.noise is None or not c.sweep_names:
        doc.para("Not run (no method selected for the sweeps, or no level given).")
        return
    how = c.noise.notes.get("pose_source", "no world positions")
    doc.para(f"Paper Fig. 5b. On {c.sub_text()}, each object's range from its camera is moved "
             "by σ·ε metres along its camera ray (ε standard normal, one draw per object and "
             "seed, reused at every σ, so the curve is smooth); the world positions move with "
             f"it through the graph's camera pose ({how}; largest residual of pos_world = R pos "
             f"+ t: {c.noise.notes.get('pose_resid', 0):.1e} m). Thresholds fixed at their "
             f"calibrated values.{c.skip_text()}")
    sweeps = {n: c.results[n].depth for n in c.sweep_names}
    f = plots.noise_study(sweeps, c.figs / "depth_noise.png",
                          "added depth noise σ along the camera ray (m)",
                          "F1 against depth noise (band: 95 % over runs)",
                          mark=(0.5, "paper: robust to 0.5 m"))
    doc.figure(f, "F1 against added depth noise")
    _sweep_table(doc, sweeps, "σ")


def gnss_noise(doc: Document, c: Context) -> None:
    if c.noise is None or not c.noise.gnss or not c.sweep_names:
        doc.para("Not run (the data has no world positions, or no ground truth to remove the "
                 "recorded GNSS error with, or no method selected).")
        return
    ref = c.noise.notes["gnss_reference"]
    cad_like = "clean" not in ref
    k = c.opts.yaw_deg_per_m
    doc.para(
        f"Paper Fig. 5c. On {c.sub_text()}: first the relative GNSS error is removed ({ref}), "
        "then every vehicle (every graph) gets a fresh rigid pose error: N(0, σ) metres on "
        f"world x and on y and N(0, {k:.3g}·σ) degrees of yaw about its camera (the paper's "
        f"{PAPER_GNSS_SIGMA} m with {PAPER_YAW_DEG} deg at σ = {PAPER_GNSS_SIGMA} m), drawn "
        "once per seed and scaled with σ. σ is per vehicle and per axis, as in the paper; the "
        "relative error of a pair is √2 larger. "
        + ("The recorded error (about 1.2 m per vehicle) is replaced, not added to; at σ = 0 "
           "the alignment fits the true pairs themselves, slightly better than the true poses "
           "would. The triangles on the right edge give each method's F1 on the same pairs as "
           "recorded. " if cad_like else "")
        + f"Methods without a GNSS input are computed once (dashed).{c.skip_text()}")
    sweeps = {n: c.results[n].gnss for n in c.sweep_names}
    reference = {n: c.results[n].depth["f1"][0] for n in c.sweep_names
                 if c.results[n].depth and c.results[n].depth["levels"][0] == 0.0} \
        if cad_like else None
    f = plots.noise_study(sweeps, c.figs / "gnss_noise.png",
                          "GNSS noise σ per vehicle, on world x and on y (m)",
                          "F1 against GNSS noise (band: 95 % over runs)",
                          mark=(PAPER_GNSS_SIGMA, "paper's σ, 1.2 m"),
                          top_axis=(((lambda x: x * k), (lambda y: y / k)),
                                    "yaw noise σ (deg)") if k else None,
                          reference=reference)
    doc.figure(f, "F1 against GNSS noise")
    _sweep_table(doc, sweeps, "σ", reference)


def threshold_study(doc: Document, c: Context) -> None:
    tc = {n: {"label": r.label, "fitted": r.summary["threshold"], "report": r.report_curve,
              "calib": r.calib_curve, "theta_like": r.threshold_name == "theta"}
          for n, r in c.results.items()}
    f = plots.threshold_study(tc, c.figs / "threshold.png")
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
                _r(r.summary["f1"])] for n, r in c.results.items()])


def qualitative(doc: Document, c: Context) -> None:
    q_names = c.opts.qualitative_methods or _default_qualitative(c.results)
    q_names = [n for n in q_names if n in c.results]
    picks = pick_pairs(c.results[q_names[0]].outcomes, c.opts.qualitative, c.opts.seed) \
        if q_names else []
    doc.para(f"Paper Fig. 4. {len(picks)} pairs of the report data drawn with seed "
             f"{c.opts.seed} (one without an error where there is one, the others among pairs "
             f"with an error), for {', '.join(f'`{n}`' for n in q_names)}. Left and middle: "
             "the two views, objects at their pixel positions (on a blank 1920x1080 canvas "
             "where the data has no rendered frame; filled: matched, hollow: unmatched); lines "
             "join matched objects, green when right, red when wrong, orange dashed for a true "
             "correspondence the method missed. Right: both vehicles' objects in the world "
             "frame with the same lines, squares at the cameras.")
    for name in q_names:
        for i in picks:
            k = int(c.data.index[i])
            pair = c.data.pair(k)
            o = c.results[name].outcomes[i]
            f = plots.qualitative(pair, o, name, c.figs / f"pair_{name}_{pair.pair_id}.png",
                                  c.data.pair_images(k), camera_centres(pair))
            doc.figure(f, f"{name} on pair {pair.pair_id}: {int(o.correct.sum())} correct, "
                          f"{int((~o.correct).sum())} wrong, {len(o.gt)} true")


def runtime(doc: Document, c: Context) -> None:
    doc.para(f"On this machine ({os.cpu_count()} CPU cores, torch threads "
             f"{c.opts.threads or 'default'}): one pair's prepare and decide (median over 20 "
             "report pairs, after a warm-up) and the throughput of the report pass (batches "
             "of 256 pairs for the networks). Timings vary with the machine's load; they are "
             "the only numbers a rerun with the same seed does not repeat.")
    doc.table(["method", "one pair (ms)", "pairs/s (batched)"],
              [[f"`{n}`", f"{r.latency_ms:.2f}", f"{r.summary['pairs_per_s']:,.0f}"]
               for n, r in c.results.items()])


def confidence_calibration(doc: Document, c: Context) -> None:
    f = plots.reliability({n: r.reliability for n, r in c.results.items()},
                          c.figs / "reliability.png")
    doc.para("The retrieved matches of each method in ten confidence bins: the observed "
             "precision in each (95 % interval over runs) against the bin's mean confidence; "
             "on the diagonal a confidence is a probability. ECE is the match-weighted mean gap. "
             "Only `coid`'s confidence is trained as a probability; the gated matchers report "
             "1 - cost / gate and DMGM its SoftMax entry.")
    doc.figure(f, "Reliability diagrams")
    doc.table(["method", "ECE", "matches"],
              [[f"`{n}`", _r(r.reliability["ece"]), str(int(r.reliability["count"].sum()))]
               for n, r in c.results.items()])


def against_the_paper(doc: Document, c: Context) -> None:
    doc.para("The paper's claims on its test split, and this data's values from the studies "
             "above (read off the nearest levels).")
    rows = []
    for n, r in c.results.items():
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
    doc.table(["method", "F1 at depth σ 0 → 0.5 m", "F1 at GNSS σ 1.2 → 3 m (relative)",
               "best threshold (calibration)"], rows)


def relative_pose(doc: Document, c: Context) -> None:
    from coid.eval.pose import BOUNDS, success_key

    with_pose = {n: r for n, r in c.results.items() if "pose" in r.summary}
    if not with_pose:
        doc.para("No method of this report returns a relative pose.")
        return
    doc.para("Methods that return `relative_pose`, against the pose fit on each pair's true "
             "correspondences (`coid.eval.pose`: the bird's-eye rigid fit without GNSS, the "
             "mean world x-y translation with it): RRE in degrees, RTE in metres at vehicle "
             "a's camera, and the share of pairs within both bounds. A pair with a defined truth "
             "and no estimated pose counts as a failure.")
    errors = {}
    for n, r in with_pose.items():
        es = [o.pose_error for o in r.outcomes if o.pose_error is not None]
        errors[n] = {"rte_m": [e.rte_m for e in es], "rre_deg": [e.rre_deg for e in es]}
    f = plots.pose_cdf(errors, c.figs / "pose_cdf.png")
    doc.figure(f, "Cumulative distribution of the relative-pose errors")
    rows = []
    for n, r in with_pose.items():
        p = r.summary["pose"]
        if "success" not in p:
            continue
        rows.append([f"`{n}`", p["frame"], str(p["n_pairs"]), f"{p['rre_deg_median']:.2f}",
                     f"{p['rte_m_median']:.2f}"]
                    + [f"{p['success'][success_key(m, d)]:.1%}" for m, d in BOUNDS])
    doc.table(["method", "frame", "pairs", "RRE median (deg)", "RTE median (m)"]
              + [f"success ({m:g} m, {d:g}°)" for m, d in BOUNDS], rows)


SECTIONS = {"Data and protocol": data_and_protocol, "Table II": table_ii,
            "Precision-recall curves": pr_curves, "Relative pose": relative_pose,
            "Depth-noise study": depth_noise,
            "GNSS-noise study": gnss_noise, "Threshold study": threshold_study,
            "Qualitative results": qualitative, "Runtime": runtime,
            "Confidence calibration": confidence_calibration,
            "Against the paper": against_the_paper}


def document(c: Context) -> Document:
    doc = Document("coid report")
    for heading, write in SECTIONS.items():
        doc.heading(heading)
        write(doc, c)
    return doc


def pick_pairs(outcomes, k: int, seed: int) -> list[int]:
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


def _default_qualitative(results) -> list[str]:
    best = max(results, key=lambda n: results[n].summary["f1"])
    return [best] + (["dmgm"] if "dmgm" in results and best != "dmgm" else [])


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
