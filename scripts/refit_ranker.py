"""Refit only the no-GNSS pose re-ranking of a weights file, on the runs it was fit on
(``coid_fit.fit_rank``: the ranker reads no MLP, so this is what ``coid fit-coid`` would write for
it with today's ``RANK_CUES`` and ``RANK_HYPOTHESES``), into a new file. For judging a cue set
out of fold without refitting every fold's scorer.

    python scripts/refit_ranker.py DATA WEIGHTS OUT [--hypotheses 16]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from coid.data.npz import load
from coid.train import coid_fit


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("weights")
    ap.add_argument("out")
    ap.add_argument("--hypotheses", type=int, default=coid_fit.RANK_HYPOTHESES)
    ap.add_argument("--rank-data", action="append", default=[],
                    help="simulated pairs the rankers also learn from (repeatable)")
    args = ap.parse_args()
    weights = dict(np.load(args.weights))
    report = json.loads(str(weights["meta"]))
    coid_fit.RANK_HYPOTHESES = args.hypotheses
    pairs = list(load(args.data).select(",".join(report["runs"])).pairs())
    rank_pairs = [p for d in args.rank_data for p in load(d).pairs()]
    report["nognss_rank_w"] = coid_fit.fit_rank(weights, pairs, show=False, rank_pairs=rank_pairs)
    if args.rank_data:
        report["rank_data"] = f"{', '.join(args.rank_data)} ({len(rank_pairs)} pairs)"
    report["rank_hypotheses"] = args.hypotheses
    weights["meta"] = np.array(json.dumps(report))
    coid_fit.write(args.out, weights)
    print(json.dumps(report["nognss_rank_w"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
