"""The relative-pose figures of every shipped method that returns a pose, as one Markdown table
(the README's and the model card's): RRE and RTE medians and 90th percentiles, success at (1 m,
1 deg), (2 m, 2 deg), (3 m, 3 deg), through the one engine (``coid evaluate``'s ``pose``).

Usage: python scripts/pose_table.py DATA --runs RUNS [--calibrate-runs RUNS] [--method M ...]
    [--option KEY=VALUE ...] [--checkpoint FILE]
``--option`` and ``--checkpoint`` go to every method named (as ``coid evaluate``'s: an option a
method does not know is refused), e.g. the track's older options beside its default. The pose
does not depend on the threshold for any of these methods (it is estimated before the
decision), so the calibration only sets the F1 column.
"""

from __future__ import annotations

import argparse

from coid.data.npz import load
from coid.eval.pose import BOUNDS, success_key
from coid.eval.protocol import evaluate
from coid.matchers.cli import parse_option
from coid.matchers.registry import get_matcher

METHODS = ("gnss-consensus", "coid", "coid-track", "cbm", "geometric-nognss", "coid-nognss",
           "coid-nognss-track", "cbm-noprior", "boxreg-noprior")


def row(name: str, s: dict) -> str:
    p = s["pose"]
    ok = " | ".join(f"{p['success'][success_key(m, d)]:.1%}" for m, d in BOUNDS)
    alone = f"{p['success']['2m']:.1%} / {p['success']['2deg']:.1%}"
    return (f"| `{name}` | {'GNSS' if p['frame'].startswith('world') else 'none'} | {s['f1']:.3f} "
            f"| {p['rre_deg_median']:.2f} / {p['rre_deg_p90']:.2f} "
            f"| {p['rte_m_median']:.2f} / {p['rte_m_p90']:.2f} | {ok} | {alone} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--runs", required=True)
    ap.add_argument("--calibrate-runs")
    ap.add_argument("--method", action="append")
    ap.add_argument("--option", type=parse_option, action="append", default=[],
                    metavar="KEY=VALUE", help="a method option, for every method named")
    ap.add_argument("--checkpoint", help="weights for the learned methods named")
    args = ap.parse_args()
    data = load(args.data).select(args.runs)
    calib = load(args.data).select(args.calibrate_runs) if args.calibrate_runs else None
    print(f"runs {args.runs} of {args.data}; thresholds: "
          f"{'fit on ' + args.calibrate_runs if calib else 'stored defaults'}\n")
    print("| method | prior | F1 | RRE median / p90 (deg) | RTE median / p90 (m) | "
          + " | ".join(f"success ({m:g} m, {d:g}°)" for m, d in BOUNDS)
          + " | ≤ 2 m / ≤ 2° alone |")
    print("|---|---|---|---|---|" + "---|" * len(BOUNDS) + "---|")
    options = dict(args.option)
    kwargs = {"checkpoint": args.checkpoint} if args.checkpoint else {}
    for name in args.method or METHODS:
        m = get_matcher(name, **kwargs)
        m = m.with_options(**options) if options else m
        s = evaluate(m, data, calib, n_boot=0, breakdown=False, show=False).summary
        label = " ".join([name, *(f"{k}={v}" for k, v in args.option)])
        print(row(label, s), flush=True)


if __name__ == "__main__":
    main()
