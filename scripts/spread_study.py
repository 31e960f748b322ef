"""How well coid's pose spreads are calibrated, held out, on simulated runs (against the sensors'
clean poses) and, with ``--cad``, on CAD's training runs out of fold (against the pose fit on the
true pairs, the only truth CAD has). Never reads runs 084-087.

    coid simulate --pairs 1200 --pairs-per-run 50 --seed 151 --out out/sim-spread
    python scripts/spread_study.py out/sim-spread [--cad ../shared/data/cad/cad-val.npz]
        [--by-encounter out/sim-judge]

Simulated: the runs in three folds (every third run); per fold the factors are fit on the other
two (``coid.train.spread``) and judged on it, each pair held out once. Recipes: the residual
spread alone (s_rank 0), the ranked hypotheses' disagreement added at s_rank 1 (a mixture's
variance) or at the s_rank chosen per axis by interval score (what ``fit-coid`` does), and the
shipped factors for reference. Each row: cover x / z / yaw over all pairs, over the ambiguous
ones, over those whose pose is wrong (off the true-pair fit by > 2 m or 2 deg), and the mean
interval score (lower is better). coid-nognss-track uses coid-nognss's factors, as it ships.

CAD: ``fit-coid``'s recipe (``--spread-data`` the simulated set) on two folds of
``nognss_oof.FOLDS``, each method judged on the third (resumable; weights under OUT).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from coid.data.npz import load  # noqa: E402
from coid.matchers.registry import get_matcher  # noqa: E402
from coid.train.spread import fit_spread_scales, spread_of, spread_parts  # noqa: E402

METHODS = ("coid", "coid-nognss", "coid-nognss-track")
RECIPES = {"residual alone": "none", "+ disagreement, s_rank 1 (mixture)": "mixture",
           "+ disagreement, (s, s_rank) by interval score": "joint",
           "+ disagreement, ambiguous covered as often (shipped)": "ambiguous"}


def take(parts: dict, rows) -> dict:
    return {k: v[rows] for k, v in parts.items()}


def held_out(fit_on: dict, judge: dict, rule: str, folds: int = 3) -> dict:
    """Every pair of ``judge`` scored with factors fit on ``fit_on``'s other folds' runs."""
    runs = sorted(set(judge["run"].tolist()))
    fold_of = {r: k % folds for k, r in enumerate(runs)}
    spread = np.zeros_like(judge["err"])
    chosen = []
    for f in range(folds):
        train = np.array([fold_of.get(r, -1) != f for r in fit_on["run"]])
        test = np.array([fold_of[r] == f for r in judge["run"]])
        factors = fit_spread_scales(take(fit_on, train), rule=rule)
        chosen.append({k: v.round(2).tolist() for k, v in factors.items()})
        spread[test] = spread_of(take(judge, test), factors)
    return row(judge, spread, chosen)


def row(parts: dict, spread: np.ndarray, chosen=None) -> dict:
    hit = parts["err"] <= spread
    score = (2 * spread + (2 / 0.32) * np.maximum(parts["err"] - spread, 0.0)).mean(0)
    out = {"n": len(hit), "cover": hit.mean(0).round(3).tolist(),
           "interval_score": score.round(2).tolist()}
    for name in ("ambiguous", "wrong"):
        mask = parts[name].astype(bool)
        out[f"n_{name}"] = int(mask.sum())
        if mask.any():
            out[f"cover_{name}"] = hit[mask].mean(0).round(3).tolist()
    if chosen is not None:
        out["factors_per_fold"] = chosen
    return out


def factors_of(scorer) -> dict:
    """The factors a scorer's weights carry, as ``fit_spread_scales`` gives them."""
    return {"scale": np.array([*scorer.t_std_scale, scorer.yaw_std_scale]),
            "ranked_scale": scorer.ranked_std_scale, "rank_scale": scorer.rank_std_scale}


def fmt(r: dict) -> str:
    def c(k):
        return "/".join(f"{v:.2f}" for v in r[k]) if k in r else "-"
    return (f"{c('cover'):16} {c('cover_ambiguous'):16} {c('cover_wrong'):16} "
            f"{'/'.join(f'{v:.2f}' for v in r['interval_score']):18} "
            f"(n {r['n']}, ambiguous {r['n_ambiguous']}, wrong {r['n_wrong']})")


