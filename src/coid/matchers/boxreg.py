"""Prior-free box registration in the style of V2I-Calib++ / V2X-Reg++ (Qu et al., arXiv
2410.11008), re-written for coid from the paper's description: a box-similarity affinity
between the two vehicles' detections, optimal transport for the association, weighted SVD for
the extrinsics.

coid's observations carry object centres, no boxes, so the affinity reduces to centre
distances: a candidate pairing (i, j) is as alike as the distances from i to a's other objects
are to the distances from j to b's (paired one-to-one where they agree best), a quantity no
rigid motion changes. The model card ``checkpoints/peers.md`` lists the departures.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.special import logsumexp

from coid.matchers.base import CostMatcher
from coid.matchers.geometric import class_mask, distances, pose_extra
from coid.matchers.registration import kabsch_2d, refit, residuals


def distance_affinity(a, b, allowed, sigma: float) -> np.ndarray:
    """[n, m] the best one-to-one Σ exp(-(|a_i a_k| - |b_j b_l|)² / 2σ²) over class-consistent
    (k, l), k ≠ i, l ≠ j (each of a's other objects agrees with at most one of b's); zero
    where (i, j) is not allowed."""
    da, db = distances(a, a), distances(b, b)
    agree = np.exp(-0.5 * ((da[:, None, :, None] - db[None, :, None, :]) / sigma) ** 2)
    n, m = allowed.shape
    agree *= allowed[None, None]
    agree[np.arange(n), :, np.arange(n), :] = 0.0  # k = i
    agree[:, np.arange(m), :, np.arange(m)] = 0.0  # l = j
    out = np.zeros((n, m))
    for i, j in zip(*np.nonzero(allowed)):
        r, c = linear_sum_assignment(agree[i, j], maximize=True)
        out[i, j] = agree[i, j][r, c].sum()
    return out


def sinkhorn_dustbin(scores: np.ndarray, dustbin: float, iters: int = 50) -> np.ndarray:
    """[n + 1, m + 1] transport plan of ``scores`` [n, m] (log-domain) with a dustbin row and
    column of score ``dustbin``: every real row and column carries mass one, the dustbins take
    what is left (m and n)."""
    n, m = scores.shape
    s = np.full((n + 1, m + 1), float(dustbin))
    s[:n, :m] = scores
    log_mu = np.log(np.r_[np.ones(n), max(m, 1)])
    log_nu = np.log(np.r_[np.ones(m), max(n, 1)])
    u, v = np.zeros(n + 1), np.zeros(m + 1)
    for _ in range(iters):
        u = log_mu - logsumexp(s + v[None], axis=1)
        v = log_nu - logsumexp(s + u[:, None], axis=0)
    return np.exp(s + u[:, None] + v[None])


def weighted_pose(a, b, plan: np.ndarray, min_weight: float):
    """(R, t) by weighted SVD on the mutual best entries of the plan's real part weighing at
    least ``min_weight``; None where fewer than two."""
    p = plan[:-1, :-1]
    if p.size == 0:
        return None
    j = p.argmax(1)
    i = np.arange(len(p))
    keep = (p.argmax(0)[j] == i) & (p[i, j] >= min_weight)
    if keep.sum() < 2:
        return None
    return kabsch_2d(a[i[keep]], b[j[keep]], p[i[keep], j[keep]])


class BoxRegNoPriorMatcher(CostMatcher):
    """Options: ``sigma`` (m, the affinity's distance tolerance), ``temperature`` (the affinity
    divided by it is the transport's log-score), ``dustbin`` (the dustbin's log-score),
    ``min_weight`` (the smallest transport weight an SVD pairing may have), ``inlier`` (m, the
    one-to-one inliers the pose is refit on). ``sigma`` and ``min_weight`` were chosen by
    out-of-fold F1 over runs 069-083 (model card ``checkpoints/peers.md``)."""

    name = "boxreg-noprior"
    default_threshold = 9.4  # fit on runs 069-083, as every stored gate
    DEFAULTS = {**CostMatcher.DEFAULTS, "sigma": 2.0, "temperature": 0.5, "dustbin": 1.0,
                "min_weight": 0.5, "inlier": 3.0}

    def cost(self, pair):
        o = self.options
        a, b = pair.a.bev.astype(np.float64), pair.b.bev.astype(np.float64)
        allowed = class_mask(pair)
        affinity = distance_affinity(a, b, allowed, o["sigma"])
        scores = np.where(allowed, affinity / o["temperature"], -1e9)
        plan = sinkhorn_dustbin(scores, o["dustbin"])
        pose = weighted_pose(a, b, plan, o["min_weight"])
        if pose is None:
            r, t, n_in = np.eye(2), np.zeros(2), 0
        else:
            r, t, n_in = refit(a, b, allowed, *pose, o["inlier"], rotate=True)
        cost = np.where(allowed, residuals(a, b, r, t), np.inf)
        return cost, pose_extra(r, t, n_in, "bird's-eye a -> b")

    def grid(self):  # as wide as gnss's: a pose off by metres still leaves pairs to gate
        return np.arange(0.2, 10.01, 0.2)
