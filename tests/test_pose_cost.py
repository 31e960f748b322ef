"""The vectorised pose re-ranking gives what one hypothesis at a time gives."""

import numpy as np
import pytest

from coid.matchers.coid import DEFAULTS, CoidNoGnssMatcher
from coid.matchers.geometric import class_mask
from coid.matchers.pose_cues import CUES, hypothesis_cues
from coid.matchers.registration import (
    distinct_refits,
    refit,
    rigid_two_point_poses,
    score_poses,
    two_point_hypotheses,
)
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
