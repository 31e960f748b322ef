"""Choose the box cues' tolerances by out-of-fold F1 on a development set (never the report set).

The runs of DATA are split into two folds of whole runs (alternate runs); for every method and
every (box_yaw_tol_deg, box_size_tol) of the grid, and for the cues off, the threshold is fit
on one fold and F1 measured on the other; the table gives the mean over both directions.

    python scripts/box_cue_tolerances.py DEV [--method M ...] [--yaw 15,30,45] [--size 0.3,0.5,1]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from coid.data.npz import load
from coid.eval import metrics
from coid.eval.protocol import fit_threshold
from coid.matchers.registry import get_matcher

METHODS = ("coid", "coid-nognss", "geometric-nognss")


def out_of_fold_f1(matcher, pairs, folds) -> tuple[float, list[float]]:
    prepared = [matcher.prepare(p) for p in pairs]
    f1s = []
    for k in (0, 1):
        fit_idx = [i for i, f in enumerate(folds) if f == k]
        test_idx = [i for i, f in enumerate(folds) if f != k]
        fit = fit_threshold(matcher, [pairs[i] for i in fit_idx], [prepared[i] for i in fit_idx])
        counts = np.array([metrics.pair_counts(
            matcher.decide(prepared[i], fit["threshold"]).pairs, pairs[i].ground_truth())
            for i in test_idx])
        f1s.append(metrics.pooled(counts)[2])
    return float(np.mean(f1s)), f1s


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("data")
    p.add_argument("--method", action="append")
    p.add_argument("--yaw", default="15,30,45", help="box_yaw_tol_deg values")
    p.add_argument("--size", default="0.3,0.5,1.0", help="box_size_tol values")
    args = p.parse_args(argv)
    data = load(args.data)
    pairs = list(data.pairs())
    runs = data.runs()
    folds = [runs.index(q.run) % 2 for q in pairs]
    grid = [(float(y), float(s)) for y in args.yaw.split(",") for s in args.size.split(",")]
    print(f"{args.data}: {len(pairs)} pairs, {len(runs)} runs in two folds (alternate runs)",
          file=sys.stderr)
    print("| method | cues | yaw tol (deg) | size tol | out-of-fold F1 (mean; fold 1 / 2) |\n"
          "|---|---|---|---|---|")
    for method in args.method or METHODS:
        base = get_matcher(method)
        arms = [("off", None, None)] + [("auto", y, s) for y, s in grid]
        for cues, y, s in arms:
            opts = {"box_cues": cues} if y is None else {
                "box_cues": cues, "box_yaw_tol_deg": y, "box_size_tol": s}
            mean, f1s = out_of_fold_f1(base.with_options(**opts), pairs, folds)
            print(f"| {method} | {cues} | {y if y is not None else '-'} | "
                  f"{s if s is not None else '-'} | {mean:.3f} ({f1s[0]:.3f} / {f1s[1]:.3f}) |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
