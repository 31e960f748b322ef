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
