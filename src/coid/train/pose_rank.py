"""Fit coid-nognss's pose re-ranking and the calibration of every variant's pose uncertainty.

- ``fit_ranker``: a conditional logit over each pair's pose hypotheses: score = w . cues
  (``coid.matchers.pose_cues.RANK_CUES``), softmax within the pair, trained to put the mass on the
  hypotheses within 2 m and 2 degrees of the pose fit on the true correspondences (pairs with
  none are left out: no ranking can help them).
- ``fit_std_scales``: the factors by which the pose's residual-based spread must grow so that
  |error| <= std for about 68 % of the training pairs, per axis (and for yaw).
"""

from __future__ import annotations

import numpy as np

from coid.data.progress import progress
from coid.data.types import yaw_of
from coid.matchers.geometric import class_mask
from coid.matchers.pose_cues import (
    PRIOR_CUES,
    RANK_CUES,
    hypothesis_cues,
    prior_cues,
    relative_cues,
)
from coid.matchers.registration import kabsch_2d

GOOD_M, GOOD_DEG = 2.0, 2.0  # a hypothesis this close to the true pose counts as right


def yaw_deg(r) -> float:
    return float(np.degrees(yaw_of(r)))


def angle_diff(a: float, b: float) -> float:
    return float((a - b + 180.0) % 360.0 - 180.0)


def right_poses(poses, r0, t0) -> list[bool]:
    """For each hypothesis (R, t, _) of ``poses``: within ``GOOD_M`` and ``GOOD_DEG`` of the
    true pose (R0, t0)."""
    return [abs(angle_diff(yaw_deg(r), yaw_deg(r0))) < GOOD_DEG
            and np.linalg.norm(t - t0) < GOOD_M for r, t, _ in poses]


def cue_table(matcher, pairs, show=True, names=RANK_CUES):
    """(cues [N, C] (``names``), right [N] bool, group [N]) over the hypotheses of every pair
    with a true pose (two true correspondences)."""
    xs, ys, gs = [], [], []
    k = int(matcher.options["hypotheses"])
    for g, pair in enumerate(progress(pairs, len(pairs), "pose cues", show)):
        gt = pair.ground_truth()
        if len(gt) < 2:
            continue
        a, b = matcher.planes(pair)
        r0, t0 = kabsch_2d(a[gt[:, 0]], b[gt[:, 1]])
        allowed = class_mask(pair)
        poses = matcher.pose_hypotheses(a, b, allowed, None, None, k, rerank=False)
        cues = hypothesis_cues(pair, a, b, allowed, poses, matcher.options, names)
        xs.append(np.stack([cues[c] for c in names], 1))
        ys.append(right_poses(poses, r0, t0))
        gs.append(np.full(len(poses), g))
    return np.concatenate(xs), np.concatenate(ys).astype(bool), np.concatenate(gs)


def track_table(matcher, pairs, show=True):
    """(cues [N, len(PRIOR_CUES)], right [N] bool, group [N]) over the hypotheses of the pairs
    that the track (``matcher``, a ``coid-nognss-track``) meets with a prior, several
    hypotheses and a true pose. ``pairs`` in frame order within each run: the track advances
    over every pair by its own answers (causal: the priors are its own earlier estimates,
    never the ground truth), and its ranker's score is a cue (``rank_score``)."""
    xs, ys, gs = [], [], []
    k = int(matcher.options["hypotheses"])
    for g, pair in enumerate(progress(pairs, len(pairs), "track cues", show)):
        prior, gt = matcher.prior(pair), pair.ground_truth()
        if prior is not None and len(gt) >= 2 and len(pair.a) and len(pair.b):
            a, b = matcher.planes(pair)
            allowed = class_mask(pair)
            poses = matcher.pose_hypotheses(a, b, allowed, None, prior, k, rerank=False)
            rank = matcher.ranker_of(matcher.scorer_for(pair))
            if len(poses) > 1 and rank is not None:
                rs, ts = np.stack([q[0] for q in poses]), np.stack([q[1] for q in poses])
                cues = prior_cues(a, rs, ts, prior, matcher.options["pose_prior_sigma"],
                                  matcher.confidence(pair))
                cues["rank_score"] = rank.scores(
                    hypothesis_cues(pair, a, b, allowed, poses, matcher.options, rank.names))
                r0, t0 = kabsch_2d(a[gt[:, 0]], b[gt[:, 1]])
                xs.append(np.stack([cues[c] for c in PRIOR_CUES], 1))
                ys.append(right_poses(poses, r0, t0))
                gs.append(np.full(len(poses), g))
        matcher.prepare(pair)  # the track's own answer: the next frame's prior
    if not xs:
        return np.zeros((0, len(PRIOR_CUES))), np.zeros(0, bool), np.zeros(0, int)
    return np.concatenate(xs), np.concatenate(ys).astype(bool), np.concatenate(gs)


def fit_ranker(x, right, group, l2: float = 1e-3) -> np.ndarray:
    """[C] weights on the raw cues (a softmax within each group)."""
    from scipy.optimize import minimize

    x, right, inv, n_groups = _groups_with_a_right(x, right, group)
    mu, sd = x.mean(0), x.std(0) + 1e-9
    xs = (x - mu) / sd

    def loss(w):
        value, ds = _softmax_groups(xs @ w, inv, right, n_groups)
        return value + l2 * w @ w, xs.T @ ds + 2 * l2 * w

    w = minimize(loss, np.zeros(x.shape[1]), jac=True, method="L-BFGS-B").x
    return w / sd


