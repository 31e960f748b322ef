"""Relative SE(2) pose between two vehicles' object sets, from candidate correspondences.

Both estimators score a hypothesis (R, t) mapping a's points onto b's by a soft one-to-one inlier
count: each object's nearest allowed partner within ``inlier`` metres contributes
1 - (residual / inlier)^2, and the count is the smaller of the row and column sums (so one object
of b cannot support many of a). The best hypothesis is refit on its assigned inliers.

Memory stays O(n·m) per pair at any scene size. Up to ``DENSE_PAIRS`` candidate pairs (n·m) the
support is computed densely, in blocks of at most ``BLOCK`` hypothesis × n × m elements, which
gives the same numbers as one block; CAD's pairs (at most 18 × 18 objects) never leave this path.
Beyond it, and for hypothesis generation beyond ``EXACT_SPANS`` pairs of candidates, the sampled
paths of ``scale.py`` take over.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.optimize import linear_sum_assignment

from coid.matchers.scale import (
    DENSE_ELEMENTS,
    DENSE_PAIRS,
    EXACT_SPANS,
    MAX_TRANSLATIONS,
    blocks,
    local_spans,
    nearest_support,
    needed_draws,
    preselect,
    sparse_candidates,
)

_INTP_64 = np.dtype(np.intp) == np.dtype(np.int64)

try:  # np.linalg.svd's own LAPACK gufunc (the same numbers), for ``_svd``
    from numpy.linalg._umath_linalg import svd_f as _SVD_F
except ImportError:  # pragma: no cover - another numpy's layout
    _SVD_F = None


def kabsch_2d(a: np.ndarray, b: np.ndarray, w: np.ndarray | None = None):
    """Rotation R [2, 2] (det +1) and t [2] minimising sum w |R a + t - b|^2."""
    # the same operations as ever, with less around them: the refits call this ~11 times a pair
    if w is None:
        w, column = _uniform(len(a))
    else:
        w = w / w.sum()
        column = w[:, None]
    ca, cb = w @ a, w @ b
    h = ((a - ca) * column).T @ (b - cb)
    u, vt = _svd(h)
    m = vt.T @ u.T  # orthogonal: its determinant is +-1, the 2 x 2 formula exact in sign
    (m00, m01), (m10, m11) = m.tolist()
    if m00 * m11 - m01 * m10 >= 0.0:  # np.sign(det) or 1.0 is 1.0
        return m, cb - m @ ca
    r = vt.T @ np.diag([1.0, -1.0]) @ u.T
    return r, cb - r @ ca


@lru_cache(maxsize=64)
def _uniform(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(w [n], w [n, 1]) of equal weights, ones / n exactly (read-only, kept per n)."""
    w = np.full(n, 1.0 / n)
    w.flags.writeable = False
    return w, w[:, None]


def _svd(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(U, V^T) of ``np.linalg.svd(h)``: of a float64 matrix, from the LAPACK gufunc that it
    calls, without its wrapper (4 of its 13 µs); the wrapper's error (non-convergence: a NaN
    in h) by calling it."""
    if _SVD_F is not None and h.dtype == np.float64:
        u, s, vt = _SVD_F(h)
        if s[0] == s[0]:
            return u, vt
    u, _, vt = np.linalg.svd(h)
    return u, vt


def soft_support(res2: np.ndarray, allowed: np.ndarray, inlier: float) -> np.ndarray:
    """[H] soft one-to-one inlier counts of squared residuals [H, n, m] (allowed: [n, m] bool)."""
    s = res2 / inlier ** 2  # in place from here: the values of 1 - that, clip, * allowed
    np.subtract(1.0, s, out=s)
    np.maximum(s, 0.0, out=s)
    s *= allowed
    return np.minimum(s.max(2).sum(1), s.max(1).sum(1))


def lengths(v: np.ndarray, axis: int = -1) -> np.ndarray:
    """``np.linalg.norm(v, axis=axis)`` of a real array, the same numbers without its wrapper."""
    return np.sqrt(np.add.reduce(v * v, axis=axis))


def residuals(a, b, r, t) -> np.ndarray:
    """[n, m] distances |R a_i + t - b_j|."""
    return _distances(a @ r.T + t, b)


def _distances(moved, b) -> np.ndarray:
    """[n, m] distances between a's objects moved into b's frame [n, 2] and b's [m, 2]."""
    diff = moved[:, None, :] - b
    return np.sqrt(np.einsum("nmk,nmk->nm", diff, diff))


