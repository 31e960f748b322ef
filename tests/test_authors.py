"""The authors' formulae (gaopeng5/DMGM) against numbers worked out by hand: the GNSS prior W,
the Hungarian-then-mask order, the unbiased std, the row swap, the batch P/R/F1 and the θ sweep.
"""

from __future__ import annotations

import numpy as np
import pytest

from coid.cli import main
from coid.data.types import DataError, Matches, Observation, Pair
from coid.eval import metrics
from coid.eval.protocol import AUTHORS_SOURCE, evaluate_authors
from coid.matchers.base import Matcher
from coid.matchers.dmgm import decide, decide_authors, gnss_prior, row_std, swap_back
from conftest import CAD_DIR, need_cad

# row 0 peaks on column 0 but is the less certain row; row 1 nearly ties columns 0 and 1
Y = np.array([[0.6, 0.2, 0.2], [0.5, 0.45, 0.05]])


def test_row_std_unbiased_and_population():
    # row 0: squared deviations from 1/3 sum to 0.106667; row 1: 0.121667
    np.testing.assert_allclose(row_std(Y), [0.188562, 0.201384], atol=1e-6)  # / 3
    np.testing.assert_allclose(row_std(Y, ddof=1), [0.230940, 0.246644], atol=1e-6)  # / 2


def test_hungarian_then_mask_differs_from_mask_then_hungarian():
    # the paper's order: row 0 (0.1886 < 0.19) is removed first, row 1 then takes column 0
    np.testing.assert_array_equal(decide(Y, 0.19).pairs, [[1, 0]])
    # the authors': Hungarian on both rows (0.6 + 0.45 beats 0.5 + 0.2), then row 0
    # (unbiased 0.2309 < 0.24) is dropped and row 1 keeps column 1
    m = decide_authors(Y, 0.24)
    np.testing.assert_array_equal(m.pairs, [[1, 1]])
    np.testing.assert_allclose(m.confidence, [0.45])
    # population 0.2014 < 0.21 would drop row 1 too; the unbiased 0.2466 keeps it
    assert len(decide(Y, 0.21).pairs) == 0 and len(decide_authors(Y, 0.21).pairs) == 2


def test_gnss_prior_hand_worked():
    Yp = np.array([[0.6, 0.4], [0.7, 0.3]])
    p_a = np.array([[0.0, 0, 0], [4, 0, 0]])
    p_b = np.array([[1.0, 0, 0], [4, 0, 0.05]])  # a1-b1 is 0.05 m: the 0.1 m guard applies
    # 1/d rows: [1, 1/4.0003] -> [0.8, 0.2]; [1/3, 1/0.1] -> [1/31, 30/31]
    W = gnss_prior(Yp, p_a, p_b, eps=0.1)
    np.testing.assert_allclose(W, [[0.48, 0.08], [0.7 / 31, 0.3 * 30 / 31]], rtol=1e-4)
    # Y alone pairs crosswise (0.4 + 0.7 > 0.6 + 0.3); the prior straightens it
    np.testing.assert_array_equal(decide_authors(Yp, 0.0).pairs, [[0, 1], [1, 0]])
    m = decide_authors(Yp, 0.0, W)
    np.testing.assert_array_equal(m.pairs, [[0, 0], [1, 1]])
    np.testing.assert_allclose(m.confidence, [0.6, 0.3])  # confidence stays Y's


def test_swap_back_maps_indices_and_scores():
    m = Matches(np.array([[0, 2], [1, 0]]), np.array([0.9, 0.8]), np.arange(6.0).reshape(2, 3))
    back = swap_back(m)
    np.testing.assert_array_equal(back.pairs, [[2, 0], [0, 1]])
    assert back.scores.shape == (3, 2) and back.scores[2, 1] == m.scores[1, 2]


def test_matcher_swaps_when_a_has_more_objects():
    pytest.importorskip("torch_geometric")
    import torch
    from tiny_pairs import TINY_MODEL, tiny_pair

    from coid.matchers.dmgm import DmgmMatcher
    from coid.models.dmgm import DMGM, DmgmConfig

    torch.manual_seed(0)
    net = DMGM(DmgmConfig(**{**TINY_MODEL, "gnss": False}))
    m = DmgmMatcher(model=net).with_options(gnss_prior=False)
    pair = tiny_pair(4, extra_a=3, extra_b=0)  # a: 8 objects, b: 5
    prep = m.prepare(pair)
    assert prep.swapped and prep.Y.shape == (5, 8)  # rows: b, the graph with fewer objects
    flipped = m.prepare(Pair(pair.b, pair.a))
    assert not flipped.swapped
    np.testing.assert_allclose(prep.Y, flipped.Y, rtol=1e-5, atol=1e-7)
    got = m.decide(prep, 0.0)
    want = decide_authors(flipped.Y, 0.0).pairs[:, ::-1]
    np.testing.assert_array_equal(got.pairs, want)
    assert got.scores.shape == (8, 5) and len(got.pairs) == 5  # every row of b assigned
    paper = m.with_options(decision="paper").prepare(pair)
    assert not paper.swapped and paper.Y.shape == (8, 5)


def test_gnss_prior_refuses_pairs_without_world_positions():
    pytest.importorskip("torch_geometric")
    from dataclasses import replace

    from tiny_pairs import TINY_MODEL, tiny_pair

    from coid.matchers.dmgm import DmgmNoGnssMatcher
    from coid.models.dmgm import DMGM, DmgmConfig

    m = DmgmNoGnssMatcher(model=DMGM(DmgmConfig(**{**TINY_MODEL, "gnss": False})))
    pair = tiny_pair(1)
    bare = Pair(replace(pair.a, pos_world=None), replace(pair.b, pos_world=None))
    assert not m.needs_world and len(m.match(bare).pairs) >= 0
    with_prior = m.with_options(gnss_prior=True)
    assert with_prior.needs_world
    with pytest.raises(DataError, match="gnss_prior=true needs world positions"):
        with_prior.match(bare)


