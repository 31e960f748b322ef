"""The vectorised pose re-ranking gives what one hypothesis at a time gives, and the faster
pose stage's parts give the numbers of the operations they replace, bit for bit."""

import numpy as np
import pytest

from coid.matchers.assign import assign
from coid.matchers.coid import DEFAULTS, CoidNoGnssMatcher
from coid.matchers.geometric import class_mask
from coid.matchers.pose_cues import CUES, hypothesis_cues
from coid.matchers.registration import (
    FIRST_BLOCK,
    _distances,
    _gated,
    _near_either,
    _refit,
    distinct_refits,
    kabsch_2d,
    lengths,
    refit,
    rigid_two_point_poses,
    score_poses,
    soft_support,
    two_point_hypotheses,
)
from coid.matchers.registry import get_matcher
from conftest import make_pair

RELATIVE = ("first", "vis_first")  # cues that compare a hypothesis with the others


def _scene(seed):
    pair = make_pair(n_common=5, n_only_a=4, n_only_b=3, seed=seed,
                     labels=lambda ids: np.where(ids % 3 == 0, 2, 0).astype(np.int16))
    a, b = CoidNoGnssMatcher().planes(pair)
    return pair, a, b, class_mask(pair)


def _reference(a, b, allowed, rs, ts, inlier, k, distinct):
    """The distinct-pose search one candidate at a time: skip a pose near one tried (raw or
    refit), refit the others, keep a refit not near a kept one."""
    def near_any(x, others):
        return any(np.abs(x - o).max() < distinct for o in others)
    poses, seen = [], []
    for r0, t0 in zip(rs, ts):
        raw = a @ r0.T + t0
        if near_any(raw, seen):
            continue
        r, t, n_in = refit(a, b, allowed, r0, t0, inlier, rotate=True)
        moved = a @ r.T + t
        if not near_any(moved, [q[3] for q in poses]):
            poses.append((r, t, n_in, moved))
        seen += [raw, moved]
        if len(poses) == k:
            break
    return [q[:3] for q in poses]


@pytest.mark.parametrize("seed", range(6))
def test_cues_of_all_hypotheses_at_once_are_each_ones_alone(seed):
    pair, a, b, allowed = _scene(seed)
    poses = rigid_two_point_poses(a, b, allowed, DEFAULTS["inlier"], length_tol=1.5, k=8)
    assert len(poses) > 2
    together = hypothesis_cues(pair, a, b, allowed, poses, DEFAULTS, CUES)
    for h, pose in enumerate(poses):
        alone = hypothesis_cues(pair, a, b, allowed, [pose], DEFAULTS, CUES)
        for c in set(CUES) - set(RELATIVE):
            np.testing.assert_allclose(together[c][h], alone[c][0], rtol=1e-12, atol=1e-12,
                                       err_msg=c)
    assert together["first"].tolist() == [1.0] + [0.0] * (len(poses) - 1)
    assert together["vis_first"].sum() == 1.0


@pytest.mark.parametrize("seed", range(6))
def test_distinct_poses_are_those_of_one_candidate_at_a_time(seed):
    pair, a, b, allowed = _scene(seed)
    inlier, k = DEFAULTS["inlier"], 8
    rs, ts = two_point_hypotheses(a, b, allowed, 1.5)
    top = np.argsort(-score_poses(a, b, allowed, rs, ts, inlier), kind="stable")[:16 * k]
    want = _reference(a, b, allowed, rs[top], ts[top], inlier, k, 1.0)
    assert len(want) > 1
    for got in (distinct_refits(a, b, allowed, rs[top], ts[top], inlier, k, 1.0),
                # one candidate set per hypothesis, as the box cues' gate gives
                distinct_refits(a, b, lambda h: allowed, rs[top], ts[top], inlier, k, 1.0),
                rigid_two_point_poses(a, b, allowed, inlier, length_tol=1.5, k=k)):
        assert len(got) == len(want)
        for (r, t, n), (r0, t0, n0) in zip(got, want):
            assert n == n0 and np.array_equal(r, r0) and np.array_equal(t, t0)


# -- issue 17: the faster pose stage gives the old operations' numbers, bit for bit ------------

def _rotations(rng, h):
    ang = rng.uniform(-np.pi, np.pi, h)
    c, s = np.cos(ang), np.sin(ang)
    return (np.stack([np.stack([c, -s], 1), np.stack([s, c], 1)], 1).reshape(h, 2, 2),
            rng.normal(0.0, 8.0, (h, 2)))


def _kabsch_reference(a, b, w=None):
    """kabsch_2d as it was: np.linalg.svd, np.sign of the determinant, np.diag."""
    w = np.ones(len(a)) if w is None else w
    w = w / w.sum()
    ca, cb = w @ a, w @ b
    u, _, vt = np.linalg.svd(((a - ca) * w[:, None]).T @ (b - cb))
    m = vt.T @ u.T
    d = np.sign(m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) or 1.0
    r = m if d == 1.0 else vt.T @ np.diag([1.0, d]) @ u.T
    return r, cb - r @ ca, d