def _gated(res, allowed, inlier: float) -> tuple[np.ndarray, np.ndarray]:
    """``assign(np.where(allowed, res, inf), inlier)`` with two fewer array passes: the matrix
    it solves is the same, min(res, inlier) where allowed and inlier elsewhere, and a pair is
    kept where that is under ``inlier``."""
    return _solve(np.where(allowed, np.minimum(res, inlier), inlier), inlier)


def _solve(clipped, inlier: float) -> tuple[np.ndarray, np.ndarray]:
    """The pairs under ``inlier`` of the Hungarian assignment of ``clipped`` [n, m] (costs
    clipped at ``inlier``), as ``assign`` gives them."""
    if clipped.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    i, j = linear_sum_assignment(clipped)
    keep = clipped[i, j] < inlier
    if _INTP_64:  # scipy's indices are np.intp: int64 already
        return i[keep], j[keep]
    return i[keep].astype(np.int64), j[keep].astype(np.int64)


def refit(a, b, allowed, r, t, inlier: float, rotate: bool, iters: int = 3, first=None):
    """Refit (R, t) on the one-to-one inliers of the current hypothesis; returns R, t, n_inliers.

    Stops early once the inlier assignment no longer changes (then neither would the fit).
    ``first``: the current hypothesis's assignment (i, j), where the caller has solved it.
    """
    return _refit(a, b, allowed, r, t, inlier, first, rotate=rotate, iters=iters)[:3]


def translation_consensus(a, b, allowed, candidate_radius: float, inlier: float,
                          prior_sigma: float | None = None, rotate: bool = False):
    """Correction t (and R where ``rotate``) aligning a to b, hypothesised from single candidates.

    Args:
        a, b: [n, 2], [m, 2] positions in a common (world) frame, off by a small rigid error.
        allowed: [n, m] bool, the pairs that may match (class-consistent).
        candidate_radius: only pairs closer than this hypothesise a translation.
        prior_sigma: if given, a Gaussian prior on t (metres): the support is penalised by
            |t|^2 / (2 prior_sigma^2), which breaks near-ties toward the smaller correction.
    """
    eye = np.eye(2)
    if len(a) * len(b) > DENSE_PAIRS:
        return _translation_consensus_sampled(a, b, allowed, candidate_radius, inlier,
                                              prior_sigma, rotate)
    ts, score = translation_candidates(a, b, allowed, candidate_radius, inlier, prior_sigma)
    if len(ts) == 0:
        return eye, np.zeros(2), 0
    t0 = ts[int(np.argmax(score))]
    return refit(a, b, allowed, eye, t0, inlier, rotate)


