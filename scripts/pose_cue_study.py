"""Which cues (and which ranker) close the gap between coid-nognss's top-ranked pose and the
truth among its hypotheses, out of fold over runs 069-083 (never 084-087).

Per fold F of ``scripts/nognss_oof.py``, with that fold's fit (``OOF/fit-not-F.npz``: the scorer
fit on the other two folds, made by ``nognss_oof.py``), the cues of every pair's 8 hypotheses
are tabled (``pose_cues.CUES`` plus the inlier, appearance and scorer cues; cached under OUT).
A ranker is fit on the other folds' pairs (the scorer's own training pairs, as ``fit-coid``
does) and judged on F: the share of pairs whose top-ranked hypothesis lies within 2 m and 2
degrees of the pose fit on the true pairs.

    python scripts/pose_cue_study.py ../shared/data/cad/cad-val.npz [--oof out/nognss-oof]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from coid.data.npz import load
from coid.matchers.coid import CoidNoGnssMatcher
from coid.matchers.geometric import class_mask
from coid.matchers.pose_cues import (
    APPEARANCE_CUES,
    CUES,
    INLIER_CUES,
    MLP_RANK_CUES,
    SCORER_CUES,
    hypothesis_cues,
    mlp_scores,
)
from coid.matchers.registration import kabsch_2d
from coid.train.pose_rank import (
    angle_diff,
    fit_mlp_ranker,
    fit_ranker,
    right_poses,
    yaw_deg,
)

sys.path.insert(0, str(Path(__file__).parent))
from nognss_oof import FOLDS  # noqa: E402  (the folds of whole runs 069-083)

TABLED = (*(c for c in CUES if not c.startswith("height")), *INLIER_CUES, *APPEARANCE_CUES,
          *SCORER_CUES)
SHIPPED = ("first", "vis_first", "support", "n_inliers", "lone_in_view", "occluded_lone",
           "veh_hit", "veh_miss")  # the third round's RANK_CUES
SETS = {
    "round three's RANK_CUES": SHIPPED,
    "MLP_RANK_CUES (this round's MLP ranker)": MLP_RANK_CUES,
    "+ gain": SHIPPED + ("gain",),
    "+ scorer cues": SHIPPED + SCORER_CUES,
    "+ appearance": SHIPPED + APPEARANCE_CUES,
    "+ inlier geometry": SHIPPED + INLIER_CUES,
    "+ all": SHIPPED + INLIER_CUES + APPEARANCE_CUES + SCORER_CUES,
    "+ gain, appearance": SHIPPED + ("gain",) + APPEARANCE_CUES,
    "+ gain, n_probable": SHIPPED + ("gain", "n_probable"),
    "+ hog_inlier": SHIPPED + ("hog_inlier",),
    "+ grid_dev": SHIPPED + ("grid_dev",),
    "+ off_grid": SHIPPED + ("off_grid",),
    "+ grid_dev, off_grid (= RANK_CUES)": SHIPPED + ("grid_dev", "off_grid"),
    "+ grid, gain": SHIPPED + ("grid_dev", "off_grid", "gain"),
    "+ grid, hog_inlier": SHIPPED + ("grid_dev", "off_grid", "hog_inlier"),
    "+ grid, hog_inlier, gain": SHIPPED + ("grid_dev", "off_grid", "hog_inlier", "gain"),
    "+ grid, veh_in_view": SHIPPED + ("grid_dev", "off_grid", "veh_in_view"),
    "+ hog_inlier, gain": SHIPPED + ("hog_inlier", "gain"),
    "+ hog_inlier, gain, rms": SHIPPED + ("hog_inlier", "gain", "rms"),
    "+ hog_inlier, rms": SHIPPED + ("hog_inlier", "rms"),
    "+ app_inlier": SHIPPED + ("app_inlier",),
    "+ rms": SHIPPED + ("rms",),
    "+ tight": SHIPPED + ("tight",),
    "+ near_lone": SHIPPED + ("near_lone",),
    "+ n_probable": SHIPPED + ("n_probable",),
    "+ p_mean": SHIPPED + ("p_mean",),
}


def table(data, weights: str, path: Path, k: int = 8) -> dict:
    """{x [N, C], right [N], group [N], run [P]} over the pairs with a true pose."""
    if path.is_file():
        return dict(np.load(path))
    m = CoidNoGnssMatcher(checkpoint=weights, hypotheses=k)
    pairs = [p for p in data.pairs() if len(p.ground_truth()) >= 2]
    xs, ys, gs, es = [], [], [], []
    for lo in range(0, len(pairs), 256):
        chunk = pairs[lo:lo + 256]
        for g, pair, (s_app, hog) in zip(range(lo, lo + len(chunk)), chunk,
                                         m.appearance(chunk)):
            gt = pair.ground_truth()
            a, b = m.planes(pair)
            allowed = class_mask(pair)
            scorer = m.scorer_for(pair)
            r0, t0 = kabsch_2d(a[gt[:, 0]], b[gt[:, 1]])
            poses = m.pose_hypotheses(a, b, allowed, s_app, None, k, rerank=False)
            cues = hypothesis_cues(
                pair, a, b, allowed, poses, m.options, TABLED, s_app, hog,
                lambda r, t, n, q=(pair, a, b): m.probabilities(*q, r, t, n, s_app, hog, scorer),  # noqa: B023
                float(scorer.p_min))
            xs.append(np.stack([cues[c] for c in TABLED], 1))
            ys.append(right_poses(poses, r0, t0))
            gs.append(np.full(len(poses), g))
            es.append([(np.linalg.norm(t - t0), abs(angle_diff(yaw_deg(r), yaw_deg(r0))))
                       for r, t, _ in poses])
    t = {"err": np.concatenate(es), "x": np.concatenate(xs),
         "right": np.concatenate(ys).astype(bool),
         "group": np.concatenate(gs), "run": np.array([p.run for p in pairs])}
    np.savez(path, **t)
    return t


def top_right(t, test, score) -> np.ndarray:
    """[P_test] bool: the top-scored hypothesis of each test pair is right (ties: support's
    order)."""
    ok = []
    for g in np.flatnonzero(test):
        rows = np.flatnonzero(t["group"] == g)
        ok.append(t["right"][rows[np.argmax(score[rows])]])
    return np.array(ok, bool)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--oof", default="out/nognss-oof")
    ap.add_argument("--out", default="out/pose-cue-study")
    ap.add_argument("--hypotheses", type=int, default=8)
    ap.add_argument("--ranker", choices=("logit", "mlp"), default="logit")
    ap.add_argument("--hidden", type=int, default=8)
    ap.add_argument("--l2", type=float, default=1e-2, help="the MLP ranker's hidden layer")
    ap.add_argument("--logit-l2", type=float, default=1e-3, help="also the MLP's linear part")
    ap.add_argument("--only", help="cue sets whose label contains this")
    ap.add_argument("--honest", action="store_true",
                    help="the ranker's training cues from scorers that never saw their pairs: "
                         "a fold's pairs scored by the fit on one other fold alone "
                         "(OOF/fit-only-G.npz)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = load(args.data).select(",".join(FOLDS.values()))
    k = args.hypotheses
    tag = "" if k == 8 else f"-k{k}"
    tables = {f: table(data, str(Path(args.oof) / f"fit-not-{f}.npz"),
                       out / f"cues-{f}{tag}.npz", k) for f in FOLDS}
    honest = {}
    if args.honest:
        for f in FOLDS:
            for g in FOLDS:
                if g != f:
                    honest[f, g] = table(data.select(FOLDS[f]),
                                         str(Path(args.oof) / f"fit-only-{g}.npz"),
                                         out / f"cues-{f}-by-{g}{tag}.npz", k)
    print(f"{'cue set':28} " + "  ".join(f"{f:>5}" for f in FOLDS) + "   mean")
    for label, cues in SETS.items():
        if args.only and args.only not in label:
            continue
        cols = [TABLED.index(c) for c in cues]
        per = []
        for f, runs in FOLDS.items():
            t = tables[f]
            test = np.isin(t["run"], runs.split(","))
            rows = ~test[t["group"]]
            x = t["x"][:, cols]
            xr, yr, gr = x[rows], t["right"][rows], t["group"][rows]
            if honest:  # fold G's pairs scored by the fit on the third fold alone
                g, h = [o for o in FOLDS if o != f]
                parts = [honest[g, h], honest[h, g]]
                xr = np.concatenate([q["x"][:, cols] for q in parts])
                yr = np.concatenate([q["right"] for q in parts])
                gr = np.concatenate([parts[0]["group"], parts[1]["group"] + len(parts[0]["run"])])
            if args.ranker == "mlp":
                model = fit_mlp_ranker(xr, yr, gr, args.hidden, args.l2, l2_linear=args.logit_l2)
                score = mlp_scores(model, x, t["group"])
            else:
                score = x @ fit_ranker(xr, yr, gr, args.logit_l2)
            per.append(top_right(t, test, score).mean())
        print(f"{label:28} " + "  ".join(f"{v:.3f}" for v in per) + f"  {np.mean(per):.3f}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
