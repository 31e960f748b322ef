"""Fit coid's learned parts on training runs: ``coid fit-coid DATA --runs 069-083 --out FILE``.

1. The HOG metric: a linear map to 32 dimensions, trained with a symmetric InfoNCE loss on each
   pair's true correspondences (other objects of the same pair are the negatives).
2. For each variant (gnss, nognss): candidate features after the matcher's own pose stage, and an
   MLP trained with binary cross-entropy on ground truth; then a second round on the features
   after one round of the matcher's refinement (which uses the first round's MLP).
3. The decision threshold p_min, fit by pooled F1 on the same training runs; the no-GNSS pose
   re-rankings (``fit_rank``) on the training runs and any simulated ``rank`` sets.
4. The pose spreads' factors per axis: with ``spread`` (simulated pairs with clean poses), fit
   there against the clean poses (``spread.fit_spread_scales``), the matcher at its defaults;
   else on the training runs against the pose fit on their true pairs, never below 1.
Needs torch (the ``nn`` extra); the result is a small ``.npz`` read by numpy alone.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from coid.data.npz import PairSet
from coid.data.progress import progress
from coid.data.types import DataError
from coid.eval.protocol import fit_threshold, prepare_all
from coid.matchers.coid import CoidMatcher, CoidNoGnssMatcher, CoidNoGnssTrackMatcher
from coid.matchers.geometric import class_mask
from coid.matchers.pose_answer import pose_matrix
from coid.matchers.pose_cues import MLP_RANK_CUES, PRIOR_CUES, RANK_CUES
from coid.matchers.scorer import APPEARANCE, FEATURES, OPTIONAL, cosine, embed
from coid.train.pose_rank import (
    cue_table,
    fit_mlp_ranker,
    fit_ranker,
    fit_std_scales,
    track_table,
)
from coid.train.spread import fit_spread_scales, spread_parts

VARIANTS = {"gnss": CoidMatcher, "nognss": CoidNoGnssMatcher}
RANK_HYPOTHESES = 8  # the learned re-ranking's hypotheses (checkpoints/coid.md)
RANK_HIDDEN, RANK_L2 = 8, 3e-3  # its MLP, chosen out of fold (scripts/pose_cue_study.py)
# the MLP, p_min and the spread scales are fit on the support's first pose, the recipe measured
# out of fold (scripts/nognss_oof.py); coid-nognss then re-ranks with the ranker
FIT_HYPOTHESES = 1


def train_embedding(pairs, dim=32, epochs=4, seed=0, tau=0.1):
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    lin = torch.nn.Linear(pairs[0].a.features.shape[1], dim)
    opt = torch.optim.Adam(lin.parameters(), 1e-3, weight_decay=1e-3)
    data = [(torch.tensor(p.a.features.astype(np.float32)),
             torch.tensor(p.b.features.astype(np.float32)), p.ground_truth()) for p in pairs]
    data = [d for d in data if len(d[2])]
    f = torch.nn.functional
    for _ in range(epochs):
        for k in rng.permutation(len(data)):
            fa, fb, gt = data[k]
            s = f.normalize(lin(fa), dim=1) @ f.normalize(lin(fb), dim=1).T / tau
            i, j = torch.tensor(gt[:, 0]), torch.tensor(gt[:, 1])
            loss = f.cross_entropy(s[i], j) + f.cross_entropy(s.T[j], i)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return lin.weight.detach().numpy().T.copy(), lin.bias.detach().numpy().copy()


def collect(matcher: CoidMatcher, pairs, use_scorer: bool, show=True):
    """Candidate features [N, F] and labels [N] after the pose stage (and refinement)."""
    xs, ys = [], []
    for pair in progress(pairs, len(pairs), f"features {matcher.variant}", show):
        if len(pair.a) == 0 or len(pair.b) == 0:
            continue
        a, b = matcher.planes(pair)
        names = matcher.scorer.features
        s_app = hog = None  # a geometry-only fit reads no appearance
        if matcher.scorer.embedding is not None:
            w, bias = matcher.scorer.embedding
            # per side, as the shipped weights were fit (a stacked product rounds differently)
            s_app = embed(pair.a.features, w, bias) @ embed(pair.b.features, w, bias).T
        if "hog_cos" in names:
            hog = cosine(pair.a.features, pair.b.features)
        if use_scorer:
            p, extra = matcher.prepare(pair)
            pose = extra["relative_pose"]
            (r, t), n_in = pose_matrix(pose), pose["n_matches"]
        else:
            r, t, n_in = matcher.initial_pose(a, b, class_mask(pair), s_app, pair=pair)
        feats = matcher.features(pair, a, b, r, t, n_in, s_app, hog, names)
        xs.append(feats.reshape(-1, len(names)))
        ys.append(pair.gt_matrix().reshape(-1))
    return np.concatenate(xs), np.concatenate(ys)


def train_mlp(x, y, hidden=32, epochs=30, seed=0):
    """An MLP on [N, F] candidate features (only those the weights file names: a dropped
    feature is absent from its input, not zero-filled)."""
    import torch

    torch.manual_seed(seed)
    mu, sd = x.mean(0), x.std(0) + 1e-6
    xt = torch.tensor((x - mu) / sd, dtype=torch.float32)
    yt = torch.tensor(y, dtype=torch.float32)
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(),
                              torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
                              torch.nn.Linear(hidden, 1))
    opt = torch.optim.Adam(net.parameters(), 3e-3, weight_decay=1e-5)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for idx in torch.randperm(len(xt), generator=gen).split(2048):
            loss = torch.nn.functional.binary_cross_entropy_with_logits(net(xt[idx])[:, 0],
                                                                        yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    lins = [m for m in net if isinstance(m, torch.nn.Linear)]
    out = {"feat_mu": mu.astype(np.float32), "feat_sd": sd.astype(np.float32),
           "n_layers": np.int64(len(lins))}
    for k, m in enumerate(lins):
        out[f"w{k}"] = m.weight.detach().numpy().T.copy()
        out[f"b{k}"] = m.bias.detach().numpy().copy()
    return out


def init_mlp(n_features: int) -> dict:
    """Placeholder weights, so that a matcher can run its pose stage before any MLP exists."""
    return {"feat_mu": np.zeros(n_features, np.float32), "feat_sd": np.ones(n_features, np.float32),
            "n_layers": np.int64(1), "w0": np.zeros((n_features, 1), np.float32),
            "b0": np.zeros(1, np.float32)}


def write(path, weights: dict):
    """Write atomically: ``path`` is either absent (or the old file) or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    with open(tmp, "wb") as f:  # a handle: np.savez would append .npz to a bare name
        np.savez(f, **weights)
    os.replace(tmp, path)


