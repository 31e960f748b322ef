"""The track's prior as learned cues (issue 15j): add ``coid_fit.fit_track_rank``'s track ranker
to weights fit already, so that ``nognss_oof.py`` and ``follow_judge.py`` can judge the option
``pose_prior=learned`` without refitting every fold's scorer (the track ranker reads the
weights' own track, fit already; ``coid fit-coid`` writes none, the option having lost out of
fold: the model card, issue 15j). Never reads 084-087.

    python scripts/track_rank_study.py ../shared/data/cad/cad-val.npz --oof out/oof-rank \\
        --out out/oof-track [--shipped src/coid/checkpoints/coid.npz --shipped-out FILE] \\
        [--hypotheses 16] [--held-out --ranker-data out/sim-rank-16 --ranker-data ...]

For each fold F: ``OOF/fit-not-F.npz`` plus the track ranker fit on the other folds' runs, as
``OUT/fit-not-F.npz``; with ``--shipped``: that file plus the track ranker fit on its own runs.
``--hypotheses K``: the track runs at K hypotheses while its table is made (for weights whose
rankers were fit at K, ``refit_ranker.py``). ``--held-out`` (issue 15k): the training priors
come from tracks driven by weights that did not see the run: for fold F's fit, the runs of each
other fold G by F's fit with its pose rankers refit on the third fold alone (and the
``--ranker-data`` sets, fit-coid's ``--rank-data``; the MLP and p_min are F's fit's, which saw
G); for the shipped file, each fold's runs by ``OOF/fit-not-F.npz``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from coid.data.npz import load
from coid.train import coid_fit

sys.path.insert(0, str(Path(__file__).parent))
from nognss_oof import FOLDS  # noqa: E402  (the folds of whole runs 069-083)


def add_track_rank(data, src: str, out: str, rank=(), names=coid_fit.PRIOR_CUES, options=None,
                   drivers=()) -> dict:
    """``src``'s weights plus the track ranker (on ``names``) fit on the runs they were fit on
    (and the simulated sets ``rank``), into ``out``; ``drivers`` as ``fit_track_rank``'s."""
    weights = dict(np.load(src))
    report = json.loads(str(weights["meta"]))
    pairs = list(data.select(",".join(report["runs"])).pairs())
    got = coid_fit.fit_track_rank(weights, pairs, False, rank, names, options, drivers)
    report["nognss_track_rank_w"] = got
    if drivers:
        report["track_rank_priors"] = "held out (scripts/track_rank_study.py --held-out)"
    weights["meta"] = np.array(json.dumps(report))
    coid_fit.write(out, weights)
    return got


def refit_on(data, weights: dict, runs: str, ranker_data=()) -> dict:
    """``weights`` with their pose rankers refit (``coid_fit.fit_rank``, at
    ``coid_fit.RANK_HYPOTHESES``) on ``runs`` alone (and the simulated ``ranker_data``)."""
    w = dict(weights)
    coid_fit.fit_rank(w, list(data.select(runs).pairs()), False, list(ranker_data))
    return w


def held_out_drivers(data, oof: str, fold: str | None, ranker_data=()) -> list:
    """[(weights, pairs)]: for fold ``fold``'s fit, each other fold's runs and that fit with its
    rankers refit on the third fold; for the shipped file (``fold`` None), each fold's runs and
    ``OOF/fit-not-F.npz``."""
    if fold is None:
        return [(dict(np.load(f"{oof}/fit-not-{f}.npz")), list(data.select(runs).pairs()))
                for f, runs in FOLDS.items()]
    base = dict(np.load(f"{oof}/fit-not-{fold}.npz"))
    rest = [f for f in FOLDS if f != fold]
    return [(refit_on(data, base, FOLDS[other], ranker_data), list(data.select(FOLDS[g]).pairs()))
            for g, other in (rest, rest[::-1])]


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
    ap.add_argument("--hypotheses", type=int, default=coid_fit.RANK_HYPOTHESES,
                    help="the track's hypotheses while it makes its table (and the held-out "
                         "rankers' refit)")
    ap.add_argument("--held-out", action="store_true",
                    help="training priors from tracks driven by weights that did not see the run")
    ap.add_argument("--ranker-data", action="append", default=[],
                    help="with --held-out: simulated sets the refit rankers also learn from")
    args = ap.parse_args()
    data = load(args.data)
    coid_fit.RANK_HYPOTHESES = args.hypotheses
    ranker_data = [p for d in args.ranker_data for p in load(d).pairs()]
    kw = {"rank": [p for d in args.rank_data for p in load(d).pairs()],
          "names": tuple(args.cues.split(",")), "options": {"hypotheses": args.hypotheses}}
    for f in FOLDS:
        drivers = held_out_drivers(data, args.oof, f, ranker_data) if args.held_out else ()
        got = add_track_rank(data, f"{args.oof}/fit-not-{f}.npz", f"{args.out}/fit-not-{f}.npz",
                             drivers=drivers, **kw)
        print(f"fold {f}: {json.dumps(got)}", flush=True)
    if args.shipped:
        drivers = held_out_drivers(data, args.oof, None) if args.held_out else ()
        got = add_track_rank(data, args.shipped, args.shipped_out, drivers=drivers, **kw)
        print(f"{args.shipped}: {json.dumps(got)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