def sim_study(path: str, out: Path, say) -> None:
    data = load(path)
    pairs = list(data.pairs())
    parts = {}
    for m in METHODS:
        f = out / f"parts-{m}.npz"
        if not f.is_file():
            np.savez(f, **spread_parts(get_matcher(m), pairs, "clean", show=False))
        parts[m] = dict(np.load(f))
    say(f"\nsimulated {path}: held out by folds of whole runs, against the clean poses")
    say(f"{'method / recipe':60} {'cover x/z/yaw':16} {'ambiguous':16} {'wrong pose':16} "
        f"{'interval score':18}")
    for m in METHODS:
        fit_on = parts["coid-nognss" if m == "coid-nognss-track" else m]
        shipped = spread_of(parts[m], factors_of(get_matcher(m).scorer))
        say(f"{m + ', shipped factors':60} {fmt(row(parts[m], shipped))}")
        say(f"{m + ', uncalibrated (1)':60} {fmt(row(parts[m], parts[m]['sd']))}")
        for label, rule in RECIPES.items():
            r = held_out(fit_on, parts[m], rule)
            say(f"{m + ', ' + label:60} {fmt(r)}")
            say(f"{'':60} factors per fold: {json.dumps(r['factors_per_fold'])}")


def cad_study(cad: str, sim: str, out: Path, say) -> None:
    from nognss_oof import FOLDS

    from coid.train.coid_fit import fit

    data, spread = load(cad), load(sim)
    rows = {m: [] for m in METHODS}
    for f, runs in FOLDS.items():
        train = ",".join(v for g, v in FOLDS.items() if g != f)
        weights = out / f"fit-not-{f}.npz"
        if not weights.is_file():
            t0 = time.time()
            report = fit(data.select(train), str(weights), show=False, spread=spread)
            say(f"fold {f}: fit on {train} in {time.time() - t0:.0f} s: {json.dumps(report)}")
        test = list(data.select(runs).pairs())
        for m in METHODS:
            f_parts = out / f"cad-{f}-{m}.npz"
            if not f_parts.is_file():
                np.savez(f_parts, **spread_parts(get_matcher(m, checkpoint=str(weights)), test,
                                                 "fit", show=False))
            p = dict(np.load(f_parts))
            factors = factors_of(get_matcher(m, checkpoint=str(weights)).scorer)
            rows[m].append((p, spread_of(p, factors)))
    say(f"\nCAD {cad}, runs 069-083 out of fold (folds {', '.join(FOLDS)}), against the pose "
        "fit on the true pairs")
    for m in METHODS:
        p = {k: np.concatenate([r[0][k] for r in rows[m]]) for k in rows[m][0][0]}
        say(f"{m:48} {fmt(row(p, np.concatenate([r[1] for r in rows[m]])))}")


def by_encounter(path: str, say) -> None:
    """The shipped spreads' cover per encounter on a set, against its clean poses."""
    from coid.eval.protocol import evaluate

    data = load(path)
    say(f"\n{path}: cover x / z (y) / yaw per encounter, shipped weights, clean poses")
    for m in METHODS:
        ev = evaluate(get_matcher(m), data, None, n_boot=0, show=False, pose_truth="clean")
        hits: dict[str, list] = {}
        for o in ev.outcomes:
            e = o.pose_error
            if e is not None and e.spread is not None:
                hits.setdefault(o.encounter, []).append(e.axis_err <= e.spread)
        say(f"{m:20} " + "   ".join(f"{k} ({len(v)}): " + "/".join(
            f"{c:.2f}" for c in np.mean(v, 0)) for k, v in sorted(hits.items())))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sim", help="simulated pairs with clean poses (coid simulate)")
    ap.add_argument("--cad", help="CAD's file: also the out-of-fold cover on runs 069-083")
    ap.add_argument("--out", default="out/spread-study")
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--by-encounter", metavar="DIR", help="also: the shipped spreads' cover per "
                    "encounter on this simulated set (a fresh one)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = open(out / "log.txt", "a")

    def say(*a):
        print(*a, flush=True)
        print(*a, file=log, flush=True)

    if not args.skip_sim:
        sim_study(args.sim, out, say)
    if args.cad:
        cad_study(args.cad, args.sim, out, say)
    if args.by_encounter:
        by_encounter(args.by_encounter, say)


if __name__ == "__main__":
    main()
