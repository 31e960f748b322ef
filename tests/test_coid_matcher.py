"""coid's own matcher (shipped weights): pose recovery, one-to-one answers, pose uncertainty."""

import numpy as np
import pytest

from coid.match import get_matcher
from coid.match.coid import CoidMatcher
from conftest import make_pair

pytestmark = pytest.mark.skipif(not CoidMatcher.available(), reason="no shipped coid weights")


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
    assert 0 < pose["t_std"] < 0.5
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