def fit_track_rank(weights: dict, pairs, show: bool = True, rank_pairs=(),
                   names=PRIOR_CUES, options=None, drivers=()) -> dict:
    """Fit coid-nognss-track's linear track ranker (``names`` of ``PRIOR_CUES``: its ranker's
    score and the previous frame's pose as cues, option ``pose_prior`` "learned") into
    ``weights`` (``nognss_track_rank_cues``, ``_w``): the track at its defaults and
    ``options`` (e.g. ``hypotheses``), with these weights (their ranker, MLP and p_min fit
    already), over the training ``pairs`` (and the simulated ``rank_pairs``), each run in frame
    order, its priors its own earlier answers. ``drivers``, [(weights, pairs)], instead drive
    the track over those pairs with those weights (held-out priors: each run's track driven by
    weights that did not see it; ``pairs`` is then unused, ``rank_pairs`` still tracked with
    ``weights``). Not part of ``fit``: the option lost out of fold (the model card, issue
    15j/15k), so the shipped files hold no track ranker; ``scripts/track_rank_study.py`` adds
    one to a file. Returns {cue: weight}."""
    parts = list(drivers) if drivers else [(weights, [*pairs, *rank_pairs])]
    if drivers and len(rank_pairs):
        parts.append((weights, list(rank_pairs)))
    xs, ys, gs, offset = [], [], [], 0
    for w, ps in parts:
        matcher = CoidNoGnssTrackMatcher(checkpoint=dict(w), **(options or {}))
        x, right, group = track_table(matcher, ps, show)
        xs.append(x)
        ys.append(right)
        gs.append(group + offset)
        offset += len(ps)
    x, right, group = np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)
    cols = [PRIOR_CUES.index(c) for c in names]
    weights["nognss_track_rank_cues"] = np.array(names)
    weights["nognss_track_rank_w"] = fit_ranker(x[:, cols], right, group)
    return {c: round(float(v), 4) for c, v in zip(names, weights["nognss_track_rank_w"])}


