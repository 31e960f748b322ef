"""Pose hypotheses of large scenes in O(n·m) memory: k-d tree candidates, nearest-partner
support and sampled hypotheses with RANSAC's stopping rule.

``registration.py`` keeps its exact dense path for pairs of at most ``DENSE_PAIRS`` candidate
pairs (n·m), and enumerates every pair of candidates up to ``EXACT_SPANS`` of them; these
functions replace the parts that grow as (n·m)² or hypotheses × n × m beyond.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

DENSE_PAIRS = 4096  # n·m up to which support is dense (64 × 64 objects; CAD has at most 18)
# two-point poses: hypotheses × n × m up to which all are scored densely (CAD: 1.3 M at most)
DENSE_ELEMENTS = 1 << 23
EXACT_SPANS = 1 << 19  # pairs of candidates enumerated exactly up to this many (CAD: 18,721)
BLOCK = 1 << 20  # elements of one hypotheses × n × m (or × k) block, 8 MB of float64
MAX_TRANSLATIONS = 4096  # GNSS translation hypotheses scored at most, whatever the rule says
CONFIDENCE = 0.999  # RANSAC: stop once a better hypothesis would have been drawn this surely
NEIGHBOURS = 8  # nearest partners read per object for support; also the span neighbourhood


def blocks(n_hypotheses: int, per_hypothesis: int) -> list[slice]:
    """Slices of hypotheses, each holding at most ``BLOCK`` elements (at least one)."""
    step = max(1, BLOCK // max(per_hypothesis, 1))
    return [slice(lo, lo + step) for lo in range(0, n_hypotheses, step)]


def needed_draws(inlier_ratio: float, sample_size: int, confidence: float = CONFIDENCE) -> float:
    """Hypotheses to draw for an all-inlier sample with probability ``confidence``, where a
    candidate is a true pair with probability ``inlier_ratio`` (the standard RANSAC count)."""
    w = min(max(inlier_ratio, 0.0), 1.0) ** sample_size
    if w >= 1.0:
        return 1.0
    if w <= 0.0:
        return np.inf
    return np.log(1.0 - confidence) / np.log(1.0 - w)


def sparse_candidates(a, b, allowed, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Allowed pairs (i, j) with |a_i - b_j| < radius, in row-major order (as np.nonzero)."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    found = cKDTree(a).sparse_distance_matrix(cKDTree(b), radius, output_type="ndarray")
    i, j, dist = found["i"], found["j"], found["v"]
    keep = allowed[i, j] & (dist < radius)
    order = np.lexsort((j[keep], i[keep]))
    return i[keep][order].astype(np.int64), j[keep][order].astype(np.int64)


def nearest_support(a, b, allowed, rs, ts, inlier: float, weight=None) -> np.ndarray:
    """[H] soft one-to-one inlier counts of poses (R [H, 2, 2], t [H, 2]) as
    ``registration.soft_support`` defines them, each object's best partner taken among its
    ``NEIGHBOURS`` nearest within ``inlier`` (exact unless more than that many lie there).

    Row sums query b's tree with a moved by each pose; column sums query a's tree with b moved
    back (|R a + t - b| = |a - R^T (b - t)|), so no [H, n, m] array is built. ``weight``
    [n, m], or [H, n, m] one per pose.
    """
    w = allowed.astype(np.float64) if weight is None else allowed * weight
    if np.ndim(w) == 3:  # [H, n, m], one per pose (the box cues' gate): pose by pose
        return np.array([nearest_support(a, b, w[h], rs[h:h + 1], ts[h:h + 1], inlier)[0]
                         for h in range(len(rs))])
    rows = _best_partner_sums(a, b, w, rs, ts, inlier)
    back_t = -np.einsum("hji,hj->hi", rs, ts)  # R^T (b - t) = R^T b - R^T t
    cols = _best_partner_sums(b, a, w.T, np.transpose(rs, (0, 2, 1)), back_t, inlier)
    return np.minimum(rows, cols)


def _best_partner_sums(p, q, w, rs, ts, inlier: float) -> np.ndarray:
    """[H] sum over p's points of max_j w_ij (1 - d_ij² / inlier²)+, d to q's points after each
    pose maps p into q's frame."""
    k = min(NEIGHBOURS, len(q))
    tree = cKDTree(q)
    out = np.zeros(len(rs))
    for h in blocks(len(rs), len(p) * k):
        moved = np.einsum("hij,nj->hni", rs[h], p) + ts[h][:, None, :]
        dist, idx = tree.query(moved.reshape(-1, 2), k=k, distance_upper_bound=inlier)
        dist, idx = dist.reshape(len(moved), len(p), k), idx.reshape(len(moved), len(p), k)
        hit = idx < len(q)
        s = np.clip(1.0 - (np.where(hit, dist, inlier) / inlier) ** 2, 0.0, None)
        s = s * w[np.arange(len(p))[None, :, None], np.where(hit, idx, 0)]
        out[h] = s.max(2).sum(1)
    return out


def local_spans(a, b, allowed, n_draws: int, seed: int = 0):
    """The distinct pairs of candidates ((i, j), (i2, j2)) among ``n_draws`` random draws, in
    the order drawn: (i, j) an allowed candidate, i2 among i's ``NEIGHBOURS`` nearest in a, j2
    among j's nearest in b, (i2, j2) allowed.

    A true pair's near neighbours are often true pairs too, so local spans find an all-true
    sample far sooner than pairs of candidates drawn anywhere in a large scene.
    """
    ci, cj = np.nonzero(allowed)
    if len(ci) == 0 or len(a) < 2 or len(b) < 2:
        return (np.zeros(0, np.int64),) * 4
    k_a, k_b = min(NEIGHBOURS, len(a) - 1), min(NEIGHBOURS, len(b) - 1)
    near_a = cKDTree(a).query(a, k=k_a + 1)[1][:, 1:].reshape(len(a), k_a)
    near_b = cKDTree(b).query(b, k=k_b + 1)[1][:, 1:].reshape(len(b), k_b)
    rng = np.random.default_rng(seed)
    c = rng.integers(0, len(ci), n_draws)
    i, j = ci[c], cj[c]
    i2 = near_a[i, rng.integers(0, k_a, len(c))]
    j2 = near_b[j, rng.integers(0, k_b, len(c))]
    ok = allowed[i2, j2]
    key = np.stack([i[ok], j[ok], i2[ok], j2[ok]], 1)
    _, first = np.unique(key, axis=0, return_index=True)
    key = key[np.sort(first)]
    return key[:, 0], key[:, 1], key[:, 2], key[:, 3]


PRESELECT = 64  # hypotheses kept for the full support, from the ranking on a subset
SUBSET = 32  # of a's objects


def preselect(a, b, allowed, rs, ts, inlier: float, weight=None, seed: int = 0):
    """The ``PRESELECT`` poses of (R [H, 2, 2], t [H, 2]) with the most support from a random
    ``SUBSET`` of a's objects (row sums only: preemptive scoring), in their original order;
    all of them where there are no more."""
    if len(rs) <= PRESELECT or len(a) <= SUBSET:
        return rs, ts
    rows = np.sort(np.random.default_rng(seed).choice(len(a), SUBSET, replace=False))
    w = allowed.astype(np.float64) if weight is None else allowed * weight
    rough = _best_partner_sums(a[rows], b, w[rows], rs, ts, inlier)
    keep = np.sort(np.argsort(-rough, kind="stable")[:PRESELECT])
    return rs[keep], ts[keep]
