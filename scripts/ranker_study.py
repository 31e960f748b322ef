"""The learned re-ranking's variants judged by top-1 pose success alone, out of fold over runs
069-083 (never 084-087) and on the simulated follow set, without any scorer.

The rankers read only geometric cues (``pose_rank.cue_table``: no scorer, no appearance), so a
ranker's choice, and so ``coid-nognss``'s pose, is the same whatever scorer a weights file holds.
Per fold F of ``scripts/nognss_oof.py`` a ranker is fit on the other two folds' pairs (plus any
``--train-sim`` pairs) and judged on F: the share of pairs whose top-ranked hypothesis lies
within 2 m and 2 degrees of the pose fit on the true pairs (the same as ``pose_cue_study.py``'s
proxy, in seconds once the cues are cached under OUT). The follow-set column: the ranker fit on
all of 069-083 (plus ``--train-sim``), judged on ``--follow``.

    python scripts/ranker_study.py ../shared/data/cad/cad-val.npz --follow out/sim-follow \\
        [--train-sim out/sim-train] [--disagree]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from coid.data.npz import load
from coid.matchers.coid import CoidNoGnssMatcher
from coid.matchers.pose_cues import MLP_RANK_CUES, RANK_CUES, mlp_scores
from coid.train.pose_rank import cue_table, fit_mlp_ranker, fit_ranker

sys.path.insert(0, str(Path(__file__).parent))
from nognss_oof import FOLDS  # noqa: E402  (the folds of whole runs 069-083)

LINEAR = [MLP_RANK_CUES.index(c) for c in RANK_CUES]


def cached_table(pairs, path: Path, hypotheses: int = 8) -> dict:
    """{x [N, C] (``MLP_RANK_CUES``), right [N], group [N], run [P]} of the pairs with a true
    pose, their ``hypotheses`` best by support, cached at ``path``."""
    if path.is_file():
        return dict(np.load(path))
    pairs = [p for p in pairs if len(p.ground_truth()) >= 2]
    x, right, group = cue_table(CoidNoGnssMatcher(hypotheses=hypotheses), pairs, False,
                                MLP_RANK_CUES)
    t = {"x": x, "right": right, "group": group, "run": np.array([p.run for p in pairs])}
    np.savez(path, **t)
    return t


def subset(t: dict, keep_pairs: np.ndarray) -> dict:
    """The rows of the pairs ``keep_pairs`` [P] bool, groups renumbered from 0."""
    rows = keep_pairs[t["group"]]
    return {"x": t["x"][rows], "right": t["right"][rows],
            "group": np.unique(t["group"][rows], return_inverse=True)[1]}


def join(*parts: dict) -> dict:
    """The tables one after the other, their groups kept apart."""
    out, base = {"x": [], "right": [], "group": []}, 0
    for p in parts:
        out["x"].append(p["x"])
        out["right"].append(p["right"])
        out["group"].append(p["group"] + base)
        base += int(p["group"].max()) + 1
    return {k: np.concatenate(v) for k, v in out.items()}


def scorer_of(kind: str, train: dict, hidden: int, l2: float, alpha: float, cols: list):
    """A function cues [N, C], group [N] -> scores [N], fit on ``train``: "linear" (RANK_CUES),
    "mlp" (the columns ``cols`` of MLP_RANK_CUES), "blend" ((1 - alpha) * linear + alpha *
    mlp)."""
    x, y, g = train["x"], train["right"], train["group"]
    lin = fit_ranker(x[:, LINEAR], y, g) if kind in ("linear", "blend") else None
    mlp = (fit_mlp_ranker(x[:, cols], y, g, hidden, l2, l2_linear=l2) if kind != "linear"
           else None)

    def score(xs, gs):
        if kind == "linear":
            return xs[:, LINEAR] @ lin
        if kind == "mlp":
            return mlp_scores(mlp, xs[:, cols], gs)
        return (1 - alpha) * (xs[:, LINEAR] @ lin) + alpha * mlp_scores(mlp, xs[:, cols], gs)
    return score


def top1(t: dict, score) -> np.ndarray:
    """[P] index (row) of each group's top-scored hypothesis (ties: support's order)."""
    s = score(t["x"], t["group"])
    groups = np.unique(t["group"])
    return np.array([np.flatnonzero(t["group"] == g)[np.argmax(s[t["group"] == g])]
                     for g in groups])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--follow", help="the simulated follow set (judged, never trained on)")
    ap.add_argument("--train-sim", action="append", default=[],
                    help="simulated pairs added to every fit (seeds other than 15, 152)")
    ap.add_argument("--out", default="out/ranker-study")
    ap.add_argument("--variants", default="linear;mlp:8:3e-3",
                    help="';'-separated kind[:hidden:l2[:alpha]][~cue...] (~cue: the MLP "
                         "without that cue of MLP_RANK_CUES)")
    ap.add_argument("--disagree", action="store_true",
                    help="list the follow-set pairs where the first two variants disagree")
    ap.add_argument("--hypotheses", type=int, default=8,
                    help="the hypotheses ranked (fit and judged; the caches' names say it)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = load(args.data).select(",".join(FOLDS.values()))
    k = args.hypotheses
    tag = "" if k == 8 else f"-h{k}"  # 8: the caches from before the option

    def cached(pairs, name):
        return cached_table(pairs, out / f"cues-{name}{tag}.npz", k)

    cad = cached(data.pairs(), "cad")
    sims = [cached(load(s).pairs(), Path(s).name) for s in args.train_sim]
    follow = cached(load(args.follow).pairs(), Path(args.follow).name) if args.follow else None
    n_pairs = len(cad["run"])
    print(f"{'variant':28} " + "  ".join(f"{f:>5}" for f in FOLDS) + "   mean  follow")
    picks = []
    for spec in args.variants.split(";"):
        head, *dropped = spec.split("~")
        cols = [k for k, c in enumerate(MLP_RANK_CUES) if c not in dropped]
        kind, *rest = head.split(":")
        hidden = int(rest[0]) if rest else 8
        l2 = float(rest[1]) if len(rest) > 1 else 3e-3
        alpha = float(rest[2]) if len(rest) > 2 else 0.5
        per = []
        for runs in FOLDS.values():
            test = np.isin(cad["run"], runs.split(","))
            score = scorer_of(kind, join(subset(cad, ~test), *sims), hidden, l2, alpha, cols)
            judged = subset(cad, test)
            per.append(judged["right"][top1(judged, score)].mean())
        row = f"{spec:28} " + "  ".join(f"{v:.3f}" for v in per) + f"  {np.mean(per):.3f}"
        if follow is not None:
            score = scorer_of(kind, join(subset(cad, np.ones(n_pairs, bool)), *sims), hidden,
                              l2, alpha, cols)
            pick = top1(follow, score)
            picks.append(pick)
            row += f"  {follow['right'][pick].mean():.4f} ({follow['right'][pick].sum()})"
        print(row, flush=True)
    if args.disagree and len(picks) >= 2:
        names = ("group", *MLP_RANK_CUES)
        for g, (p, q) in enumerate(zip(*picks[:2])):
            if p != q:
                print(f"pair {g}: first variant row {p} right {follow['right'][p]}, second "
                      f"row {q} right {follow['right'][q]}")
                rows = np.flatnonzero(follow["group"] == g)
                print("  " + " ".join(f"{n:>8}" for n in names) + "  right")
                for r in rows:
                    mark = ("<1" if r == p else "") + ("<2" if r == q else "")
                    print(f"  {r:8d} " + " ".join(f"{v:8.2f}" for v in follow["x"][r])
                          + f"  {int(follow['right'][r])} {mark}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