def fit_rank(weights: dict, pairs, show: bool = True, rank_pairs=()) -> dict:
    """Fit coid-nognss's pose re-rankings into ``weights`` at ``RANK_HYPOTHESES``: the linear
    one on ``RANK_CUES`` (``nognss_rank_cues``, ``_w``) and the MLP one (``RANK_HIDDEN`` units,
    ``RANK_L2``) on ``MLP_RANK_CUES`` (``nognss_rank_mlp_cues``, ``_mu`` ...), from the
    hypotheses of ``pairs`` and of ``rank_pairs`` (simulated pairs besides the training runs,
    for encounters those lack). They read no scorer, so they can be refit on their own.
    Returns the linear weights {cue: weight}."""
    x, right, group = cue_table(CoidNoGnssMatcher(checkpoint=dict(weights),
                                                  hypotheses=RANK_HYPOTHESES),
                                [*pairs, *rank_pairs], show, MLP_RANK_CUES)
    for k in [k for k in weights if k.startswith("nognss_rank_")]:
        del weights[k]
    lin = [MLP_RANK_CUES.index(c) for c in RANK_CUES]
    weights["nognss_rank_cues"] = np.array(RANK_CUES)
    weights["nognss_rank_w"] = fit_ranker(x[:, lin], right, group)
    weights["nognss_rank_mlp_cues"] = np.array(MLP_RANK_CUES)
    model = fit_mlp_ranker(x, right, group, RANK_HIDDEN, RANK_L2, l2_linear=RANK_L2)
    weights.update({f"nognss_rank_mlp_{k}": v for k, v in model.items()})
    return dict(zip(RANK_CUES, weights["nognss_rank_w"].round(4).tolist()))


def check_fit_inputs(data: PairSet, drop: tuple, spread: PairSet | None = None) -> None:
    """Refuse, in one line, what the fit cannot use, before any work."""
    if spread is not None and not spread.has("clean_pose"):
        raise DataError(f"--spread-data {spread.source}: has no clean poses ('clean_pose'); "
                        "the spreads are calibrated against them (coid simulate writes them)")
    unknown = sorted(set(drop) - set(FEATURES))
    if unknown:
        raise DataError(f"--drop-feature {', '.join(unknown)}: no such candidate feature; "
                        f"known: {', '.join(FEATURES)}")
    runs = data.runs()
    if len(runs) < 2:
        raise DataError(f"fit-coid cross-fits over two folds of whole runs: it needs at least "
                        f"2 runs, {data.source} selects {len(runs)} ({', '.join(runs)})")
    if not any(len(p.ground_truth()) for p in data.pairs()):
        raise DataError(f"{data.source}: the training runs hold no true correspondence")


