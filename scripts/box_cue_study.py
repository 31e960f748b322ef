"""The box cues' value: F1 with and without them, and their paired difference, over whole runs.

For each method, the threshold is fit on CALIB (other runs: another simulation seed) separately
with and without the cues, then REPORT is evaluated; the 95 % intervals resample REPORT's runs,
the same draws for both arms, so the difference's interval is paired. Prints a Markdown table
(and, with --json, one JSON object a line).

    python scripts/box_cue_study.py REPORT --calibrate CALIB [--method coid ...] [--option k=v]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from coid.data.npz import load
from coid.eval import metrics
from coid.eval.protocol import counts_of, evaluate
from coid.matchers.cli import parse_option
from coid.matchers.registry import get_matcher

METHODS = ("coid", "coid-nognss", "geometric-nognss")


def arm(method: str, report, calib, cues: str, options: dict):
    m = get_matcher(method).with_options(box_cues=cues, **options)
    ev = evaluate(m, report, calib, n_boot=0, breakdown=False, show=False)
    runs, rc = metrics.per_run(counts_of(ev.outcomes), np.array([o.run for o in ev.outcomes]))
    return ev.summary, runs, rc


def study(method, report, calib, options, n_boot=2000, seed=0) -> dict:
    on, runs, rc_on = arm(method, report, calib, "auto", options)
    off, runs_off, rc_off = arm(method, report, calib, "off", options)
    assert (runs == runs_off).all()
    # one set of run draws for both arms and their difference (paired)
    lo, hi = metrics.bootstrap_prf(np.stack([rc_on, rc_off]), n_boot, seed)
    delta = metrics.bootstrap_f1_difference(np.stack([rc_off, rc_on]), n_boot, seed)
    return {"method": method, "runs": len(runs), "pairs": on["n_pairs"],
            "f1_cues": on["f1"], "f1_cues_ci": [float(lo[0, 2]), float(hi[0, 2])],
            "threshold_cues": on["threshold"],
            "f1_off": off["f1"], "f1_off_ci": [float(lo[1, 2]), float(hi[1, 2])],
            "threshold_off": off["threshold"],
            "delta": on["f1"] - off["f1"], "delta_ci": list(delta),
            "precision_cues": on["precision"], "precision_off": off["precision"],
            "recall_cues": on["recall"], "recall_off": off["recall"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("report")
    p.add_argument("--calibrate", required=True, help="pairs to fit each threshold on")
    p.add_argument("--method", action="append", help=f"default: {', '.join(METHODS)}")
    p.add_argument("--option", type=parse_option, action="append", default=[],
                   metavar="KEY=VALUE", help="a method option for both arms (box_cues aside)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    report, calib = load(args.report), load(args.calibrate)
    print(f"report {args.report} ({len(report)} pairs, {len(report.runs())} runs); "
          f"thresholds fit on {args.calibrate} ({len(calib)} pairs)", file=sys.stderr)
    print("| method | F1 with box cues [95 % CI] | F1 without [95 % CI] | "
          "difference [95 % CI] |\n|---|---|---|---|")
    for method in args.method or METHODS:
        r = study(method, report, calib, dict(args.option))
        print(f"| {method} | {r['f1_cues']:.3f} [{r['f1_cues_ci'][0]:.3f}, "
              f"{r['f1_cues_ci'][1]:.3f}] | {r['f1_off']:.3f} [{r['f1_off_ci'][0]:.3f}, "
              f"{r['f1_off_ci'][1]:.3f}] | {r['delta']:+.3f} [{r['delta_ci'][0]:+.3f}, "
              f"{r['delta_ci'][1]:+.3f}] |", flush=True)
        if args.json:
            print(json.dumps(r), file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
