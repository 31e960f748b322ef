"""Compare weights on runs no network trained or early-stopped on: leave one run out.

For each run R of ``--runs`` (default 081-083, the shipped DMGM's θ-fit runs), θ is fit on the
other runs and the weights are scored on R; P, R and F1 are pooled over the runs. This is how a
retrained ``dmgm.pt`` is compared with the one it would replace, without reading 084-087.

    python scripts/dmgm_loro.py --method dmgm [--checkpoint X.pt] [--option gnss_prior=true]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="../shared/data/cad/cad-val.npz")
    p.add_argument("--method", default="dmgm")
    p.add_argument("--checkpoint", help="weights (default: the shipped ones)")
    p.add_argument("--runs", default="081,082,083", help="comma-separated run ids")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    runs = args.runs.split(",")
    tp = fp = fn = 0.0
    for r in runs:
        cal = ",".join(x for x in runs if x != r)
        cmd = [sys.executable, "-m", "coid", "evaluate", args.data, "--method", args.method,
               "--runs", r, "--calibrate-runs", cal, "--json", "--no-progress"]
        cmd += ["--checkpoint", args.checkpoint] if args.checkpoint else []
        cmd += [a for o in args.option for a in ("--option", o)]
        j = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
        # the JSON gives rates; the counts follow from the truth per class
        n_truth = sum(c["n_truth"] for c in j["by_class"].values())
        correct = round(j["recall"] * n_truth)
        retrieved = round(correct / j["precision"]) if j["precision"] > 0 else 0
        tp, fp, fn = tp + correct, fp + retrieved - correct, fn + n_truth - correct
        print(f"run {r}: F1 {j['f1']:.3f} (θ {j['threshold']:g} fit on {cal})")
    prec = tp / (tp + fp) if tp + fp else 0.0
    rec = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * prec * rec / (prec + rec) if prec + rec else 0.0
    print(f"pooled over {','.join(runs)}: P {prec:.3f} R {rec:.3f} F1 {f1:.3f}")


if __name__ == "__main__":
    main()