def _groups_with_a_right(x, right, group):
    """(x, right, group index [N] from 0, number of groups) over the groups (pairs) that hold
    at least one right row: a pair with none teaches the ranker nothing."""
    _, inv = np.unique(group, return_inverse=True)
    has = np.zeros(inv.max() + 1, bool)
    np.logical_or.at(has, inv, right)
    keep = has[inv]
    inv = np.unique(inv[keep], return_inverse=True)[1]
    return x[keep], right[keep], inv, inv.max() + 1


def pose_errors(matcher, pairs, prepared):
    """[P, 2] |translation error| per axis, [P] |yaw error| (deg), and the matching [P, 2] t_std
    and [P] yaw_std_deg, over the pairs (with the matcher's prepared outputs) that have a true
    pose and a spread."""
    et, ey, st, sy = [], [], [], []
    need = 1 if matcher.variant == "gnss" else 2
    for pair, (_, extra) in zip(pairs, prepared):
        pose = extra.get("relative_pose", {})
        if len(pair.ground_truth()) < need or "t_std" not in pose:
            continue
        y = np.radians(pose["yaw_deg"])
        r = np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]])
        a, b = matcher.planes(pair)
        r0, t0, _ = matcher.true_pose(pair, a, b, r, np.asarray(pose["t"]), 0)
        et.append(np.abs(np.asarray(pose["t"]) - t0))
        ey.append(abs(angle_diff(pose["yaw_deg"], yaw_deg(r0))))
        st.append(pose["t_std"])
        sy.append(pose["yaw_std_deg"])
    return np.array(et), np.array(ey), np.array(st), np.array(sy)


def fit_std_scales(matcher, pairs, prepared, coverage: float = 0.68):
    """(t_std scale [2], yaw_std scale): the coverage quantile of |error| / std (the matcher's
    own scales are taken as 1: give it unscaled weights), never below 1: where the pose is
    refit on exactly the true pairs its error against the pose fit on them is 0, and in most
    of CAD's pairs it is, so the quantile alone would shrink the spread to nothing."""
    et, ey, st, sy = pose_errors(matcher, pairs, prepared)
    if not len(et):
        return np.ones(2), 1.0
    t_scale = np.maximum(np.quantile(et / np.maximum(st, 1e-9), coverage, axis=0), 1.0)
    yaw_scale = max(float(np.quantile(ey / np.maximum(sy, 1e-9), coverage)), 1.0)
    if matcher.variant == "gnss":  # its yaw is not estimated (GNSS's own, 0.2 deg)
        yaw_scale = 1.0
    return t_scale, yaw_scale


def _softmax_groups(s, inv, right, n_groups):
    """(loss, d loss / d s) of the within-group softmax putting its mass on the right rows."""
    top = np.full(n_groups, -np.inf)
    np.maximum.at(top, inv, s)
    e = np.exp(s - top[inv])
    z, hit = np.zeros(n_groups), np.zeros(n_groups)
    np.add.at(z, inv, e)
    np.add.at(hit, inv, e * right)
    return (-(np.log(hit) - np.log(z)).mean(),
            (e / z[inv] - e * right / hit[inv]) / n_groups)


L2_LINEAR = 1e-3  # fit_ranker's


def fit_mlp_ranker(x, right, group, hidden: int = 8, l2: float = 1e-2, seed: int = 0,
                   l2_linear: float = L2_LINEAR) -> dict:
    """A one-hidden-layer ranker, score = w . z + v . tanh(W z + c), z the standardised
    ``relative_cues``, fit by the same within-pair softmax as ``fit_ranker`` (L-BFGS from a
    seeded start: the same data gives the same weights); ``l2`` on the hidden layer's weights,
    ``l2_linear`` on the linear part. Returns {mu, sd, w, W, c, v}."""
    from scipy.optimize import minimize

    x, right, inv, n_groups = _groups_with_a_right(relative_cues(x, group), right, group)
    d = x.shape[1]
    mu, sd = x.mean(0), x.std(0) + 1e-9
    z = (x - mu) / sd
    shapes = [(d,), (hidden, d), (hidden,), (hidden,)]
    sizes = [int(np.prod(s)) for s in shapes]

    def unpack(theta):
        return [p.reshape(s) for p, s in zip(np.split(theta, np.cumsum(sizes)[:-1]), shapes)]

    def loss(theta):
        w, wh, c, v = unpack(theta)
        h = np.tanh(z @ wh.T + c)
        value, ds = _softmax_groups(z @ w + h @ v, inv, right, n_groups)
        dh = ds[:, None] * v[None] * (1 - h ** 2)
        grads = [z.T @ ds + 2 * l2_linear * w, dh.T @ z + 2 * l2 * wh, dh.sum(0),
                 h.T @ ds + 2 * l2 * v]
        return (value + l2_linear * w @ w + l2 * ((wh ** 2).sum() + v @ v),
                np.concatenate([g.ravel() for g in grads]))

    theta0 = np.random.default_rng(seed).normal(0.0, 0.1, sum(sizes))
    w, wh, c, v = unpack(minimize(loss, theta0, jac=True, method="L-BFGS-B",
                                  options={"maxiter": 500}).x)
    return {"mu": mu, "sd": sd, "w": w, "W": wh, "c": c, "v": v}
