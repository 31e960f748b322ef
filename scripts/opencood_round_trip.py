"""Simulate in both formats, import the OpenCOOD one, and score every method that needs no
appearance on both: the figures must agree to the last digit.

    python scripts/opencood_round_trip.py --pairs 40 --pairs-per-run 10 --out /tmp/oc-rt

Thresholds are fit on the first half of the runs, reported on the rest. ``coid`` and
``coid-nognss`` take their geometry-only weights (coid-noapp.npz), so that the simulator's HOG
plays no part. Needs the 'sim' and 'v2x' extras.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from coid.cli import main
from coid.data import npz
from coid.eval.protocol import evaluate
from coid.matchers.registry import get_matcher

NOAPP = str(Path(__file__).resolve().parents[1] / "src/coid/checkpoints/coid-noapp.npz")
METHODS = {"gnss": {}, "gnss-consensus": {}, "geometric-nognss": {}, "cbm": {},
           "cbm-noprior": {}, "boxreg-noprior": {}, "coid": {"checkpoint": NOAPP},
           "coid-nognss": {"checkpoint": NOAPP}}


def run(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--pairs-per-run", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    out = Path(args.out)
    assert main(["simulate", "--pairs", str(args.pairs), "--pairs-per-run",
                 str(args.pairs_per_run), "--seed", str(args.seed), "--out", str(out / "sim"),
                 "--format", "opencood", "--no-progress"]) == 0
    assert main(["import-opencood", str(out / "sim" / "opencood"), str(out / "imported.npz")]) == 0
    sets = {"coid format": npz.load(out / "sim"), "OpenCOOD, imported": npz.load(
        out / "imported.npz", feature_dim=None)}
    runs = sets["coid format"].runs()
    calib, report = ",".join(runs[: len(runs) // 2]), ",".join(runs[len(runs) // 2:])
    print(f"\n{args.pairs} pairs, runs {report} reported, thresholds fit on runs {calib}\n")
    print("| method | set | threshold | precision | recall | F1 |\n|---|---|---|---|---|---|")
    same = True
    for method, kw in METHODS.items():
        rows = []
        for name, ps in sets.items():
            s = evaluate(get_matcher(method, **kw), ps.select(report), ps.select(calib),
                         n_boot=0, breakdown=False, show=False).summary
            rows.append((s["threshold"], s["precision"], s["recall"], s["f1"]))
            print(f"| `{method}` | {name} | {s['threshold']:.3g} | {s['precision']:.4f} | "
                  f"{s['recall']:.4f} | {s['f1']:.4f} |")
        same &= rows[0] == rows[1]
    print(f"\nidentical figures for every method: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(run())
