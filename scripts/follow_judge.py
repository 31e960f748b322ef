"""coid-nognss's pose re-ranking judged on simulated pairs, with weights fit on other data.

The set is meant to hold many pairs of one vehicle behind the other, which CAD's training runs
lack (the model card, checkpoints/coid.md):

    coid simulate --pairs 400 --pairs-per-run 50 --same-arm-share 0.6 --opposite-share 0.2 \\
        --seed 15 --out out/sim-follow
    python scripts/follow_judge.py out/sim-follow [--checkpoint FILE]

Each row: F1 at the weights' stored p_min, and pose success at (2 m, 2 deg).
"""

from __future__ import annotations

import argparse
import sys

from coid.data.npz import load
from coid.eval.protocol import evaluate
from coid.matchers.registry import get_matcher

ROWS = [  # (method, options)
    ("coid-nognss", {"hypotheses": 1}),
    ("coid-nognss", {"ranker": "linear"}),  # the fourth round's default
    ("coid-nognss", {}),
    ("coid-nognss-track", {"hypotheses": 1, "pose_prior_weight": 2.0}),
    ("coid-nognss", {"ranker": "mlp"}),
    ("coid-nognss-track", {"ranker": "linear", "track_rerank": False,  # round three's default
                           "pose_prior_weight": 2.0}),
    ("coid-nognss-track", {"ranker": "linear", "track_rerank": True, "pose_prior_weight": 2.0}),
    ("coid-nognss-track", {"ranker": "mlp", "track_rerank": False, "pose_prior_weight": 2.0}),
    ("coid-nognss-track", {"ranker": "mlp", "pose_prior_weight": 2.0}),  # the fourth's first
    ("coid-nognss-track", {"ranker": "mlp", "pose_prior_weight": 8.0}),
    ("coid-nognss-track", {"ranker": "mlp"}),  # the fourth round's default
    ("coid-nognss-track", {}),
] + [("coid-nognss", {"ranker": "blend", "ranker_mlp_share": s})  # issue 15h
     for s in (0.7, 0.8, 0.85, 0.9, 0.95)] + [
    ("coid-nognss-track", {"ranker": "blend", "ranker_mlp_share": s}) for s in (0.9, 0.95)] + [
    ("coid-nognss-track", {"pose_prior_weight": w}) for w in (2.0, 3.0, 6.0, 8.0)] + [
    ("coid-nognss-track", {"pose_prior": "learned"})] + [  # issue 15j (weights with a track
    # ranker; for more hypotheses, weights whose rankers were fit at that many)
    (m, {"hypotheses": k}) for k in (12, 16) for m in ("coid-nognss", "coid-nognss-track")] + [
    ("coid-nognss-track", {"pose_prior": "learned", "hypotheses": 16})]  # issue 15k


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--checkpoint", help="default: the shipped weights")
    ap.add_argument("--only", help="rows whose label contains this text only")
    args = ap.parse_args()
    data = load(args.data)
    kw = {"checkpoint": args.checkpoint} if args.checkpoint else {}
    for method, options in ROWS:
        label = method + "".join(f" --option {k}={v}" for k, v in options.items())
        if args.only and args.only not in label:
            continue
        m = get_matcher(method, **kw).with_options(**options)
        ev = evaluate(m, data, None, n_boot=0, breakdown=False, show=False)
        success = ev.summary.get("pose", {}).get("success", {}).get("2m_2deg", float("nan"))
        print(f"{label:55} F1 {ev.summary['f1']:.4f}  pose success (2 m, 2°) {success:.3f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
