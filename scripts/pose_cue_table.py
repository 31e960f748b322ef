"""Per-hypothesis cue table of coid-nognss's pose stage, for choosing cues out of fold.

For every pair of the given runs: the matcher's best K distinct pose hypotheses, each with its
cues (``coid.matchers.pose_cues.hypothesis_cues``) and its error against the pose fit on the
true correspondences (rotation in degrees, translation in metres). Written to one .npz; cached
(delete it to recompute). Usage:

    python scripts/pose_cue_table.py DATA --runs 069-083 --out out/nognss-oof/cues.npz [-k 8]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from coid.data.npz import load
from coid.matchers.coid import CoidNoGnssMatcher
from coid.matchers.geometric import class_mask
from coid.matchers.pose_cues import CUES, hypothesis_cues
from coid.matchers.registration import kabsch_2d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--runs", default="069-083")
    ap.add_argument("--out", required=True)
    ap.add_argument("-k", type=int, default=8)
    args = ap.parse_args()
    if Path(args.out).is_file():
        print(f"{args.out}: cached")
        return
    ps = load(args.data).select(args.runs)
    m = CoidNoGnssMatcher()
    rows = {k: [] for k in ("pair", "run", "rank", "yaw_err", "t_err", "move_err", *CUES)}
    for k in range(len(ps)):
        pair = ps.pair(k)
        gt = pair.ground_truth()
        if len(gt) < 2 or len(pair.a) == 0 or len(pair.b) == 0:
            continue
        a, b = pair.a.bev.astype(np.float64), pair.b.bev.astype(np.float64)
        r0, t0 = kabsch_2d(a[gt[:, 0]], b[gt[:, 1]])
        allowed = class_mask(pair)
        hyps = m.pose_hypotheses(a, b, allowed, None, None, args.k, rerank=False)
        cues = hypothesis_cues(pair, a, b, allowed, hyps, m.options)
        for h, (r, t, _) in enumerate(hyps):
            dy = np.degrees(np.arctan2(r[1, 0], r[0, 0]) - np.arctan2(r0[1, 0], r0[0, 0]))
            rows["pair"].append(k)
            rows["run"].append(int(pair.run))
            rows["rank"].append(h)
            rows["yaw_err"].append(abs((dy + 180) % 360 - 180))
            rows["t_err"].append(float(np.linalg.norm(t - t0)))
            ta = a[gt[:, 0]]
            rows["move_err"].append(float(np.linalg.norm(ta @ r.T + t - (ta @ r0.T + t0),
                                                         axis=1).max()))
            for c in CUES:
                rows[c].append(cues[c][h])
        if k % 200 == 0:
            print(k, len(ps), flush=True)
    os.makedirs(Path(args.out).parent, exist_ok=True)
    np.savez(args.out, **{k: np.asarray(v) for k, v in rows.items()})


if __name__ == "__main__":
    main()
