"""Which cues coid-nognss's learned pose re-ranking should read, chosen without runs 084-087.

For every pair with a true pose, the cues (``coid.matchers.pose_cues.CUES``, height aside) of its
8 pose hypotheses are tabled once (cached under OUT). Then, per cue set:

- out of fold on CAD: for each fold of ``scripts/nognss_oof.py`` the ranker is fit on the other
  two and judged on it: the share of pairs whose top-ranked hypothesis lies within 2 m and 2
  degrees of the pose fit on the true pairs (pose success), over all pairs and over the pairs of
  one vehicle behind the other (encounter "same arm", ``coid.data.encounter``);
- on simulated sets (``--sim NAME=DIR``, e.g. a follow-the-leader set from ``coid simulate
  --same-arm-share 0.6``): the ranker fit on all of CAD's runs 069-083 (and, with ``--train-sim
  DIR``, on those plus a simulated training set), judged on each set.

    python scripts/pose_rank_study.py ../shared/data/cad/cad-val.npz --sim follow=out/sim-follow
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from coid.data.encounter import encounter
from coid.data.npz import load
from coid.matchers.coid import CoidNoGnssMatcher
from coid.matchers.pose_cues import CUES
from coid.train.pose_rank import cue_table, fit_ranker

sys.path.insert(0, str(Path(__file__).parent))
from nognss_oof import FOLDS  # noqa: E402  (the folds of whole runs 069-083)

TABLED = tuple(c for c in CUES if not c.startswith("height"))
BASE = ("first", "vis_first", "support", "n_inliers", "lone_in_view", "occluded_lone")
SETS = {  # label: cues
    "support only (hypotheses=1)": ("first",),
    "visibility re-ranking": ("vis_first",),
    "issue-15 ranker (with veh_in_view)": BASE + ("veh_in_view", "veh_hit", "veh_dist"),
    "no veh_in_view": BASE + ("veh_hit", "veh_dist"),
    "veh_hit only": BASE + ("veh_hit",),
    "veh_hit + veh_miss": BASE + ("veh_hit", "veh_miss"),
    "no vehicle cues": BASE,
}


def table(data, path: Path):
    """{x [N, C], right [N], group [N], run [P], same_arm [P]} over the pairs with a true pose,
    cached in ``path``."""
    if path.is_file():
        return dict(np.load(path))
    pairs = [p for p in data.pairs() if len(p.ground_truth()) >= 2]
    m = CoidNoGnssMatcher(hypotheses=8)  # the pose stage reads no weights
    x, right, group = cue_table(m, pairs, show=False, names=TABLED)
    out = {"x": x, "right": right, "group": group, "run": np.array([p.run for p in pairs]),
           "same_arm": np.array([encounter(p) == "same arm" for p in pairs])}
    np.savez(path, **out)
    return out


def top_right(t, cols, w) -> np.ndarray:
    """[P] bool: the pair's top-scored hypothesis is right (ties: the support's order)."""
    score = t["x"][:, cols] @ w
    ok = np.zeros(t["group"].max() + 1, bool)
    for g in np.unique(t["group"]):
        rows = np.flatnonzero(t["group"] == g)
        ok[g] = t["right"][rows[np.argmax(score[rows])]]
    return ok


def fit(ts, cols):
    if len(cols) == 1:  # a single indicator: no fit, it is the rule itself
        return np.ones(1)
    x = np.concatenate([t["x"][:, cols] for t in ts])
    off = np.cumsum([0] + [t["group"].max() + 1 for t in ts])
    g = np.concatenate([t["group"] + o for t, o in zip(ts, off)])
    return fit_ranker(x, np.concatenate([t["right"] for t in ts]), g)


def subset(t, keep_pairs):
    rows = keep_pairs[t["group"]]
    new = np.cumsum(keep_pairs) - 1
    return {"x": t["x"][rows], "right": t["right"][rows], "group": new[t["group"][rows]],
            "run": t["run"][keep_pairs], "same_arm": t["same_arm"][keep_pairs]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--sim", action="append", default=[], help="NAME=DIR, a set to judge on")
    ap.add_argument("--train-sim", help="a simulated set added to the ranker's training pairs")
    ap.add_argument("--out", default="out/pose-rank-study")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cad = load(args.data).select(",".join(FOLDS.values()))
    t = table(cad, out / "cad-069-083.npz")
    sims = {k: table(load(v), out / f"sim-{k}.npz") for k, v in (s.split("=", 1) for s in args.sim)}
    extra = [table(load(args.train_sim), out / "train-sim.npz")] if args.train_sim else []
    head = "  ".join(f"{f:>5}" for f in FOLDS)
    print(f"{'cue set':38} {head}   mean  same-arm (n)  " + "  ".join(sims)
          + ("  [+sim train] " + " ".join(sims) if extra else ""))
    for label, cues in SETS.items():
        cols = [TABLED.index(c) for c in cues]
        per, same = [], []
        for runs in FOLDS.values():
            test = np.isin(t["run"], runs.split(","))
            w = fit([subset(t, ~test)], cols)
            ok = top_right(subset(t, test), cols, w)
            per.append(ok.mean())
            same.append(ok[t["same_arm"][test]])
        same = np.concatenate(same)
        w_all = fit([t], cols)
        sim = [top_right(s, cols, w_all).mean() for s in sims.values()]
        line = (f"{label:38} " + "  ".join(f"{v:.3f}" for v in per) + f"  {np.mean(per):.3f}"
                f"  {same.mean():.3f} ({len(same)})  " + "  ".join(f"{v:.3f}" for v in sim))
        if extra:
            w_mix = fit([t, *extra], cols)
            line += "   " + " ".join(f"{top_right(s, cols, w_mix).mean():.3f}"
                                     for s in sims.values())
        print(line, flush=True)
        print("    weights on all 069-083: "
              + ", ".join(f"{c} {v:+.3f}" for c, v in zip(cues, w_all)), flush=True)
    for k, s in sims.items():
        among = np.bincount(s["group"], s["right"]).clip(0, 1).mean()
        print(f"{k}: {len(s['run'])} pairs with a true pose, {s['same_arm'].mean():.0%} same arm; "
              f"the truth among the hypotheses in {among:.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