def translation_candidates(a, b, allowed, candidate_radius: float, inlier: float,
                           prior_sigma: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(t [H, 2], score [H]): the translation b_j - a_i of every allowed pair closer than
    ``candidate_radius``, and its soft support less the prior's penalty (as
    ``translation_consensus`` scores them; the dense path)."""
    d = b[None] - a[:, None]  # [n, m, 2]: the translation each pair implies
    ts = d[allowed & (lengths(d) < candidate_radius)]  # [H, 2]
    if len(ts) == 0:
        return ts, np.zeros(0)
    # |a_i + t - b_j|^2 = |d_ij|^2 - 2 d_ij . t + |t|^2, without an [H, n, m, 2] tensor
    d2 = (d ** 2).sum(2)[None]
    score = np.concatenate([
        soft_support(d2 - 2 * np.einsum("nmk,hk->hnm", d, ts[h])
                     + (ts[h] ** 2).sum(1)[:, None, None], allowed, inlier)
        for h in blocks(len(ts), d2.size)])
    if prior_sigma:
        score = score - 0.5 * (ts ** 2).sum(1) / prior_sigma ** 2
    return ts, score


def _translation_consensus_sampled(a, b, allowed, candidate_radius, inlier, prior_sigma, rotate,
                                   seed: int = 0):
    """``translation_consensus`` of a large scene: candidates from a k-d tree, scored by their
    nearest allowed partners in a seeded random order, 64 at a time, until RANSAC's rule says a
    better one would have been drawn by now (the best support over the candidates' count taken
    as the chance that a candidate is a true pair), and never more than ``MAX_TRANSLATIONS``
    (where no pose gathers support, the rule alone would try them all)."""
    eye = np.eye(2)
    ci, cj = sparse_candidates(a, b, allowed, candidate_radius)
    if len(ci) == 0:
        return eye, np.zeros(2), 0
    ts = (b[cj] - a[ci])[np.random.default_rng(seed).permutation(len(ci))]
    best_t, best_score, best_support = ts[0], -np.inf, 0.0
    for lo in range(0, len(ts), 64):
        h = slice(lo, lo + 64)
        rs = np.broadcast_to(eye, (len(ts[h]), 2, 2))
        support = nearest_support(a, b, allowed, rs, ts[h], inlier)
        score = support - (0.5 * (ts[h] ** 2).sum(1) / prior_sigma ** 2 if prior_sigma else 0)
        k = int(np.argmax(score))
        if score[k] > best_score:
            best_t, best_score, best_support = ts[h][k], float(score[k]), float(support[k])
        if lo + 64 >= min(needed_draws(best_support / len(ts), 1), MAX_TRANSLATIONS):
            break
    return refit(a, b, allowed, eye, best_t, inlier, rotate)


def two_point_hypotheses(a, b, allowed, length_tol: float = 1.0, min_span: float = 2.0,
                         max_hypotheses: int = 4000, seed: int = 0):
    """Rigid poses (R [H, 2, 2], t [H, 2]) from pairs of candidates whose spans agree in length.

    Every pair of candidates is tried where there are at most ``EXACT_SPANS`` (then at most
    ``max_hypotheses`` of those passing, drawn at random); beyond, the local spans of
    ``scale.local_spans`` (16 draws per hypothesis wanted), the first ``max_hypotheses`` that
    pass kept.
    """
    ci, cj = np.nonzero(allowed)
    exact = len(ci) * (len(ci) - 1) // 2 <= EXACT_SPANS
    if exact and len(ci) <= 512:
        ip, jp, iq, jq, va, vb = _agreeing_spans(a, b, ci, cj, length_tol, min_span)
    elif exact:
        p, q = np.triu_indices(len(ci), 1)
        ip, jp, iq, jq = ci[p], cj[p], ci[q], cj[q]
        distinct = (ip != iq) & (jp != jq)  # filtered with the spans below, in one pass
    else:
        ip, jp, iq, jq = local_spans(a, b, allowed, 16 * max_hypotheses, seed)
        distinct = None
    if not exact or len(ci) > 512:
        va = a[iq] - a[ip]
        vb = b[jq] - b[jp]
        la, lb = lengths(va), lengths(vb)
        ok = (np.abs(la - lb) < length_tol + 0.05 * la) & (la > min_span)
        if distinct is not None:
            ok &= distinct
        ip, jp, iq, jq, va, vb = ip[ok], jp[ok], iq[ok], jq[ok], va[ok], vb[ok]
    if len(ip) > max_hypotheses:
        pick = (np.random.default_rng(seed).choice(len(ip), max_hypotheses, replace=False)
                if exact else slice(max_hypotheses))
        ip, jp, iq, jq, va, vb = ip[pick], jp[pick], iq[pick], jq[pick], va[pick], vb[pick]
    ang = np.arctan2(vb[:, 1], vb[:, 0]) - np.arctan2(va[:, 1], va[:, 0])
    rs = np.empty((len(ang), 2, 2))  # [[c, -s], [s, c]], filled as np.stack would lay it
    rs[:, 0, 0] = rs[:, 1, 1] = np.cos(ang)
    rs[:, 1, 0] = s = np.sin(ang)
    rs[:, 0, 1] = -s
    mid_a = 0.5 * (a[ip] + a[iq])
    mid_b = 0.5 * (b[jp] + b[jq])
    return rs, mid_b - np.einsum("hij,hj->hi", rs, mid_a)


def _agreeing_spans(a, b, ci, cj, length_tol: float, min_span: float):
    """(ip, jp, iq, jq, va [K, 2], vb [K, 2]) of every pair of the k candidates (ci, cj),
    p < q, that share neither object and whose spans agree (``two_point_hypotheses``' test),
    in ``np.triu_indices(k, 1)``'s order; the spans' vectors and lengths read from tables of
    each side's objects (the same subtractions and sums), not computed per pair."""
    da, db = a[None] - a[:, None], b[None] - b[:, None]  # [n, n, 2]: da[p, q] = a[q] - a[p]
    la, lb = lengths(da), lengths(db)
    up = _upper_mask(len(ci))
    span_a, span_b = la[ci[:, None], ci][up], lb[cj[:, None], cj][up]
    ok = (np.abs(span_a - span_b) < length_tol + 0.05 * span_a) & (span_a > min_span)
    ok &= ((ci[:, None] != ci) & (cj[:, None] != cj))[up]
    p, q = _upper_pairs(len(ci))
    p, q = p[ok], q[ok]
    ip, jp, iq, jq = ci[p], cj[p], ci[q], cj[q]
    return ip, jp, iq, jq, da[ip, iq], db[jp, jq]


@lru_cache(maxsize=32)
def _upper_mask(k: int) -> np.ndarray:
    """[k, k] bool, True above the diagonal (read-only): its True in row-major order are
    ``np.triu_indices(k, 1)``."""
    up = np.triu(np.ones((k, k), bool), 1)
    up.flags.writeable = False
    return up


@lru_cache(maxsize=32)
def _upper_pairs(k: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(k, 1)``, kept per k (read-only): every pair of k candidates."""
    p, q = np.triu_indices(k, 1)
    p.flags.writeable = q.flags.writeable = False
    return p, q


def score_poses(a, b, allowed, rs, ts, inlier: float, weight=None):
    """[H] soft one-to-one inlier count of each pose (R [H, 2, 2], t [H, 2]) mapping a onto b;
    ``weight`` [n, m] (or [H, n, m], one per pose) scales each candidate's contribution (an
    appearance likelihood, say)."""
    if len(a) * len(b) > DENSE_PAIRS:
        return nearest_support(a, b, allowed, rs, ts, inlier, weight)
    allowed = allowed if weight is None else allowed * weight
    per_pose = np.ndim(allowed) == 3  # [H, n, m]: one per hypothesis (the box cues' gate)
    if not per_pose:
        allowed = allowed[:, :, None]
    b2 = (b ** 2).sum(1)[None, :, None]
    out = []
    for h in blocks(len(rs), len(a) * len(b)):
        # a in b's frame, x and z [n, H]: the products and sums of np.einsum("hij,nj->hni")
        # + t in its order (no fused multiply-add), laid out so that the support's maxima over
        # a's and b's objects run along whole rows of hypotheses
        r, t = rs[h], ts[h]
        mx = a[:, :1] * r[:, 0, 0] + a[:, 1:] * r[:, 0, 1] + t[:, 0]
        mz = a[:, :1] * r[:, 1, 0] + a[:, 1:] * r[:, 1, 1] + t[:, 1]
        # [n, m, H] |moved|² - 2 moved·b + |b|², in place: x - 2y is x + (-2y) exactly
        res2 = mx[:, None] * b[:, :1] + mz[:, None] * b[:, 1:]
        res2 *= -2.0
        res2 += (mx * mx + mz * mz)[:, None]
        res2 += b2
        s = res2 / inlier ** 2  # soft_support's values, over the other layout
        np.subtract(1.0, s, out=s)
        np.maximum(s, 0.0, out=s)
        s *= allowed[h].transpose(1, 2, 0) if per_pose else allowed
        # [H, n] and [H, m] in rows, as soft_support sums them
        out.append(np.minimum(np.ascontiguousarray(s.max(1).T).sum(1),
                              np.ascontiguousarray(s.max(0).T).sum(1)))
    return np.concatenate(out) if out else np.zeros(0)


def rigid_two_point(a, b, allowed, inlier: float, length_tol: float = 1.0, weight=None,
                    prior=None, prior_weight: float = 2.0, prior_sigma: float = 3.0,
                    **hypothesis_options):
    """Relative pose (R, t), any rotation, from 2-point hypotheses; returns R, t, n_inliers.

    a, b: [n, 2], [m, 2] positions in each vehicle's own frame (bird's-eye camera x-z).
    prior: an earlier estimate (R0, t0), e.g. the previous frame's: it joins the hypotheses, and
        each hypothesis gains prior_weight * exp(-d² / 2 prior_sigma²), d the largest distance
        between a's objects moved by it and by the prior, so that near-ties (few covisible
        objects) go to the pose the sequence already had, while clearly better support still wins.
    """
    return rigid_two_point_poses(a, b, allowed, inlier, length_tol, weight, prior, prior_weight,
                                 prior_sigma, k=1, **hypothesis_options)[0]


def rigid_two_point_poses(a, b, allowed, inlier: float, length_tol: float = 1.0, weight=None,
                          prior=None, prior_weight: float = 2.0, prior_sigma: float = 3.0,
                          k: int = 1, distinct: float = 1.0, gate=None, **hypothesis_options):
    """The k best distinct poses of ``rigid_two_point``, best first: [(R, t, n_inliers), ...].

    Hypotheses are refit in the order of their support; a refit pose that moves every object of
    a within ``distinct`` metres of an earlier one is a duplicate and skipped. The first entry
    is ``rigid_two_point``'s answer. ``gate``: rotations [H, 2, 2] -> [H, n, m] bool, the
    candidates each hypothesis allows besides ``allowed`` (the box cues' relative yaw).
    """
    rs, ts = two_point_hypotheses(a, b, allowed, length_tol, **hypothesis_options)
    large = len(a) * len(b) > DENSE_PAIRS or len(rs) * len(a) * len(b) > DENSE_ELEMENTS
    if large:
        rs, ts = preselect(a, b, allowed, rs, ts, inlier, weight)
    if prior is not None:
        rs = np.concatenate([rs, np.asarray(prior[0], np.float64)[None]])
        ts = np.concatenate([ts, np.asarray(prior[1], np.float64)[None]])
    if len(rs) == 0:
        return [(np.eye(2), np.zeros(2), 0)]
    gated = (lambda h: allowed) if gate is None else (lambda h: allowed & gate(rs[h][None])[0])
    if large:  # the box gate acts at the refit only here: no [H, n, m] array
        score = nearest_support(a, b, allowed, rs, ts, inlier, weight)
    else:
        if gate is not None:
            weight = gate(rs) * (1.0 if weight is None else weight)
        score = score_poses(a, b, allowed, rs, ts, inlier, weight)
    if prior is not None and prior_weight:
        score = score + prior_bonus(a, rs, ts, prior, prior_weight, prior_sigma)
    if k == 1:
        h = int(np.argmax(score))
        return [refit(a, b, gated(h), rs[h], ts[h], inlier, rotate=True)]
    top = np.argsort(-score, kind="stable")[:16 * k]  # duplicates cluster at the top
    return distinct_refits(a, b, allowed if gate is None else (lambda h: gated(top[h])), rs[top],
                           ts[top], inlier, k, distinct)


FIRST_BLOCK = 16  # poses whose first assignments' matrices are computed together


def distinct_refits(a, b, allowed, rs, ts, inlier: float, k: int, distinct: float) -> list:
    """The first k distinct refits [(R, t, n_inliers), ...] of the poses (R [H, 2, 2], t [H, 2])
    in their order; ``allowed``: the candidates [n, m] bool, or a function of h giving pose h's.

    A pose whose raw form moves every object of a within ``distinct`` metres of a pose tried
    before (raw or refit) is skipped, its refit being already known; a refit within that of an
    earlier kept one is a duplicate. The skip test runs over the poses still left at once, and
    a refit from an assignment seen before, first or inside an earlier refit, is reused
    (``_refit``'s ``known``).
    """
    raw = a[None] @ rs.transpose(0, 2, 1) + ts[:, None]  # [H, n, 2]: a moved by each pose
    # flat and transposed, [2n, H]: the tests' maxima over coordinates then run along whole
    # rows of poses (one pass a coordinate, not one reduction a pose)
    flat = np.ascontiguousarray(raw.reshape(len(rs), -1).T)
    both = np.empty((2, len(flat), 1))  # a pose tried, raw and refit
    poses, known, kept = [], {}, np.empty((k, len(flat)))  # kept: the poses' moved a, flat
    alive = np.ones(len(rs), bool)  # the poses not yet tried or skipped
    clipped = {}  # pose -> the matrix of its first assignment, found for a few poses at once
    while len(poses) < k:
        left = alive.nonzero()[0]  # in order; every pose before left[0] is done
        if not len(left):
            break
        h = int(left[0])
        if callable(allowed):
            g = allowed(h)
            i, j = _gated(_distances(raw[h], b), g, inlier)
        else:
            g = allowed
            if h not in clipped:  # the next poses left (elementwise: the same numbers)
                ahead = left[:FIRST_BLOCK]
                diff = raw[ahead][:, :, None, :] - b[None, None]
                dist = np.sqrt(np.einsum("hnmk,hnmk->hnm", diff, diff))
                clipped = dict(zip(ahead.tolist(),
                                   np.where(g, np.minimum(dist, inlier), inlier)))
            i, j = _solve(clipped[h], inlier)
        r, t, n_in, moved = _refit(a, b, g, rs[h], ts[h], inlier, (i, j), known)
        if not poses or not _near(kept[:len(poses)], moved, distinct).any():
            kept[len(poses)] = moved
            poses.append((r, t, n_in))
        alive[h] = False
        if len(flat):
            both[0, :, 0], both[1, :, 0] = flat[:, h], moved
            alive[h + 1:] &= ~_near_either(flat[:, h + 1:], both, distinct)
        else:  # a has no objects: every pose moves them alike
            alive[:] = False
    return poses


def _refit(a, b, g, r, t, inlier: float, first=None, known: dict | None = None,
           rotate: bool = True, iters: int = 3):
    """``refit``'s (R, t, n_inliers) and a moved by that pose, flat [2n] (without ``known``,
    None where the last assignment did not compute it); with ``known``, reusing and adding to
    the refits met before (rotating ones only).

    From an assignment of two pairs or more, the rest of a refit is a function of that
    assignment alone (a Kabsch fit on it, then the next assignment). ``known`` maps an
    assignment (i, j, and the candidates g) to (R, t, n_inliers, moved, steps): its refit
    started afresh, which stops ``steps`` assignments later (a repeat or none), or None where
    it ran out of iterations (valid at a fresh start only). A refit that stops adds all its
    assignments; one that runs out, its first.
    """
    gkey = g.tobytes() if known is not None else None
    chain, previous, moved, stop = [], None, None, None
    for it in range(iters):
        if it == 0 and first is not None:
            i, j = first
        else:
            moved = a @ r.T + t
            i, j = _gated(_distances(moved, b), g, inlier)
        n_in = len(i)
        if n_in == 0:
            stop = it
            break
        key = (i.tobytes(), j.tobytes())
        if key == previous:
            stop = it
            break
        if known is not None and n_in >= 2:
            seen = known.get(key + (gkey,))
            if seen is not None and (it == 0 or seen[4] is not None
                                     and it + seen[4] < iters):
                r, t, n_in, moved, steps = seen
                stop = None if steps is None else it + steps
                break
            chain.append((key + (gkey,), it))
        previous = key
        if rotate and n_in >= 2:
            r, t = kabsch_2d(a[i], b[j])
        else:
            t = (b[j] - a[i] @ r.T).mean(0)
        moved = None
    if known is None:
        return r, t, n_in, None if moved is None else moved.ravel()
    moved = (a @ r.T + t).ravel() if moved is None else moved.ravel()
    if stop is None:  # it ran out: the answer of a fresh start from its first assignment only
        chain = chain[:1] if chain and chain[0][1] == 0 else []
    for key, it in chain:
        known.setdefault(key, (r, t, n_in, moved, None if stop is None else stop - it))
    return r, t, n_in, moved


def _near_either(many, both, tol: float) -> np.ndarray:
    """[H] bool: each of ``many`` [2n, H] (a's objects moved, flat, a pose a column) within
    ``tol`` in every coordinate of either column of ``both`` [2, 2n, 1].

    Most poses are far already in the first coordinate: the whole test (the same differences)
    runs on the few near there only, not on all 2n coordinates of every pose."""
    d = np.subtract(many[0], both[:, 0])  # [2, H]
    near = np.abs(d, out=d) < tol
    near = near[0] | near[1]
    maybe = near.nonzero()[0]
    if len(maybe):
        d = np.subtract(many[:, maybe], both)
        whole = np.maximum.reduce(np.abs(d, out=d), axis=1) < tol
        near[maybe] = whole[0] | whole[1]
    return near


def prior_bonus(a, rs, ts, prior, weight: float, sigma: float) -> np.ndarray:
    """[H] weight * exp(-d² / 2 sigma²), d ``prior_displacement``'s."""
    if len(a) == 0:
        return np.full(len(rs), float(weight))
    return weight * np.exp(-0.5 * (prior_displacement(a, rs, ts, prior) / sigma) ** 2)


def prior_displacement(a, rs, ts, prior) -> np.ndarray:
    """[H] the largest distance between a's objects (at least one) moved by each pose
    (R [H, 2, 2], t [H, 2]) and by the prior (R0, t0)."""
    moved = np.einsum("hij,nj->hni", rs, a) + ts[:, None, :]
    ref = a @ np.asarray(prior[0], np.float64).T + np.asarray(prior[1], np.float64)
    return lengths(moved - ref[None]).max(1)


def _near(many, one, tol: float) -> np.ndarray:
    """[H] bool: each of ``many`` [H, 2n] (a's objects moved, flat) within ``tol`` of ``one``
    [2n] in every coordinate."""
    if many.shape[1] == 0:
        return np.ones(len(many), bool)
    d = np.subtract(many, one)
    return np.maximum.reduce(np.abs(d, out=d), axis=1) < tol
