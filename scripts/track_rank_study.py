"""The track's prior as learned cues (issue 15j): add ``coid_fit.fit_track_rank``'s track ranker
to weights fit already, so that ``nognss_oof.py`` and ``follow_judge.py`` can judge the option
``pose_prior=learned`` without refitting every fold's scorer (the track ranker reads the
weights' own track, fit already; ``coid fit-coid`` writes none, the option having lost out of
fold: the model card, issue 15j). Never reads 084-087.

    python scripts/track_rank_study.py ../shared/data/cad/cad-val.npz --oof out/oof-rank \\
        --out out/oof-track [--shipped src/coid/checkpoints/coid.npz --shipped-out FILE]

For each fold F: ``OOF/fit-not-F.npz`` plus the track ranker fit on the other folds' runs, as
``OUT/fit-not-F.npz``; with ``--shipped``: that file plus the track ranker fit on its own runs.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from coid.data.npz import load
from coid.train import coid_fit

FOLDS = {"A": "071,075,076,080,083", "B": "077,078,081,082", "C": "069,070,072,073,079"}


def add_track_rank(data, src: str, out: str, rank=(), names=coid_fit.PRIOR_CUES) -> dict:
    """``src``'s weights plus the track ranker (on ``names``) fit on the runs they were fit on
    (and the simulated sets ``rank``), into ``out``."""
    weights = dict(np.load(src))
    report = json.loads(str(weights["meta"]))
    pairs = list(data.select(",".join(report["runs"])).pairs())
    got = coid_fit.fit_track_rank(weights, pairs, False, rank, names)
    report["nognss_track_rank_w"] = got
    weights["meta"] = np.array(json.dumps(report))
    coid_fit.write(out, weights)
    return got


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--oof", default="out/oof-rank", help="the folds' fits (nognss_oof.py)")
    ap.add_argument("--out", default="out/oof-track")
    ap.add_argument("--shipped", help="weights fit on 069-083 (the follow set's)")
    ap.add_argument("--shipped-out")
    ap.add_argument("--cues", default=",".join(coid_fit.PRIOR_CUES),
                    help="the track ranker's cues, comma-separated (rank_score among them)")
    ap.add_argument("--rank-data", action="append", default=[],
                    help="simulated sequences the track ranker also learns from")
    args = ap.parse_args()
    data = load(args.data)
    kw = {"rank": [p for d in args.rank_data for p in load(d).pairs()],
          "names": tuple(args.cues.split(","))}
    for f in FOLDS:
        got = add_track_rank(data, f"{args.oof}/fit-not-{f}.npz", f"{args.out}/fit-not-{f}.npz",
                             **kw)
        print(f"fold {f}: {json.dumps(got)}", flush=True)
    if args.shipped:
        got = add_track_rank(data, args.shipped, args.shipped_out, **kw)
        print(f"{args.shipped}: {json.dumps(got)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
