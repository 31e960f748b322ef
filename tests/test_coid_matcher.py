"""coid's own matcher (shipped weights): pose recovery, one-to-one answers, pose uncertainty."""

import numpy as np
import pytest

from coid.matchers import get_matcher
from coid.matchers.registry import shipped_weights
from conftest import make_pair

pytestmark = pytest.mark.skipif(not shipped_weights("coid").exists(),
                                reason="no shipped coid weights")


def one_to_one(m):
    return len(set(m.pairs[:, 0])) == len(m.pairs) and len(set(m.pairs[:, 1])) == len(m.pairs)


def lookalike_pair(seed, **kw):
    """Outliers on both sides, and every feature the same: appearance cannot help."""
    pair = make_pair(n_common=7, n_only_a=4, n_only_b=4, seed=seed, **kw)
    pair.a.features[:] = pair.a.features[0]
    pair.b.features[:] = pair.a.features[0]
    return pair


@pytest.mark.parametrize("seed", range(4))
def test_coid_recovers_a_known_correction(seed):
    pair = lookalike_pair(seed, offset=(2.2, -1.7), noise=0.2)
    m = get_matcher("coid").match(pair)
    truth = {tuple(p) for p in pair.ground_truth().tolist()}
    got = {tuple(p) for p in m.pairs.tolist()}
    assert len(got & truth) >= len(truth) - 1 and len(got - truth) <= 1
    pose = m.extra["relative_pose"]
    assert pose["t"] == pytest.approx([2.2, -1.7], abs=0.3)
    # 0.2 m of noise on 7 pairs, times the factors calibrated on simulated errors (about 4)
    assert len(pose["t_std"]) == 2 and all(0 < s < 1.0 for s in pose["t_std"])
    assert one_to_one(m) and ((m.confidence > 0) & (m.confidence <= 1)).all()


@pytest.mark.parametrize("seed", range(4))
def test_coid_nognss_recovers_a_known_rotation_and_translation(seed):
    yaw = -120.0 + 60 * seed
    pair = lookalike_pair(seed, yaw_b=yaw, t_b=(6.0, 12.0 - 4 * seed))
    pair.a.pos_world = pair.b.pos_world = None  # no GNSS at all
    m = get_matcher("coid-nognss").match(pair)
    truth = {tuple(p) for p in pair.ground_truth().tolist()}
    got = {tuple(p) for p in m.pairs.tolist()}
    assert len(got & truth) >= len(truth) - 1 and len(got - truth) <= 1
    # b's bird's-eye frame is a's rotated by yaw: the pose taking a onto b rotates by -yaw
    est = m.extra["relative_pose"]["yaw_deg"]
    # one look-alike outlier may enter the weighted refit: a few degrees, not a wrong pose
    assert ((est + yaw) + 180) % 360 - 180 == pytest.approx(0, abs=4.0)
    assert one_to_one(m)


def test_never_two_matches_for_one_object():
    rng = np.random.default_rng(0)
    for seed in range(20):
        pair = make_pair(n_common=int(rng.integers(0, 8)), n_only_a=int(rng.integers(0, 5)),
                         n_only_b=int(rng.integers(0, 5)), seed=seed, noise=1.0)
        for name in ("coid", "coid-nognss"):
            m = get_matcher(name).match(pair)
            assert one_to_one(m), (name, seed)


def test_a_prior_pose_settles_a_symmetric_tie_and_yields_to_clear_support():
    from coid.matchers.registration import rigid_two_point

    a = np.array([[-4.0, 20.0], [4.0, 20.0]])
    b = a.copy()  # identity, or the half-turn about (0, 20) that swaps the two: a tie
    allowed = np.ones((2, 2), bool)
    flip = (-np.eye(2), np.array([0.0, 40.0]))
    for prior in ((np.eye(2), np.zeros(2)), flip):
        r, t, _ = rigid_two_point(a, b, allowed, 3.0, prior=prior)
        np.testing.assert_allclose(a @ r.T + t, a @ prior[0].T + prior[1], atol=1e-6)
    # five objects in general position: the true pose has far more support than the prior's
    rng = np.random.default_rng(3)
    a5 = rng.uniform([-20, 5], [20, 45], (5, 2))
    r, t, n_in = rigid_two_point(a5, a5, np.ones((5, 5), bool), 3.0, prior=flip)
    assert n_in == 5 and np.allclose(r, np.eye(2), atol=1e-6)


def sequence_pair(frame, seed=5, run="007"):
    """One frame of a run: a fixed relative pose, look-alike objects, no GNSS."""
    pair = lookalike_pair(seed, yaw_b=90.0, t_b=(5.0, 15.0))
    pair.a.pos_world = pair.b.pos_world = None
    pair.run, pair.frame = run, f"{frame:04d}"
    return pair


def test_tracking_carries_the_pose_of_earlier_frames_within_a_run_only():
    m = get_matcher("coid-nognss-track")
    first = m.prepare(sequence_pair(10))[1]["relative_pose"]
    assert ((first["yaw_deg"] + 90) + 180) % 360 - 180 == pytest.approx(0, abs=4)
    r, t = m.prior(sequence_pair(12))  # gap 2 frames: the last estimate
    assert np.degrees(np.arctan2(r[1, 0], r[0, 0])) == pytest.approx(first["yaw_deg"])
    assert m.prior(sequence_pair(30)) is None  # gap too long
    assert m.prior(sequence_pair(11, run="008")) is None  # another run
    plain = get_matcher("coid-nognss")  # the untracked matcher never carries anything
    plain.prepare(sequence_pair(10))
    assert plain.prior(sequence_pair(11)) is None


