"""coid's issue-15 options: per-class thresholds, the view feature's input, the view gate."""

import numpy as np
import pytest

from coid.matchers import get_matcher
from coid.matchers.coid import class_shifted
from coid.matchers.registry import shipped_weights
from coid.matchers.scorer import candidate_features
from conftest import make_pair


def test_a_class_threshold_acts_through_the_one_threshold():
    p = np.array([[0.6, 0.2], [0.6, 0.2]])
    labels = np.array([0, 2])  # person, car
    q = class_shifted(p, labels, {"person": 0.6}, 0.35)
    assert q[0, 0] == pytest.approx(0.35)  # at the person threshold: at the one threshold
    assert np.allclose(q[1], p[1])  # cars keep theirs
    assert q[0, 1] < p[0, 1]


def test_view_out_is_read_only_where_named():
    n, m = 2, 3
    res = np.ones((n, m))
    base = dict(s_app=None, hog_cos=None, label_a=np.zeros(n), label_b=np.zeros(m),
                range_a=np.ones(n), range_b=np.ones(m), n_inliers=2)
    view = np.full((n, m), 15.0)
    got = candidate_features(res, **base, names=("residual", "view_out"), view_out=view)
    assert got.shape == (n, m, 2) and np.allclose(got[..., 1], 0.5)
    assert candidate_features(res, **base, names=("residual",)).shape == (n, m, 1)


@pytest.mark.skipif(not shipped_weights("coid").exists(), reason="no shipped coid weights")
def test_a_wide_view_gate_changes_nothing_and_a_closed_one_removes_all():
    pair = make_pair(noise=0.05)
    plain = get_matcher("coid").match(pair)
    wide = get_matcher("coid", view_gate=True, view_margin_deg=120.0).match(pair)
    assert plain.pairs.tolist() == wide.pairs.tolist()
    closed = get_matcher("coid", view_gate=True, fov_deg=0.0, view_margin_deg=0.0).match(pair)
    assert len(closed.pairs) == 0


def _view_out_weights(rng) -> dict:
    """The shipped geometry-only weights with ``view_out`` as one more input (random weights on
    it): a checkpoint that reads the optional feature, as ``--add-feature view_out`` writes."""
    w = dict(np.load(shipped_weights("coid", appearance=False), allow_pickle=True))
    for v in ("gnss", "nognss"):
        w[f"{v}_features"] = np.append(w[f"{v}_features"], "view_out")
        w[f"{v}_feat_mu"] = np.append(w[f"{v}_feat_mu"], 0.0)
        w[f"{v}_feat_sd"] = np.append(w[f"{v}_feat_sd"], 1.0)
        w[f"{v}_w0"] = np.vstack([w[f"{v}_w0"], rng.normal(0, 1, (1, w[f"{v}_w0"].shape[1]))])
    return w


@pytest.mark.skipif(not shipped_weights("coid").exists(), reason="no shipped coid weights")
@pytest.mark.parametrize("name,options,view_out", [
    ("coid", {}, False), ("coid", {}, True), ("coid-nognss", {}, True),
    ("coid", {"gnss_hypotheses": 3}, False), ("coid", {"gnss_hypotheses": 3}, True),
    ("coid-nognss", {"prune_ambiguous": True, "view_gate": True}, False)])
def test_a_batch_prepares_each_pair_as_it_is_prepared_alone(name, options, view_out):
    pairs = [make_pair(noise=0.05, seed=s, n_only_b=s % 3) for s in range(5)]
    ck = _view_out_weights(np.random.default_rng(0)) if view_out else None
    m = get_matcher(name, checkpoint=ck, **options)
    many = m.prepare_many(pairs)
    for pair, (p_many, extra_many) in zip(pairs, many):
        p_one, extra_one = m.with_options().prepare(pair)
        # the MLP run on more rows at once may round its float32 sums otherwise, no more
        np.testing.assert_allclose(p_many, p_one, rtol=0, atol=1e-6)
        assert extra_many["relative_pose"]["t"] == pytest.approx(extra_one["relative_pose"]["t"])
        assert m.decide((p_many, extra_many), m.threshold_for(pair)).pairs.tolist() == \
            m.decide((p_one, extra_one), m.threshold_for(pair)).pairs.tolist()