def _support_reference(a, b, allowed, rs, ts, inlier, weight=None):
    """score_poses' dense path as it was: [H, n, m] einsums, soft_support's reductions."""
    allowed = allowed if weight is None else allowed * weight
    if len(rs) == 0:
        return np.zeros(0)
    moved = np.einsum("hij,nj->hni", rs, a) + ts[:, None, :]
    res2 = np.einsum("hnk,mk->hnm", moved, b)
    res2 *= -2.0
    res2 += (moved ** 2).sum(2)[:, :, None]
    res2 += (b ** 2).sum(1)[None, None]
    return soft_support(res2, allowed, inlier)


def _spans_reference(a, b, allowed, length_tol, max_hypotheses=4000, seed=0):
    """two_point_hypotheses' exact path as it was: every pair's span gathered and measured."""
    ci, cj = np.nonzero(allowed)
    p, q = np.triu_indices(len(ci), 1)
    ip, jp, iq, jq = ci[p], cj[p], ci[q], cj[q]
    ok = (ip != iq) & (jp != jq)
    ip, jp, iq, jq = ip[ok], jp[ok], iq[ok], jq[ok]
    va, vb = a[iq] - a[ip], b[jq] - b[jp]
    la, lb = np.linalg.norm(va, axis=1), np.linalg.norm(vb, axis=1)
    ok = (np.abs(la - lb) < length_tol + 0.05 * la) & (la > 2.0)
    ip, jp, iq, jq, va, vb = ip[ok], jp[ok], iq[ok], jq[ok], va[ok], vb[ok]
    if len(ip) > max_hypotheses:
        pick = np.random.default_rng(seed).choice(len(ip), max_hypotheses, replace=False)
        ip, jp, iq, jq, va, vb = ip[pick], jp[pick], iq[pick], jq[pick], va[pick], vb[pick]
    ang = np.arctan2(vb[:, 1], vb[:, 0]) - np.arctan2(va[:, 1], va[:, 0])
    c, s = np.cos(ang), np.sin(ang)
    rs = np.stack([np.stack([c, -s], 1), np.stack([s, c], 1)], 1)
    return rs, 0.5 * (b[jp] + b[jq]) - np.einsum("hij,hj->hi", rs, 0.5 * (a[ip] + a[iq]))


@pytest.mark.parametrize("seed", range(3))
def test_kabsch_gives_the_svd_formulas_numbers(seed):
    rng = np.random.default_rng(seed)
    reflections = 0
    for k in range(300):
        n = int(rng.integers(2, 19))
        a = rng.normal(0.0, 20.0, (n, 2))
        r_true, _ = _rotations(rng, 1)
        b = (a @ r_true[0].T + 3.0 + rng.normal(0.0, 0.3, (n, 2)) if k % 2
             else rng.normal(0.0, 20.0, (n, 2)))  # unrelated sets: reflections too
        idx = rng.permutation(n)  # fancy-indexed copies, as the refits pass them
        w = rng.random(n) if k % 3 == 0 else None
        r, t = kabsch_2d(a[idx], b[idx], w)
        r0, t0, d = _kabsch_reference(a[idx], b[idx], w)
        assert np.array_equal(r, r0) and np.array_equal(t, t0)
        reflections += d < 0
    assert 0 < reflections < 300  # both branches were taken


@pytest.mark.parametrize("seed", range(3))
def test_dense_support_is_the_einsum_layouts_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    for k in range(60):
        n, m = (int(x) for x in rng.integers(1, 19, 2))
        h = int(rng.integers(0, 300))
        a, b = rng.normal(0.0, 10.0, (n, 2)), rng.normal(0.0, 10.0, (m, 2))
        rs, ts = _rotations(rng, h)
        allowed = rng.random((n, m)) < 0.7
        weight = (rng.random((n, m)) if k % 3 == 1 else None if k % 3 == 0
                  else rng.random((h, n, m)) < 0.8)  # one per hypothesis, as the box gate's
        got = score_poses(a, b, allowed, rs, ts, 3.0, weight)
        assert np.array_equal(got, _support_reference(a, b, allowed, rs, ts, 3.0, weight))


@pytest.mark.parametrize("seed", range(3))
def test_two_point_spans_from_tables_are_those_of_each_pair(seed):
    rng = np.random.default_rng(seed)
    found = 0
    for k in range(80):
        n, m = (int(x) for x in rng.integers(2, 19, 2))
        a = rng.normal(0.0, 15.0, (n, 2))
        b = rng.normal(0.0, 15.0, (m, 2))
        b[:min(n, m)] = a[:min(n, m)] @ _rotations(rng, 1)[0][0].T + 4.0  # spans that agree
        allowed = rng.random((n, m)) < rng.uniform(0.2, 1.0)
        cap = 40 if k % 4 == 0 else 4000  # the random pick among too many
        got = two_point_hypotheses(a, b, allowed, 1.5, max_hypotheses=cap)
        want = _spans_reference(a, b, allowed, 1.5, max_hypotheses=cap)
        assert all(g.shape == w.shape and np.array_equal(g, w) for g, w in zip(got, want))
        found += len(got[0]) > 0
    assert found > 40


