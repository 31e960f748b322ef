"""Where `coid`'s errors are, out of fold, and which options close them (never runs 084-087).

The folds of ``nognss_oof.py`` (A, B, C of whole runs 069-083): for each fold, ``coid
fit-coid``'s recipe fit on the other two (the ``fit-not-X.npz`` that script caches, made here
where missing; ``FITS``: the same with an optional feature or another seed), then `coid` with
each row's options run on the fold at the fit's stored p_min. Each row: mean out-of-fold F1 and
its three folds. For the defaults and the true-pose bound it prints the false positives and
negatives of the three folds pooled (``coid.eval.errors``) by class, range, covisible count,
encounter, kind, and whether the estimated pose was right (every true partner within 5 cm of
the true-pair fit, ``POSE_TOL``). In the bound's table that key is the estimate's: the errors of
wrong-pose pairs that the bound removes are the pose's, the rest the scorer's. ``--time``
times the rows instead. Resumable: each evaluation is one file under OUT. Usage:

    python scripts/coid_errors_oof.py ../shared/data/cad/cad-val.npz [--fits out/nognss-oof]
        [--out out/coid-errors-oof] [--only TEXT] [--fold A] [--time ROUNDS]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from nognss_oof import FOLDS  # noqa: E402

from coid.data.cpu import cpu_model_and_flags  # noqa: E402
from coid.data.encounter import encounter  # noqa: E402
from coid.data.npz import load  # noqa: E402
from coid.eval import errors  # noqa: E402
from coid.eval.protocol import evaluate  # noqa: E402
from coid.matchers.registry import get_matcher  # noqa: E402

# fits besides fit-coid's recipe: {name: (optional features added (fit-coid --add-feature),
# seed)}; a second seed tells a feature's gain from the refit's own spread
FITS = {"": ((), 0), "view_out": (("view_out",), 0), "seed1": ((), 1),
        "view_out-seed1": (("view_out",), 1), "seed2": ((), 2),
        "view_out-seed2": (("view_out",), 2)}
ROWS = [  # (label, options[, fit]): fit names one of FITS, default fit-coid's recipe
    ("defaults", {}),
    ("pose=truth (bound)", {"pose": "truth"}),
    ("refine=1", {"refine": 1}),
    ("refine=1 refine_p=0.9", {"refine": 1, "refine_p": 0.9}),
    ("refine=2", {"refine": 2}),
    ("gnss_hypotheses=3", {"gnss_hypotheses": 3}),
    ("gnss_hypotheses=5", {"gnss_hypotheses": 5}),
    ("inlier=1.5", {"inlier": 1.5}),
    ("inlier=2", {"inlier": 2.0}),
    ("inlier=2.5", {"inlier": 2.5}),
    ("inlier=4", {"inlier": 4.0}),
    ("view_gate margin 0", {"view_gate": True}),
    ("view_gate margin 5", {"view_gate": True, "view_margin_deg": 5.0}),
    ("view_gate margin 10", {"view_gate": True, "view_margin_deg": 10.0}),
    ("view_gate margin 20", {"view_gate": True, "view_margin_deg": 20.0}),
    ("view_gate margin 10, pose=truth", {"view_gate": True, "view_margin_deg": 10.0,
                                         "pose": "truth"}),
    ("class_p_min fit on the other folds", {"class_p_min": "fit"}),
    ("scorer + view_out", {}, "view_out"),
    ("scorer + view_out, pose=truth", {"pose": "truth"}, "view_out"),
    ("refit seed 1", {}, "seed1"),
    ("refit seed 1, pose=truth", {"pose": "truth"}, "seed1"),
    ("scorer + view_out, seed 1", {}, "view_out-seed1"),
    ("refit seed 2", {}, "seed2"),
    ("scorer + view_out, seed 2", {}, "view_out-seed2"),
]
TABLES = ("pose", "kind", "covisible", "class", "range", "encounter")
# "right": every true partner within 5 cm of the true-pair fit, i.e. the consensus refit on
# exactly the true pairs; at 2 m only 12 of 2,105 pairs are wrong, and they hold few errors
POSE_TOL = 0.05


def weights_of(fits: Path, fold: str, fit: str = "") -> Path:
    return fits / (f"fit-not-{fold}.npz" if not fit else f"fit-not-{fold}-{fit}.npz")


def run_row(data, fold: str, fits: Path, options: dict, pose_of: dict | None = None,
            fit: str = ""):
    runs = FOLDS[fold]
    m = get_matcher("coid", checkpoint=str(weights_of(fits, fold, fit))).with_options(**options)
    test = list(data.select(runs).pairs())
    for pair in test[:20]:  # warm: the first calls load weights and fill caches
        m.decide(m.prepare(pair), m.threshold_for(pair))
    t0 = time.process_time()
    for prepared, pair in zip(m.prepare_many(test), test):
        m.decide(prepared, m.threshold_for(pair))
    cpu_ms = 1e3 * (time.process_time() - t0) / len(test)  # the matcher's own CPU time a pair
    ev = evaluate(m, test, None, n_boot=0, breakdown=False, show=False)
    for o, pair in zip(ev.outcomes, test):
        o.encounter = encounter(pair)
    if pose_of is not None:  # the bound's errors keyed by whether the estimate's pose was right
        for o in ev.outcomes:
            o.pose_error = pose_of.get(o.pair_id)
    return ev, cpu_ms


def fit_class_p_min(data, fold: str, fits: Path) -> dict:
    """{class: p_min} by pooled F1 on the other folds (the runs the fold's weights were fit on,
    as fit-coid fits its p_min), one class at a time, the rest held."""
    from coid.data.types import CLASS_NAMES
    from coid.eval.metrics import correct_flags
    from coid.matchers.coid import class_shifted

    m = get_matcher("coid", checkpoint=str(weights_of(fits, fold)))
    pairs = list(data.select(",".join(v for g, v in FOLDS.items() if g != fold)).pairs())
    prepared, p_min, chosen = m.prepare_many(pairs), float(m.scorer.p_min), {}

    def f1(table):
        tp = n = 0
        for pair, (p, extra) in zip(pairs, prepared):
            q = class_shifted(p, pair.a.labels_or_zeros(), table, p_min) if table else p
            got = m.decide((q, extra), p_min).pairs
            tp, n = tp + correct_flags(got, pair.ground_truth()).sum(), n + len(got)
        return 2 * tp / (n + sum(len(pair.ground_truth()) for pair in pairs))

    for name in CLASS_NAMES.values():
        best, best_f1 = None, f1(chosen)
        for v in m.grid():
            score = f1({**chosen, name: float(v)})
            if score > best_f1 + 1e-9:
                best, best_f1 = float(v), score
        if best is not None:
            chosen[name] = best
    return chosen


def time_rows(data, fits: Path, rounds: int, only: str | None) -> int:
    """CPU time a pair of each row's matcher over the defaults', on one fold's pairs, the rows
    interleaved round by round so that load on shared cores falls on all alike; the median
    ratio over rounds."""
    model, flags = cpu_model_and_flags()
    print(f"CPU: {model}; avx512f {'avx512f' in flags}, amx_tile {'amx_tile' in flags}")
    pairs = list(data.select(FOLDS["A"]).pairs())
    rows = [(label, o, *fit) for label, o, *fit in ROWS if "truth" not in label
            and o.get("class_p_min") != "fit" and (not only or only in label
                                                   or label == "defaults")]
    matchers = [get_matcher("coid", checkpoint=str(weights_of(fits, "A", fit[0] if fit else "")))
                .with_options(**o) for _, o, *fit in rows]
    ms = np.zeros((rounds, len(rows)))
    for k in range(rounds):
        for h, m in enumerate(matchers):
            if k == 0:  # warm
                m.prepare_many(pairs[:20])
            t0 = time.process_time()
            for prepared, pair in zip(m.prepare_many(pairs), pairs):
                m.decide(prepared, m.threshold_for(pair))
            ms[k, h] = 1e3 * (time.process_time() - t0) / len(pairs)
    for h, (label, *_) in enumerate(rows):
        ratio = np.median(ms[:, h] / ms[:, 0])
        print(f"{label:34} {np.median(ms[:, h]):6.3f} ms/pair  x{ratio:.2f} the defaults'")
    return 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--fits", default="out/nognss-oof")
    ap.add_argument("--out", default="out/coid-errors-oof")
    ap.add_argument("--only", help="labels containing this text only")
    ap.add_argument("--fold", choices=sorted(FOLDS), action="append")
    ap.add_argument("--time", type=int, metavar="ROUNDS",
                    help="only time each row's matcher against the defaults on fold A's pairs "
                    "(its fit-not-A weights), interleaved for ROUNDS rounds")
    args = ap.parse_args()
    out, fits = Path(args.out), Path(args.fits)
    out.mkdir(parents=True, exist_ok=True)
    fits.mkdir(parents=True, exist_ok=True)
    data = load(args.data)
    if args.time:
        return time_rows(data, fits, args.time, args.only)
    model, flags = cpu_model_and_flags()
    print(f"CPU: {model}; avx512f {'avx512f' in flags}, amx_tile {'amx_tile' in flags}",
          flush=True)
    for f in FOLDS:
        if args.fold and f not in args.fold:
            continue
        pose_of = None
        for label, options, *fit in ROWS:
            if args.only and args.only not in label and label != "defaults":
                continue
            fit = fit[0] if fit else ""
            weights = weights_of(fits, f, fit)
            if not weights.is_file():
                from coid.train.coid_fit import fit as fit_coid

                fit_coid(data.select(",".join(v for g, v in FOLDS.items() if g != f)),
                         str(weights), show=False, add=FITS[fit][0], seed=FITS[fit][1])
            res = out / f"eval-{f}-{re.sub('[^a-z0-9]+', '-', label.lower()).strip('-')}.json"
            truth = options.get("pose") == "truth"
            if options.get("class_p_min") == "fit":
                options = {**options, "class_p_min": fit_class_p_min(data, f, fits)}
                print(f"{f} class_p_min: {options['class_p_min']}", flush=True)
            # the defaults run again where the bound is still to run: it keys the bound's errors
            bound_due = not (out / f"eval-{f}-pose-truth-bound.json").is_file() and (
                not args.only or args.only in "pose=truth (bound)")
            if res.is_file() and not (label == "defaults" and bound_due):
                continue
            ev, cpu_ms = run_row(data, f, fits, options, pose_of if truth else None, fit)
            if label == "defaults":
                pose_of = {o.pair_id: o.pose_error for o in ev.outcomes}
            row = {"fold": f, "label": label, "f1": ev.summary["f1"], "cpu_ms_pair": cpu_ms,
                   "options": options,
                   "tables": {by: errors.breakdown(ev.outcomes, by, POSE_TOL) for by in TABLES}}
            res.write_text(json.dumps(row))
            print(f"{f} {label}: F1 {row['f1']:.4f}, {cpu_ms:.2f} ms/pair", flush=True)
    rows = [json.loads(p.read_text()) for p in sorted(out.glob("eval-*.json"))]
    print(f"\n{'options':32} " + "  ".join(f"{f:>6}" for f in FOLDS) + "    mean  ms/pair")
    for label, *_ in ROWS:
        got = {r["fold"]: r for r in rows if r["label"] == label}
        if len(got) < len(FOLDS):
            continue
        f1 = [got[f]["f1"] for f in FOLDS]
        ms = np.mean([got[f]["cpu_ms_pair"] for f in FOLDS])
        print(f"{label:32} " + "  ".join(f"{v:.4f}" for v in f1) + f"  {np.mean(f1):.4f}"
              f"  {ms:6.2f}")
    for label in ("defaults", "pose=truth (bound)"):
        got = [r for r in rows if r["label"] == label]
        if len(got) < len(FOLDS):
            continue
        print(f"\n== {label}, the three folds pooled ==")
        print("\n".join(errors.describe(pool([r["tables"] for r in got]), POSE_TOL)))
    return 0


def pool(tables: list[dict]) -> dict:
    """The folds' counts summed (F1 lost recomputed on the pooled counts)."""
    out = {}
    for by in tables[0]:
        rows: dict = {}
        for t in tables:
            for key, r in t[by].items():
                acc = rows.setdefault(key, {"fp": 0, "fn": 0, "true": 0, "pairs": 0})
                for k in acc:
                    acc[k] += r[k]
        total = rows["all"]
        tp = total["true"] - total["fn"]
        f1 = 2 * tp / max(2 * tp + total["fp"] + total["fn"], 1)
        for key, r in rows.items():
            if key == "all":
                r["f1_lost"] = 1 - f1
                continue
            fixed_tp = tp + r["fn"]
            r["f1_lost"] = 2 * fixed_tp / max(2 * fixed_tp + total["fp"] - r["fp"]
                                              + total["fn"] - r["fn"], 1) - f1
        out[by] = rows
    return out


if __name__ == "__main__":
    sys.exit(main())
