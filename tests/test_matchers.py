import numpy as np
import pytest

from coid.data.types import DataError, Observation, Pair
from coid.matchers import assign, get_matcher
from conftest import make_pair


def as_set(m):
    return {tuple(p) for p in m.pairs.tolist()}


def truth(pair):
    return {tuple(p) for p in pair.ground_truth().tolist()}


def test_clipped_assignment_keeps_true_pairs_that_filter_after_loses():
    # a0-b0 is the true pair; a1 and b1 have no partner (a1-b1 is far). Unclipped Hungarian
    # must pair a1 with someone, so it swaps a0 onto b1: both retrieved pairs are wrong.
    cost = np.array([[0.5, 1.5], [1.2, 100.0]])
    clipped = set(zip(*[v.tolist() for v in assign(cost, 2.0, "clipped")]))
    after = set(zip(*[v.tolist() for v in assign(cost, 2.0, "filter-after")]))
    assert clipped == {(0, 0)}
    assert after == {(0, 1), (1, 0)}


def test_clipped_assignment_never_retrieves_over_the_gate():
    rng = np.random.default_rng(1)
    for _ in range(50):
        cost = rng.uniform(0, 5, (rng.integers(1, 9), rng.integers(1, 9)))
        r, c = assign(cost, 2.0)
        assert (cost[r, c] < 2.0).all()
        assert len(set(r)) == len(r) and len(set(c)) == len(c)


@pytest.mark.parametrize("seed", range(5))
def test_gnss_consensus_recovers_a_known_offset(seed):
    pair = make_pair(offset=(2.6, -1.9), seed=seed)
    m = get_matcher("gnss-consensus", threshold=1.0).match(pair)
    assert as_set(m) == truth(pair)
    t = m.extra["relative_pose"]["t"]
    assert t == pytest.approx([2.6, -1.9], abs=0.15)
    assert ((m.confidence > 0) & (m.confidence <= 1)).all()


def test_plain_gnss_fails_where_the_offset_exceeds_the_gate():
    pair = make_pair(offset=(2.6, -1.9), seed=0)
    m = get_matcher("gnss", threshold=1.0).match(pair)
    assert len(m.pairs) < len(truth(pair))
    m = get_matcher("gnss", threshold=4.0).match(make_pair(offset=(0.3, 0.2), seed=0))
    assert truth(make_pair(offset=(0.3, 0.2), seed=0)) <= as_set(m) | truth(make_pair(seed=0))


@pytest.mark.parametrize("seed", range(5))
def test_geometric_nognss_recovers_a_known_rotation_and_translation(seed):
    pair = make_pair(yaw_b=-70.0 + 30 * seed, t_b=(10.0, -3.0 * seed), seed=seed)
    m = get_matcher("geometric-nognss", threshold=1.0).match(pair)
    assert as_set(m) == truth(pair)
    # b's bird's-eye frame is a's rotated by yaw_b: the pose taking a to b rotates by -yaw_b
    yaw = m.extra["relative_pose"]["yaw_deg"]
    assert ((yaw + (-70.0 + 30 * seed)) + 180) % 360 - 180 == pytest.approx(0, abs=1.0)


def test_class_mismatch_is_forbidden():
    pair = make_pair(labels=lambda ids: np.where(ids % 2 == 0, 2, 0).astype(np.int16))
    pair.b.label = pair.b.label.copy()
    flip = np.flatnonzero(pair.b.object_id == 0)
    pair.b.label[flip] = 7  # the detector calls object 0 a truck on one side only
    m = get_matcher("gnss-consensus", threshold=1.0).match(pair)
    ia = int(np.flatnonzero(pair.a.object_id == 0)[0])
    assert ia not in m.pairs[:, 0]


@pytest.mark.parametrize("name", ["gnss", "hog", "gnss-consensus", "geometric-nognss"])
def test_empty_side_retrieves_nothing(name, pair):
    empty = Observation(features=np.zeros((0, 900), np.float16), pos=np.zeros((0, 3)),
                        pos_world=np.zeros((0, 3)), label=np.zeros(0, np.int16),
                        object_id=np.zeros(0, np.int64))
    for p in (Pair(pair.a, empty), Pair(empty, pair.b), Pair(empty, empty)):
        m = get_matcher(name).match(p)
        assert m.pairs.shape == (0, 2)
        assert m.scores.shape == (len(p.a), len(p.b))


def test_world_positions_required_by_gnss_methods(pair):
    pair.b.pos_world = None
    with pytest.raises(DataError, match="world positions"):
        get_matcher("gnss").match(pair)
    get_matcher("geometric-nognss").match(pair)  # needs none


def test_unknown_method():
    with pytest.raises(DataError, match="unknown method"):
        get_matcher("nope")
