"""Out-of-fold figures of coid's pose stage on CAD's training runs 069-083 (never 084-087).

Three fixed folds of whole runs, balanced by pairs (076 holds 3 pairs; there is no 074):
  A = 071,075,076,080,083 (708 pairs)   B = 077,078,081,082 (695)   C = 069,070,072,073,079 (702)
For each fold: ``coid fit-coid``'s recipe (the learned scorer, the pose re-ranking, p_min, the
spread scales) fit on the other two folds, then on the fold itself, each method with that fit:
F1 (stored p_min; geometric-nognss's θ fit on the other folds) over all pairs and over those of
one vehicle behind the other (encounter "same arm"), pose success at (2 m, 2°), the
share of pairs whose |error| lies within t_std per axis and within yaw_std_deg, and how often
the answer said ``ambiguous``. Mean over folds is the selection figure. Resumable: each fit and
each evaluation is one file under OUT. Usage (fits and all rows in about 5 minutes on two cores;
the shipped recipe's rankers also learn from the simulated sets ``fit-coid --rank-data`` names,
checkpoints/coid.md):

    python scripts/nognss_oof.py ../shared/data/cad/cad-val.npz [--out out/nognss-oof] [--fold A] \
        [--rank-data out/sim-rank-16 --rank-data out/sim-rank-17]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

from coid.data.npz import load
from coid.eval.protocol import evaluate
from coid.matchers.registry import get_matcher
from coid.train.pose_rank import angle_diff, yaw_deg

FOLDS = {"A": "071,075,076,080,083", "B": "077,078,081,082", "C": "069,070,072,073,079"}
# (label, method, options)
RUNS = [  # in the order they are run (the cheapest, most telling first)
    ("coid-nognss (defaults)", "coid-nognss", {}),
    ("coid-nognss linear ranker (round four's default)", "coid-nognss", {"ranker": "linear"}),
    ("coid-nognss learned re-ranking (hypotheses=8)", "coid-nognss",
     {"hypotheses": 8, "ranker": "linear"}),
    ("coid-nognss support only (hypotheses=1)", "coid-nognss", {"hypotheses": 1}),
    ("coid-nognss learned, no ambiguity rule", "coid-nognss",
     {"ambiguity": 0.0, "ranker": "linear"}),
    ("coid-nognss prune_ambiguous", "coid-nognss", {"prune_ambiguous": True, "ranker": "linear"}),
    ("coid-nognss pose=truth (bound)", "coid-nognss", {"pose": "truth"}),
    ("coid (defaults)", "coid", {}),
    ("coid pose=truth (bound)", "coid", {"pose": "truth"}),
    ("coid-nognss-track (defaults)", "coid-nognss-track", {}),
    ("coid-nognss-track MLP ranker (round four's default)", "coid-nognss-track",
     {"ranker": "mlp"}),
    ("coid-nognss-track hypotheses=1", "coid-nognss-track",
     {"hypotheses": 1, "pose_prior_weight": 2.0}),
    ("coid-nognss-track linear ranker every frame", "coid-nognss-track",
     {"ranker": "linear", "track_rerank": True, "pose_prior_weight": 2.0}),
    ("geometric-nognss", "geometric-nognss", {}),
    ("coid-nognss MLP ranker (ranker=mlp)", "coid-nognss", {"ranker": "mlp"}),
    ("coid-nognss MLP ranker without the road-grid prior", "coid-nognss",
     {"ranker": "mlp", "grid_prior": False}),
    ("coid-nognss-track round three (linear ranker, re-ranked where a track starts)",
     "coid-nognss-track", {"ranker": "linear", "track_rerank": False, "pose_prior_weight": 2.0}),
    ("coid-nognss-track MLP ranker where a track starts", "coid-nognss-track",
     {"ranker": "mlp", "track_rerank": False, "pose_prior_weight": 2.0}),
    ("coid-nognss visibility (hypotheses=8, rerank=visibility)", "coid-nognss",
     {"rerank": "visibility"}),
] + [  # the track's prior weight under the MLP ranker (the fourth stop chose 4; it was 2)
    (f"coid-nognss-track pose_prior_weight={w}", "coid-nognss-track",
     {"ranker": "mlp", "pose_prior_weight": w}) for w in (1.0, 2.0, 8.0, 16.0, 32.0)] + [
    # issue 15h: the linear and MLP rankers blended
    (f"coid-nognss blend ranker_mlp_share={s}", "coid-nognss",
     {"ranker": "blend", "ranker_mlp_share": s}) for s in (0.7, 0.8, 0.85, 0.9, 0.95)] + [
    (f"coid-nognss-track blend ranker_mlp_share={s}", "coid-nognss-track",
     {"ranker": "blend", "ranker_mlp_share": s}) for s in (0.9, 0.95)] + [
    (f"coid-nognss-track (blend) pose_prior_weight={w}", "coid-nognss-track",
     {"pose_prior_weight": w}) for w in (2.0, 3.0, 6.0, 8.0)] + [
    # issue 15j: the prior as the learned track ranker's cues (the folds' fits need one:
    # scripts/track_rank_study.py adds it; fit-coid writes none)
    ("coid-nognss-track pose_prior=learned", "coid-nognss-track", {"pose_prior": "learned"})] + [
    # issue 15j: more hypotheses (the folds' rankers refit at that many: refit_ranker.py)
    (f"{m} hypotheses={k}", m, {"hypotheses": k}) for k in (12, 16)
    for m in ("coid-nognss", "coid-nognss-track")] + [
    # issue 15k: the learned prior at 16 hypotheses (fits whose rankers and track ranker were
    # fit at 16: refit_ranker.py, then track_rank_study.py --hypotheses 16)
    ("coid-nognss-track pose_prior=learned hypotheses=16", "coid-nognss-track",
     {"pose_prior": "learned", "hypotheses": 16})]


def pose_figures(pairs, prepared) -> dict:
    ok, within_t, within_yaw, ambiguous, n = 0, np.zeros(2), 0, 0, 0
    for pair, (_, extra) in zip(pairs, prepared):
        pose = extra.get("relative_pose")
        gt = pair.ground_truth()
        if pose is None or len(gt) < 2:
            continue
        world = pose["frame"].startswith("world")
        a = pair.a.world_xy if world else pair.a.bev
        b = pair.b.world_xy if world else pair.b.bev
        y = np.radians(pose["yaw_deg"])
        r = np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]])
        if world:  # the correction's truth: translation only, the estimate's rotation kept
            r0 = r
            t0 = (b[gt[:, 1]] - a[gt[:, 0]] @ r.T).mean(0)
        else:
            from coid.matchers.registration import kabsch_2d
            r0, t0 = kabsch_2d(a[gt[:, 0]].astype(np.float64), b[gt[:, 1]].astype(np.float64))
        e_t = np.abs(np.asarray(pose["t"]) - t0)
        e_y = abs(angle_diff(pose["yaw_deg"], yaw_deg(r0)))
        n += 1
        ok += bool(np.linalg.norm(e_t) < 2.0 and e_y < 2.0)
        ambiguous += bool(pose.get("ambiguous", False))
        if "t_std" in pose:
            within_t += e_t <= np.asarray(pose["t_std"])
            within_yaw += e_y <= pose["yaw_std_deg"]
    return {"pose_success_2m2deg": ok / max(n, 1), "t_std_cover_x": within_t[0] / max(n, 1),
            "t_std_cover_z": within_t[1] / max(n, 1), "yaw_std_cover": within_yaw / max(n, 1),
            "ambiguous": ambiguous / max(n, 1), "n_pose_pairs": n}


def _same_arm(rows) -> str:
    """Same-arm F1 per fold (where a fold has such pairs), for the rows that recorded it."""
    got = [r.get("same_arm_f1") for r in rows]
    if all(v is None for v in got):
        return ""
    return "  " + " / ".join("-" if v is None else f"{v:.3f}" for v in got)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--out", default="out/nognss-oof")
    ap.add_argument("--only", help="labels containing this text only")
    ap.add_argument("--fold", choices=sorted(FOLDS), action="append",
                    help="these folds only (one process per fold runs them side by side)")
    ap.add_argument("--rank-data", action="append", default=[],
                    help="simulated sets the folds' rankers also learn from (fit-coid's "
                         "--rank-data)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = load(args.data)
    log = open(out / "log.txt", "a")

    def say(*a):
        print(*a, flush=True)
        print(*a, file=log, flush=True)

    for f, runs in FOLDS.items():
        if args.fold and f not in args.fold:
            continue
        train = ",".join(v for g, v in FOLDS.items() if g != f)
        weights = out / f"fit-not-{f}.npz"
        if not weights.is_file():
            from coid.train.coid_fit import fit
            t0 = time.time()
            report = fit(data.select(train), str(weights), show=False,
                         rank=tuple(load(d) for d in args.rank_data))
            say(f"fold {f}: fit on {train} in {time.time() - t0:.0f} s: {json.dumps(report)}")
        test, calib = data.select(runs), data.select(train)
        for label, method, options in RUNS:
            if args.only and args.only not in label:
                continue
            res = out / f"eval-{f}-{re.sub('[^a-z0-9]+', '-', label.lower()).strip('-')}.json"
            if res.is_file():
                continue
            t0 = time.time()
            kw = {} if method.startswith("geometric") else {"checkpoint": str(weights)}
            m = get_matcher(method, **kw).with_options(**options)
            ev = evaluate(m, test, calib if method.startswith("geometric") else None,
                          n_boot=0, show=False, keep=True)
            same = ev.summary["by_encounter"].get("same arm", {})
            row = {"fold": f, "label": label, "f1": ev.summary["f1"],
                   "same_arm_f1": same.get("f1"), "same_arm_truth": same.get("n_truth", 0),
                   "threshold": ev.summary["threshold"], **pose_figures(ev.pairs, ev.prepared),
                   "seconds": round(time.time() - t0, 1)}
            res.write_text(json.dumps(row))
            say(json.dumps(row))
    rows = [json.loads(p.read_text()) for p in sorted(out.glob("eval-*.json"))]
    say(f"\n{'method':58} " + "  ".join(f"{f:>5}" for f in FOLDS)
        + "   mean  pose2m2° cover x/z/yaw  ambig  same-arm F1")
    for label, _, _ in RUNS:
        got = {r["fold"]: r for r in rows if r["label"] == label}
        if len(got) < len(FOLDS):
            continue
        f1 = [got[f]["f1"] for f in FOLDS]
        mean = {c: np.mean([got[f][c] for f in FOLDS]) for c in
                ("pose_success_2m2deg", "t_std_cover_x", "t_std_cover_z", "yaw_std_cover",
                 "ambiguous")}
        say(f"{label:58} " + "  ".join(f"{v:.3f}" for v in f1) + f"  {np.mean(f1):.3f}"
            f"  {mean['pose_success_2m2deg']:.3f}   {mean['t_std_cover_x']:.2f}/"
            f"{mean['t_std_cover_z']:.2f}/{mean['yaw_std_cover']:.2f}  {mean['ambiguous']:.3f}"
            + _same_arm([got[f] for f in FOLDS]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