def test_batch_averaged_is_f1_of_the_mean_rates():
    # (correct, retrieved, truth) of three pairs; batches of two: (3, 5, 5) and (1, 1, 4)
    counts = np.array([[2, 4, 2], [1, 1, 3], [1, 1, 4]])
    p, r, f = metrics.batch_averaged(counts, 2)
    # P per batch 0.6 and 1.0, R 0.6 and 0.25: P̄ 0.8, R̄ 0.425, F1 = 0.68 / 1.225
    assert (p, r) == pytest.approx((0.8, 0.425))
    assert f == pytest.approx(0.68 / 1.225)  # 0.5551, where the mean of batch F1s is 0.5


def _obs(ids):
    n = len(ids)
    return Observation(features=np.zeros((n, 900), np.float16), pos=np.zeros((n, 3), np.float32),
                       object_id=np.array(ids))


class ListedMatcher(Matcher):
    """Fixed candidate matches with scores; a threshold keeps those scoring at least it."""

    name = "listed"
    threshold_name = "t"

    def prepare(self, pair):
        return pair.extra_candidates

    def decide(self, prepared, threshold):
        pairs, scores = prepared
        keep = scores >= threshold
        return Matches(pairs[keep], scores[keep], np.zeros((2, 2)))

    def grid(self):
        return np.array([0.0, 0.5, 0.7, 1.0])


def test_authors_sweep_on_the_report_pairs():
    a = Pair(_obs([1, 2]), _obs([1, 2]), 0, "001")  # truth (0, 0), (1, 1)
    b = Pair(_obs([3, 4]), _obs([4, 5]), 1, "001")  # truth (1, 0)
    a.extra_candidates = (np.array([[0, 0], [1, 1]]), np.array([0.9, 0.4]))
    b.extra_candidates = (np.array([[0, 1], [1, 0]]), np.array([0.6, 0.8]))
    # one batch: t = 0: 3 of 4 right, all 3 found: F1 6/7; t = 0.5: 2/3, 2/3; t = 0.7: 1, 2/3
    ev = evaluate_authors(ListedMatcher(), [a, b], show=False)
    s = ev.summary
    np.testing.assert_allclose(s["authors_grid_f1"], [6 / 7, 2 / 3, 0.8, 0.0])
    assert s["threshold"] == 0.0 and s["f1"] == pytest.approx(6 / 7)
    assert s["protocol"] == "authors" and s["threshold_source"] == AUTHORS_SOURCE
    # batches of one pair: t = 0: P (1 + 1/2) / 2, R 1; t = 0.7: P 1, R (1/2 + 1) / 2 -- a tie,
    # the first threshold wins
    s1 = evaluate_authors(ListedMatcher(), [a, b], batch=1, show=False).summary
    np.testing.assert_allclose(s1["authors_grid_f1"], [6 / 7, 0.75, 6 / 7, 0.0])
    assert s1["threshold"] == 0.0 and s1["pooled"]["f1"] == pytest.approx(6 / 7)


def test_authors_protocol_refuses_calibration_and_threshold(tiny_npz, capsys):
    for extra in (["--calibrate-runs", "002"], ["--threshold", "3"]):
        assert main(["evaluate", str(tiny_npz), "--method", "gnss", "--runs", "001",
                     "--protocol", "authors", *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--protocol authors" in err[0] and extra[0] in err[0]


def test_authors_protocol_json(tiny_npz, capsys):
    import json

    assert main(["evaluate", str(tiny_npz), "--method", "gnss", "--runs", "001",
                 "--protocol", "authors", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["protocol"] == "authors" and out["threshold_source"] == AUTHORS_SOURCE
    assert {"precision", "recall", "f1", "pooled"} <= set(out)


def test_dmgm_format_sample_end_to_end(tmp_path):
    """One pair of the authors' folder format through import-dmgm and dmgm (shipped weights)."""
    need_cad()
    pytest.importorskip("torch_geometric")
    from coid.data import load
    from coid.matchers import get_matcher

    out = tmp_path / "sample.npz"
    assert main(["import-dmgm", str(CAD_DIR / "dmgm-format-sample"), str(out)]) == 0
    pair = next(load(out).pairs())
    m = get_matcher("dmgm")
    res = m.match(pair, threshold=0.0)
    n, k = len(pair.a), len(pair.b)
    assert res.scores.shape == (n, k) and len(res.pairs) == min(n, k)  # θ 0 keeps every row
    assert len(set(res.pairs[:, 0])) == len(res.pairs) == len(set(res.pairs[:, 1]))
    prep = m.prepare(pair)
    assert prep.swapped == (n > k)
    rows, cols = (pair.b, pair.a) if prep.swapped else (pair.a, pair.b)
    d = np.linalg.norm(rows.pos_world[:, None].astype(float) - cols.pos_world[None], axis=-1)
    T = 1 / np.maximum(d, 0.1)
    np.testing.assert_allclose(prep.W, prep.Y * T / T.sum(1, keepdims=True), rtol=1e-5)
    ref = decide_authors(prep.Y, 0.0, prep.W)
    want = ref.pairs[:, ::-1] if prep.swapped else ref.pairs
    np.testing.assert_array_equal(np.sort(res.pairs, 0), np.sort(want, 0))