def test_gated_assignment_is_assigns():
    rng = np.random.default_rng(0)
    for _ in range(300):
        n, m = (int(x) for x in rng.integers(0, 12, 2))
        res = np.round(rng.uniform(0.0, 6.0, (n, m)), 1)  # ties, and values at the gate
        allowed = rng.random((n, m)) < 0.7
        i, j = _gated(res, allowed, 3.0)
        i0, j0 = assign(np.where(allowed, res, np.inf), 3.0)
        assert np.array_equal(i, i0) and np.array_equal(j, j0) and i.dtype == i0.dtype


def test_lengths_are_norms():
    v = np.random.default_rng(0).normal(0.0, 30.0, (5, 7, 2))
    assert np.array_equal(lengths(v), np.linalg.norm(v, axis=-1))
    assert np.array_equal(lengths(v, axis=1), np.linalg.norm(v, axis=1))


@pytest.mark.parametrize("seed", range(3))
def test_more_distinct_poses_than_a_block_of_first_assignments(seed):
    pair = make_pair(n_common=8, n_only_a=6, n_only_b=5, seed=seed)
    a, b = CoidNoGnssMatcher().planes(pair)
    allowed, inlier, k = class_mask(pair), DEFAULTS["inlier"], 40
    rs, ts = two_point_hypotheses(a, b, allowed, 1.5)
    top = np.argsort(-score_poses(a, b, allowed, rs, ts, inlier), kind="stable")[:16 * k]
    want = _reference(a, b, allowed, rs[top], ts[top], inlier, k, 1.0)
    assert len(want) > FIRST_BLOCK  # the blocks of first assignments were recomputed
    got = distinct_refits(a, b, allowed, rs[top], ts[top], inlier, k, 1.0)
    assert len(got) == len(want)
    for (r, t, n), (r0, t0, n0) in zip(got, want):
        assert n == n0 and np.array_equal(r, r0) and np.array_equal(t, t0)


@pytest.mark.parametrize("seed", range(4))
def test_refits_reusing_known_assignments_are_refits(seed):
    # every top pose refit afresh and through the shared table of known assignments, in order;
    # noise on b's side, so that refits take more than one assignment
    inlier, steps = DEFAULTS["inlier"], []
    for noise in (0.5, 1.0, 1.5, 2.0):
        pair, a, b, allowed = _scene(seed)
        b = b + np.random.default_rng(seed).normal(0.0, noise, b.shape)
        rs, ts = two_point_hypotheses(a, b, allowed, 1.5)
        known = {}
        for h in np.argsort(-score_poses(a, b, allowed, rs, ts, inlier), kind="stable")[:128]:
            first = _gated(_distances(a @ rs[h].T + ts[h], b), allowed, inlier)
            r, t, n, moved = _refit(a, b, allowed, rs[h], ts[h], inlier, first, known)
            r0, t0, n0, moved0 = _refit(a, b, allowed, rs[h], ts[h], inlier, first)
            moved0 = (a @ r0.T + t0).ravel() if moved0 is None else moved0
            assert n == n0 and np.array_equal(r, r0) and np.array_equal(t, t0)
            assert np.array_equal(moved, moved0)
        steps += [q[4] for q in known.values()]
    # refits that stopped two assignments after their first: their second was known too
    assert 2 in steps


def test_the_skip_tests_prefilter_changes_nothing():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n2, h = 2 * int(rng.integers(1, 19)), int(rng.integers(0, 130))
        many = rng.normal(0.0, 3.0, (n2, h))
        both = rng.normal(0.0, 3.0, (2, n2, 1))
        if h:  # near ones: a copy of a column, moved a little
            both[int(rng.integers(2)), :, 0] = many[:, int(rng.integers(h))] + rng.normal(
                0.0, 0.4, n2)
        want = (np.abs(many[None] - both).max(1) < 1.0).any(0)
        assert np.array_equal(_near_either(many, both, 1.0), want)


@pytest.mark.parametrize("method", ["coid", "coid-nognss"])
def test_one_pair_finishes_as_the_stacked_chunk(method):
    m = get_matcher(method)
    for seed in range(4):
        pair = make_pair(seed=seed, labels=lambda ids: np.where(ids % 3 == 0, 2, 0)
                         .astype(np.int16))
        p, extra = m.prepare(pair)  # one pair: finish computes the probabilities
        scorer = m.scorer_for(pair)
        app = m.appearance([pair])[0] if scorer.uses_appearance else (None, None)
        q = m.pose_stage(pair, *app, scorer)
        p0, extra0 = m.finish(q, m.stacked_probabilities([q])[0])
        assert np.array_equal(p, p0) and extra == extra0
