"""Where coid-nognss's pose misses are: the truth among the hypotheses (oracle) and the ranker's
top-1 against it, per fold of ``scripts/nognss_oof.py``, never reading runs 084-087.

For every pair of runs 069-083 with a true pose (two true correspondences): the k best distinct
hypotheses (k = 8, 16, 32, ``CoidNoGnssMatcher.pose_hypotheses``; the pose stage reads no
weights), whether each lies within 2 m and 2 degrees of the pose fit on the true pairs, and the
cues of the 8 (cached under OUT). The ranker (``RANK_CUES``, ``fit_ranker``) is fit on two folds
and judged on the third. The misses are broken down by covisible count, encounter
(``coid.data.encounter``) and the cameras' distance.

    python scripts/pose_limits.py ../shared/data/cad/cad-val.npz [--out out/pose-limits]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from coid.data.encounter import encounter, pair_poses
from coid.data.npz import load
from coid.matchers.coid import CoidNoGnssMatcher
from coid.matchers.geometric import class_mask
from coid.matchers.pose_cues import CUES, RANK_CUES, hypothesis_cues
from coid.matchers.registration import kabsch_2d
from coid.train.pose_rank import fit_ranker, right_poses

sys.path.insert(0, str(Path(__file__).parent))
from nognss_oof import FOLDS  # noqa: E402  (the folds of whole runs 069-083)

KS = (8, 16, 32)
TABLED = tuple(c for c in CUES if not c.startswith("height"))


def right_of(poses, r0, t0) -> np.ndarray:
    return np.array(right_poses(poses, r0, t0), bool)


def table(data, path: Path) -> dict:
    """Per pair: run, n_cov, encounter, range; per k: the index of the first right hypothesis
    (-1: none); the cues [N, C] and right [N] of the 8, grouped by pair."""
    if path.is_file():
        return dict(np.load(path))
    m = CoidNoGnssMatcher(hypotheses=8)
    pairs = [p for p in data.pairs() if len(p.ground_truth()) >= 2]
    out = {"run": [], "n_cov": [], "enc": [], "range": [], "x": [], "right": [], "group": []}
    out.update({f"first_right_{k}": [] for k in KS})
    for g, pair in enumerate(pairs):
        gt = pair.ground_truth()
        a, b = m.planes(pair)
        allowed = class_mask(pair)
        r0, t0 = kabsch_2d(a[gt[:, 0]], b[gt[:, 1]])
        for k in KS:
            poses = m.pose_hypotheses(a, b, allowed, None, None, k, rerank=False)
            ok = right_of(poses, r0, t0)
            out[f"first_right_{k}"].append(int(np.argmax(ok)) if ok.any() else -1)
            if k == 8:
                cues = hypothesis_cues(pair, a, b, allowed, poses, m.options, TABLED)
                out["x"].append(np.stack([cues[c] for c in TABLED], 1))
                out["right"].append(ok)
                out["group"].append(np.full(len(poses), g))
        pa, pb = pair_poses(pair)
        out["range"].append(np.linalg.norm(pa[1][:2] - pb[1][:2]) if pa and pb else np.nan)
        out["run"].append(pair.run)
        out["n_cov"].append(len(gt))
        out["enc"].append(encounter(pair))
    t = {k: (np.concatenate(v) if k in ("x", "right", "group") else np.array(v))
         for k, v in out.items()}
    np.savez(path, **t)
    return t


def ranked_right(t, test, w) -> np.ndarray:
    """[P] bool over the test pairs: the top-scored hypothesis (of 8) is right."""
    cols = [TABLED.index(c) for c in RANK_CUES]
    score = t["x"][:, cols] @ w
    ok = np.zeros(len(t["run"]), bool)
    for g in np.flatnonzero(test):
        rows = np.flatnonzero(t["group"] == g)
        ok[g] = t["right"][rows[np.argmax(score[rows])]]
    return ok[test]


def fit_on(t, train):
    cols = [TABLED.index(c) for c in RANK_CUES]
    rows = train[t["group"]]
    return fit_ranker(t["x"][rows][:, cols], t["right"][rows], t["group"][rows])


def breakdown(name, values, oracle, ranked, support):
    print(f"\nby {name}: pairs, support top-1, ranker top-1, oracle@8, oracle@32; "
          "misses of the ranker with the truth among 8 / truth not among 8")
    for v in values["order"]:
        s = values["of"] == v
        if not s.any():
            continue
        print(f"  {str(v):14} {s.sum():5d}  {support[s].mean():.3f}  {ranked[s].mean():.3f}  "
              f"{oracle[8][s].mean():.3f}  {oracle[32][s].mean():.3f}   "
              f"{(oracle[8][s] & ~ranked[s]).sum():4d} / {(~oracle[8][s]).sum():4d}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--out", default="out/pose-limits")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t = table(load(args.data).select(",".join(FOLDS.values())), out / "cad-069-083.npz")
    print(f"{len(t['run'])} pairs with a true pose; per fold: oracle@8/16/32, support top-1, "
          "ranker top-1 (fit on the other two folds), ranker / oracle@8")
    ranked = np.zeros(len(t["run"]), bool)
    rows = []
    for f, runs in FOLDS.items():
        test = np.isin(t["run"], runs.split(","))
        ranked[test] = ranked_right(t, test, fit_on(t, ~test))
        orc = [(t[f"first_right_{k}"][test] >= 0).mean() for k in KS]
        sup = (t["first_right_8"][test] == 0).mean()
        rows.append([*orc, sup, ranked[test].mean()])
        print(f"  {f}: " + " / ".join(f"{v:.3f}" for v in orc)
              + f"   {sup:.3f}   {ranked[test].mean():.3f}   {ranked[test].mean() / orc[0]:.3f}")
    mean = np.mean(rows, 0)
    print("  mean: " + " / ".join(f"{v:.3f}" for v in mean[:3])
          + f"   {mean[3]:.3f}   {mean[4]:.3f}   {mean[4] / mean[0]:.3f}")
    oracle = {k: t[f"first_right_{k}"] >= 0 for k in KS}
    support = t["first_right_8"] == 0
    n_cov = np.minimum(t["n_cov"], 8)
    breakdown("covisible count (8: 8 or more)", {"of": n_cov, "order": range(2, 9)},
              oracle, ranked, support)
    breakdown("encounter", {"of": t["enc"], "order": ("same arm", "crossing", "opposite",
                                                        "unknown")}, oracle, ranked, support)
    bins = np.digitize(t["range"], [20, 30, 40, 50, 60])
    names = np.array(["<20 m", "20-30 m", "30-40 m", "40-50 m", "50-60 m", ">=60 m"])
    breakdown("cameras' distance", {"of": names[bins], "order": names}, oracle, ranked, support)
    breakdown("run", {"of": t["run"], "order": sorted(set(t["run"]))}, oracle, ranked, support)
    return 0


if __name__ == "__main__":
    sys.exit(main())
