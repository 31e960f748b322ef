"""With GNSS, several corrections and the one chosen by the assignment's log-odds."""

import numpy as np

from coid.matchers.gnss_pose import assignment_gain, best_by_assignment, translation_hypotheses
from coid.matchers.registration import translation_consensus


def grid_scene(seed=0):
    """A row of objects 4 m apart seen twice, shifted by 1.3 m: shifts of 1.3 - 4 m also fit."""
    rng = np.random.default_rng(seed)
    a = np.stack([np.arange(6) * 4.0, np.zeros(6)], 1) + rng.normal(0, 0.05, (6, 2))
    b = a[:5] + np.array([1.3, 0.0]) + rng.normal(0, 0.05, (5, 2))
    return a, b, np.ones((6, 5), bool)


def test_the_first_hypothesis_is_the_consensus_and_the_rest_are_distinct():
    a, b, allowed = grid_scene()
    poses = translation_hypotheses(a, b, allowed, 8.0, 3.0, 6.0, k=4)
    r0, t0, n0 = translation_consensus(a, b, allowed, 8.0, 3.0, 6.0)
    assert np.allclose(poses[0][1], t0) and poses[0][2] == n0
    assert 2 <= len(poses) <= 4
    ts = np.array([q[1] for q in poses])
    gaps = np.linalg.norm(ts[:, None] - ts[None], axis=2) + np.eye(len(ts)) * 99
    assert gaps.min() >= 1.0
    (one,) = translation_hypotheses(a, b, allowed, 8.0, 3.0, 6.0, k=1)
    assert np.allclose(one[1], t0)


def test_the_assignment_with_the_most_log_odds_wins():
    p_sure = np.array([[0.95, 0.01], [0.01, 0.95]])
    p_vague = np.array([[0.6, 0.01], [0.01, 0.6]])
    assert assignment_gain(p_sure, 0.35) > assignment_gain(p_vague, 0.35) > 0
    assert assignment_gain(np.full((2, 2), 0.1), 0.35) == 0.0  # nothing beyond p_min
    poses = [(np.eye(2), np.zeros(2), 2), (np.eye(2), np.ones(2), 2)]
    table = {0.0: p_vague, 1.0: p_sure}
    h, p = best_by_assignment(poses, lambda r, t, n: table[float(t[0])], 0.35)
    assert h == 1 and p is p_sure
    h, _ = best_by_assignment(poses, lambda r, t, n: p_sure, 0.35)
    assert h == 0  # a tie keeps the support's choice
