"""The track's prior weight learned rather than chosen: fit by the re-ranking's own loss on CAD
sequences, then judged as ``nognss_oof.py`` and ``follow_judge.py`` judge (never 084-087).

``coid-nognss-track`` adds ``pose_prior_weight * exp(-d^2 / 2 sigma^2)`` to each hypothesis's
ranker score (``registration.prior_bonus``, d the largest displacement of a's objects between
the hypothesis and the previous frame's pose). Here that weight is the one parameter of a
conditional logit (softmax within each pair, as ``pose_rank.fit_ranker``) whose offset is the
ranker's own score: for fold F, the track runs at its defaults with ``OOF/fit-not-F.npz`` over
the other folds' runs in frame order, each pair's prior the track's own previous answer (so the
training priors come from weights fit on those runs), and the weight that best puts the mass on
the right hypotheses is then judged on F (the generation's prior weight set to it too). The
follow-set row: the weight fit with the shipped weights on all of 069-083.

    python scripts/track_prior_study.py ../shared/data/cad/cad-val.npz --oof out/oof-rank \\
        --follow out/sim-follow
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from coid.data.npz import load
from coid.eval.protocol import evaluate
from coid.matchers.coid import CoidNoGnssTrackMatcher
from coid.matchers.pose_cues import PRIOR_CUES
from coid.train.pose_rank import _groups_with_a_right, _softmax_groups, track_table

sys.path.insert(0, str(Path(__file__).parent))
from nognss_oof import FOLDS  # noqa: E402  (the folds of whole runs 069-083)


def prior_table(matcher, pairs) -> dict:
    """{base [N], near [N], right [N], group [N]} over the pairs (in frame order) that the track
    meets with a prior, several hypotheses and a true pose; the track advances over every pair
    (``pose_rank.track_table``: base its ranker's score, near the prior bonus's kernel)."""
    x, right, group = track_table(matcher, pairs, show=False)
    return {"base": x[:, PRIOR_CUES.index("rank_score")],
            "near": x[:, PRIOR_CUES.index("prior_kernel")], "right": right, "group": group}


def fit_weight(t: dict) -> float:
    """The prior bonus's weight w minimising the within-pair softmax loss of base + w * near,
    over the pairs with a right hypothesis (a grid of 0-32 in steps of 0.25)."""
    x, right, inv, n_groups = _groups_with_a_right(np.stack([t["base"], t["near"]], 1),
                                                   t["right"].astype(bool), t["group"])
    grid = np.arange(0.0, 32.001, 0.25)
    loss = [_softmax_groups(x[:, 0] + w * x[:, 1], inv, right, n_groups)[0] for w in grid]
    return float(grid[int(np.argmin(loss))])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--oof", default="out/oof-rank", help="the folds' fits (nognss_oof.py)")
    ap.add_argument("--follow", help="the simulated follow set")
    args = ap.parse_args()
    data = load(args.data)
    f1s = []
    for f, runs in FOLDS.items():
        train = ",".join(v for g, v in FOLDS.items() if g != f)
        weights = f"{args.oof}/fit-not-{f}.npz"
        t = prior_table(CoidNoGnssTrackMatcher(checkpoint=weights),
                        list(data.select(train).pairs()))
        w = fit_weight(t)
        m = CoidNoGnssTrackMatcher(checkpoint=weights, pose_prior_weight=w)
        ev = evaluate(m, data.select(runs), None, n_boot=0, show=False)
        f1s.append(ev.summary["f1"])
        print(f"fold {f}: {len(np.unique(t['group']))} training pairs with a prior, learned "
              f"weight {w:.2f}, F1 {ev.summary['f1']:.4f}", flush=True)
    print(f"out of fold mean F1 {np.mean(f1s):.4f}", flush=True)
    if args.follow:
        t = prior_table(CoidNoGnssTrackMatcher(),
                        list(data.select(",".join(FOLDS.values())).pairs()))
        w = fit_weight(t)
        ev = evaluate(CoidNoGnssTrackMatcher(pose_prior_weight=w), load(args.follow), None,
                      n_boot=0, breakdown=False, show=False)
        success = ev.summary.get("pose", {}).get("success", {}).get("2m_2deg", float("nan"))
        print(f"follow set: weight {w:.2f} (fit on 069-083, shipped weights), F1 "
              f"{ev.summary['f1']:.4f}, pose success (2 m, 2°) {success:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
