import numpy as np
import pytest

from coid.eval import metrics


def test_prf_hand_computed():
    # 3 retrieved, 2 correct, 4 true: P = 2/3, R = 1/2, F1 = 2PR/(P+R) = 4/7
    p, r, f = metrics.prf(2, 3, 4)
    assert p == pytest.approx(2 / 3)
    assert r == pytest.approx(0.5)
    assert f == pytest.approx(4 / 7)


def test_prf_nothing_retrieved_is_zero_not_nan():
    assert metrics.prf(0, 0, 5) == (0.0, 0.0, 0.0)


def test_pooled_differs_from_batch_average():
    counts = np.array([[1, 1, 1]] * 500 + [[0, 4, 4]] * 500)
    # pooled: 500 correct of 2500 retrieved and 2500 true
    assert metrics.pooled(counts) == pytest.approx((0.2, 0.2, 0.2))
    # per batch: batch 1 is perfect, batch 2 scores 0: mean 0.5
    assert metrics.batch_averaged(counts, 500) == pytest.approx((0.5, 0.5, 0.5))


def test_correct_flags():
    pred = np.array([[0, 1], [1, 0], [2, 2]])
    gt = np.array([[0, 1], [2, 2], [3, 3]])
    assert metrics.correct_flags(pred, gt).tolist() == [True, False, True]
    assert metrics.correct_flags(np.zeros((0, 2), int), gt).tolist() == []


def test_pr_curve_hand_computed():
    conf = np.array([0.9, 0.8, 0.7, 0.6])
    correct = np.array([True, False, True, True])
    p, r, ap = metrics.pr_curve(conf, correct, n_truth=5)
    assert p.tolist() == pytest.approx([1, 0.5, 2 / 3, 0.75])
    assert r.tolist() == pytest.approx([0.2, 0.2, 0.4, 0.6])
    # AP = 0.2 * 1 + 0 * 0.5 + 0.2 * 2/3 + 0.2 * 0.75
    assert ap == pytest.approx(0.2 + 0.2 * 2 / 3 + 0.15)


def test_ap_all_entries_hand_computed():
    scores = np.array([0.9, 0.8, 0.8, 0.1])
    labels = np.array([1, 0, 1, 0])
    # tie group {0.8} is taken together: precision 2/3 at recall 1
    assert metrics.average_precision_all_entries(scores, labels) == pytest.approx(
        0.5 * 1 + 0.5 * 2 / 3)


def test_bootstrap_over_runs_brackets_the_pooled_value():
    rng = np.random.default_rng(0)
    counts = np.stack([rng.integers(3, 6, 200), np.full(200, 6), np.full(200, 6)], 1)
    runs = np.repeat(np.arange(10).astype(str), 20)
    ci = metrics.bootstrap_runs(counts, runs, n_boot=300)
    f = metrics.pooled(counts)[2]
    assert ci["f1"][0] <= f <= ci["f1"][1]
    assert ci["f1"][1] - ci["f1"][0] < 0.2
    # a single run has one resample: no interval, said so (never a zero-width one)
    assert metrics.bootstrap_runs(counts, np.full(200, "x"), n_boot=50) is None
    assert metrics.interval_note(1) == "n/a (1 run)"
    assert "35 distinct resamples" in metrics.interval_note(4)
    assert metrics.interval_note(5) is None


def test_paired_f1_difference_interval():
    """The same answer twice differs by exactly 0 under every draw; an answer better in every
    run has an interval above 0."""
    runs = np.array([[8, 10, 10], [5, 9, 10], [7, 8, 10], [6, 10, 10]])
    assert metrics.bootstrap_f1_difference(np.stack([runs, runs]), 200) == (0.0, 0.0)
    better = runs + np.array([1, 1, 0])  # one more retrieved match, correct, in every run
    lo, hi = metrics.bootstrap_f1_difference(np.stack([runs, better]), 200)
    assert 0 < lo <= hi