def fit(data: PairSet, out: str, seed: int = 0, show: bool = True, drop: tuple = (),
        add: tuple = (), spread: PairSet | None = None, rank: tuple = ()) -> dict:
    """Fit and write the weights to ``out``; the file appears only when complete (with its
    ``meta`` record, the completeness marker the loader checks). ``add``: optional features
    (``scorer.OPTIONAL``) the MLPs read besides the others; ``spread``: the pairs the pose
    spreads are calibrated on (above); ``rank``: simulated sets (PairSets) the pose re-rankings
    also learn from (``fit_rank``)."""
    import torch

    check_fit_inputs(data, tuple(drop), spread)
    torch.set_num_threads(1)  # the models are tiny: threads only add synchronisation
    t0 = time.time()
    pairs = list(data.pairs())
    # Cross-fitting: the MLP learns from appearance similarities made by an embedding that never
    # saw those runs (an actor recurs over a run's frames, so in-run similarities are too good).
    runs = data.runs()
    folds = [set(runs[0::2]), set(runs[1::2])]
    fold_pairs = [[p for p in pairs if p.run in f] for f in folds]
    names = [f for f in FEATURES if f not in drop] + [f for f in OPTIONAL if f in add]
    if any(f in APPEARANCE for f in names) and not data.has("x"):
        raise DataError(f"{data.source} has no appearance features ('x'): fit without them, "
                        "--drop-feature s_app --drop-feature hog_cos")
    weights, fold_emb = {}, [{}, {}]
    if "s_app" in names:  # the learned HOG metric, only where a feature reads it
        for k in range(2):
            w, b = train_embedding(fold_pairs[1 - k], seed=seed)
            fold_emb[k] = {"emb_w": w.astype(np.float32), "emb_b": b.astype(np.float32)}
        emb_w, emb_b = train_embedding(pairs, seed=seed)
        weights = {"emb_w": emb_w.astype(np.float32), "emb_b": emb_b.astype(np.float32)}
    for v in VARIANTS:
        weights.update({f"{v}_{k}": val for k, val in init_mlp(len(names)).items()})
        weights[f"{v}_features"] = np.array(names)
    report = {"runs": runs, "n_pairs": len(pairs), "seed": seed}
    if spread is not None:
        report["spread_data"] = f"{spread.source} ({len(spread)} pairs)"
    if drop:
        report["dropped_features"] = list(drop)
    rank_pairs = [p for d in rank for p in d.pairs()]
    if rank:
        report["rank_data"] = f"{', '.join(str(d.source) for d in rank)} ({len(rank_pairs)} pairs)"
    report["nognss_rank_w"] = fit_rank(weights, pairs, show, rank_pairs)
    for v, cls in VARIANTS.items():
        for rnd, use_scorer in enumerate((False, True)):
            xs, ys = [], []
            for k in range(2):
                scratch = {**weights, **fold_emb[k]}  # in memory: out stays unwritten
                # round 2 sees the poses after one refinement round: more varied residuals than
                # inference (refine 0) gives (why: the model card, checkpoints/coid.md)
                x, y = collect(cls(checkpoint=scratch, refine=1, hypotheses=FIT_HYPOTHESES),
                               fold_pairs[k], use_scorer, show)
                xs.append(x)
                ys.append(y)
            x, y = np.concatenate(xs), np.concatenate(ys)
            weights.update({f"{v}_{k}": val
                            for k, val in train_mlp(x, y, seed=seed).items()})
            report[f"{v}_round{rnd}_samples"] = int(len(y))
        matcher = cls(checkpoint=dict(weights), hypotheses=FIT_HYPOTHESES)
        seen, prepared, _ = prepare_all(matcher, data, f"calibrate {matcher.name}", show)
        fitted = fit_threshold(matcher, seen, prepared)
        weights[f"{v}_p_min"] = np.float64(fitted["threshold"])
        report[f"{v}_p_min"] = fitted["threshold"]
        report[f"{v}_train_f1"] = fitted["f1"]
        if spread is None:
            t_scale, yaw_scale = fit_std_scales(matcher, seen, prepared)
        else:  # the matcher as it ships (coid-nognss re-ranks), its p_min the one just fit
            shipped = cls(checkpoint=dict(weights))
            parts = spread_parts(shipped, list(spread.pairs()), "clean", show)
            factors = fit_spread_scales(parts)
            t_scale, yaw_scale = factors["scale"][:2], float(factors["scale"][2])
            for k in ("ranked_scale", "rank_scale"):
                weights[f"{v}_{k.replace('scale', 'std_scale')}"] = factors[k]
                report[f"{v}_{k.replace('scale', 'std_scale')}"] = factors[k].round(3).tolist()
            report[f"{v}_spread_pairs"] = int(len(parts["err"]))
        weights[f"{v}_t_std_scale"] = np.asarray(t_scale, np.float64)
        weights[f"{v}_yaw_std_scale"] = np.float64(yaw_scale)
        report[f"{v}_std_scale"] = [*np.round(t_scale, 3).tolist(), round(yaw_scale, 3)]
    report["seconds"] = round(time.time() - t0, 1)
    weights["meta"] = np.array(json.dumps(report))
    write(out, weights)
    return report