def test_float16_conversion_is_exact():
    from coid.matchers.scorer import as_float32

    every = np.arange(65536, dtype=np.uint16).view(np.float16).reshape(256, 256)
    got, want = as_float32(every), every.astype(np.float32)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want)  # NaNs compare equal here, subnormals included


@pytest.mark.parametrize("lone, want_flip", [((-20.0, 25.0), False), ((20.0, 15.0), True)])
def test_visibility_settles_a_tie_toward_the_pose_that_explains_what_b_sees(lone, want_flip):
    """Two matched objects support the identity and the half-turn about (0, 20) equally; a's third
    object lands in b's view with no partner under one of them (b would have seen it) and out of
    b's range under the other, which is then the answer."""
    from coid.matchers.views import unexplained_in_view

    a = np.array([[-4.0, 20.0], [4.0, 20.0], lone])
    b = a[:2].copy()
    allowed = np.ones((3, 2), bool)
    flip = (-np.eye(2), np.array([0.0, 40.0]))
    counts = [unexplained_in_view(a, b, allowed, r, t, 3.0, 120.0, 30.0)
              for r, t in ((np.eye(2), np.zeros(2)), flip)]
    assert sorted(counts) == [0, 1] and counts[1] == (0 if want_flip else 1)
    m = get_matcher("coid-nognss")
    r, t, _ = m.pose_hypotheses(a, b, allowed, np.zeros((3, 2)), None, 8)[0]
    want = flip if want_flip else (np.eye(2), np.zeros(2))
    np.testing.assert_allclose(a[:2] @ r.T + t, a[:2] @ want[0].T + want[1], atol=1e-6)


def test_distinct_pose_hypotheses_start_with_the_single_best():
    from coid.matchers.registration import rigid_two_point, rigid_two_point_poses

    rng = np.random.default_rng(1)
    a = rng.uniform([-20, 5], [20, 45], (7, 2))
    b = np.concatenate([a[:4], rng.uniform([-20, 5], [20, 45], (3, 2))])
    allowed = np.ones((7, 7), bool)
    poses = rigid_two_point_poses(a, b, allowed, 3.0, k=5)
    best = rigid_two_point(a, b, allowed, 3.0)
    assert 1 < len(poses) <= 5
    np.testing.assert_allclose(poses[0][0], best[0])
    np.testing.assert_allclose(poses[0][1], best[1])
    moved = [a @ r.T + t for r, t, _ in poses]
    assert all(np.abs(moved[i] - moved[j]).max() >= 1.0
               for i in range(len(moved)) for j in range(i))


def test_pose_errors_counts_a_pose_off_by_more_than_the_tolerance():
    from coid.eval.pose import breakdown, pose_error
    from coid.eval.protocol import evaluate

    pair = lookalike_pair(2, yaw_b=90.0, t_b=(5.0, 15.0))
    pair.a.pos_world = pair.b.pos_world = None
    m = get_matcher("coid-nognss")
    pose = m.prepare(pair)[1]["relative_pose"]
    assert pose_error(pair, pose).rte_m < 0.5
    shifted = dict(pose, t=[pose["t"][0] + 4.0, pose["t"][1]])
    assert pose_error(pair, shifted).rte_m == pytest.approx(4.0, abs=0.5)
    outcomes = evaluate(m, [pair], n_boot=0, show=False).outcomes
    counts = breakdown(outcomes, "run", tol=3.0)
    assert counts["all"]["pairs"] == 1 and counts["all"]["wrong"] == 0
    assert counts["all"]["true_yaw_deg"] == pytest.approx(90.0, abs=3.0)


def test_padded_features_of_many_pairs_equal_each_pair_alone():
    """The chunk's features, padded to one n and m, are bit for bit each pair's own: sizes
    from 1 (no other partner: the margin's cap) to 7, capped residuals among them."""
    from coid.matchers.scorer import FEATURES, candidate_features, padded_features

    rng = np.random.default_rng(4)
    items = []
    for n, m in [(1, 1), (1, 5), (6, 1), (7, 4), (3, 7), (2, 2)]:
        res = rng.uniform(0, 12, (n, m))
        res[0, 0] = 5e3  # beyond the cap
        items.append((res, rng.random((n, m)).astype(np.float32),
                      rng.random((n, m)).astype(np.float32),
                      rng.choice([0, 2, 5, 7], n).astype(np.int16),
                      rng.choice([0, 2, 5, 7], m).astype(np.int16),
                      rng.uniform(5, 60, n).astype(np.float32),
                      rng.uniform(5, 60, m).astype(np.float32), int(rng.integers(0, 9))))
    for got, it in zip(padded_features(items), items, strict=True):
        want = candidate_features(*it)
        assert got.shape == want.shape == (*it[0].shape, len(FEATURES))
        np.testing.assert_array_equal(got, want)
