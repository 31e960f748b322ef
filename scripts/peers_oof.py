"""Choose a matcher's option defaults by mean out-of-fold F1 over folds of whole runs.

Each setting's outputs are prepared once on the runs given; each fold's threshold is fit on the
other folds (the engine's ``fit_threshold``) and its F1 counted on the fold.

    python scripts/peers_oof.py ../shared/data/cad/cad-val.npz --method cbm \
        --runs 069-083 --folds 5 --option sigma2=2,3,4 --option matches=consensus,pose
"""

from __future__ import annotations

import argparse
import itertools
import json

import numpy as np

from coid.data.npz import load
from coid.eval import metrics
from coid.eval.protocol import fit_threshold, prepare_all
from coid.matchers.registry import get_matcher


def parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def oof_f1(name: str, options: dict, pairs, folds: list[set]) -> tuple[float, list[float]]:
    matcher = get_matcher(name, **options)
    _, prepared, _ = prepare_all(matcher, pairs, name, show=False)
    runs = np.array([p.run for p in pairs])
    f1s = []
    for fold in folds:
        test = np.isin(runs, list(fold))
        train = np.nonzero(~test)[0]
        fit = fit_threshold(matcher, [pairs[k] for k in train], [prepared[k] for k in train])
        counts = np.array([metrics.pair_counts(matcher.decide(prepared[k], fit["threshold"]).pairs,
                                               pairs[k].ground_truth())
                           for k in np.nonzero(test)[0]])
        f1s.append(metrics.pooled(counts)[2])
    return float(np.mean(f1s)), f1s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data")
    p.add_argument("--method", required=True)
    p.add_argument("--runs", default="069-083")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--option", action="append", default=[], metavar="KEY=V1,V2",
                   help="values to try (the product of all keys is scanned)")
    args = p.parse_args()
    data = load(args.data).select(args.runs)
    pairs = list(data.pairs())
    runs = data.runs()
    folds = [set(f) for f in np.array_split(np.array(runs), args.folds)]
    keys, values = [], []
    for opt in args.option:
        key, _, vals = opt.partition("=")
        keys.append(key)
        values.append([parse_value(v) for v in vals.split(",")])
    for combo in itertools.product(*values):
        options = dict(zip(keys, combo))
        mean, f1s = oof_f1(args.method, options, pairs, folds)
        print(json.dumps({"method": args.method, "options": options, "oof_f1": round(mean, 4),
                          "fold_f1": [round(f, 4) for f in f1s]}), flush=True)


if __name__ == "__main__":
    main()
