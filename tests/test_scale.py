"""Cost as the scene grows: the size guard, answers unchanged on fixed pairs by the O(n·m)
hypothesis code, bounded memory on a 300-object pair, and coid beyond its training range."""

from __future__ import annotations

import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "scripts"))

from matcher_outputs import METHODS, OUT, answers, fixed_pairs  # noqa: E402

from coid.matchers.registry import get_matcher  # noqa: E402
from coid.sim.crowd import crowd_pair  # noqa: E402

TRAINED = 18  # coid's MLP reads pairs up to this many objects a side (coid.TRAINED_OBJECTS)


@pytest.mark.parametrize("method", METHODS)
def test_answers_match_the_fixture_written_before_the_scaling_work(method):
    want = np.load(OUT)
    pairs = fixed_pairs()
    got = answers(method, pairs)
    for k, pair in enumerate(pairs):
        if method.startswith("coid") and max(len(pair.a), len(pair.b)) > TRAINED:
            continue  # out of coid's training range its rule changed on purpose (below)
        key = f"{method}/{k}"
        assert np.array_equal(got[key + "/pairs"], want[key + "/pairs"]), key
        assert np.array_equal(got[key + "/pose"], want[key + "/pose"]), key
        # BLAS may sum the appearance products in another order with other threads
        np.testing.assert_allclose(got[key + "/score"], want[key + "/score"], rtol=1e-5,
                                   atol=1e-6, err_msg=key)


def test_dense_and_nearest_support_agree_on_a_pair_under_the_dense_limit():
    from coid.matchers.geometric import class_mask
    from coid.matchers.registration import score_poses, two_point_hypotheses
    from coid.matchers.scale import nearest_support

    pair = crowd_pair(30, seed=4)
    a, b = pair.a.bev.astype(np.float64), pair.b.bev.astype(np.float64)
    allowed = class_mask(pair)
    rs, ts = two_point_hypotheses(a, b, allowed, 1.5, max_hypotheses=300)
    np.testing.assert_allclose(nearest_support(a, b, allowed, rs, ts, 3.0),
                               score_poses(a, b, allowed, rs, ts, 3.0), atol=1e-9)


def test_a_per_pose_weight_beyond_the_dense_limit_is_each_poses_own():
    """The box cues' gate gives one [n, m] weight per hypothesis; beyond ``DENSE_PAIRS``
    score_poses takes the nearest-partner path, which must read pose h's weight for pose h."""
    from coid.matchers.registration import score_poses, two_point_hypotheses

    pair = crowd_pair(70, seed=5)  # n·m above DENSE_PAIRS
    a, b = pair.a.bev.astype(np.float64), pair.b.bev.astype(np.float64)
    allowed = np.ones((len(a), len(b)), bool)
    rs, ts = two_point_hypotheses(a, b, allowed, 1.5, max_hypotheses=5)
    weight = np.random.default_rng(0).uniform(size=(len(rs), len(a), len(b))) > 0.3
    got = score_poses(a, b, allowed, rs, ts, 3.0, weight)
    each = [score_poses(a, b, allowed, rs[h:h + 1], ts[h:h + 1], 3.0, weight[h])[0]
            for h in range(len(rs))]
    np.testing.assert_allclose(got, each, atol=1e-12)


@pytest.mark.parametrize("method", ["gnss-consensus", "geometric-nognss", "coid",
                                    "coid-nognss"])
def test_memory_of_a_300_object_pair_stays_bounded(method):
    """Before, geometric-nognss enumerated (n·m)² pairs of candidates (4 TB of indices here)
    and gnss-consensus built hypotheses × n × m; now a few [n, m] arrays and a few blocks of
    ``BLOCK`` elements, whatever the hypotheses' count."""
    from coid.matchers.scale import BLOCK

    pair = crowd_pair(300, seed=2)
    matcher = get_matcher(method)
    tracemalloc.start()
    found = matcher.match(pair)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    n_m = len(pair.a) * len(pair.b)
    bound = 8 * (40 * n_m + 8 * BLOCK)  # float64: 40 [n, m] arrays and 8 blocks
    assert peak < bound, f"{method}: {peak / 2**20:.0f} MB of {bound / 2**20:.0f}"
    truth = {tuple(x) for x in pair.ground_truth().tolist()}
    hits = sum(tuple(x) in truth for x in found.pairs.tolist())
    assert hits >= 0.9 * len(truth), (method, hits, len(truth))


def test_coid_finds_what_gnss_consensus_finds_beyond_its_training_range():
    for n in (30, 200):
        pair = crowd_pair(n, seed=n)
        want = get_matcher("gnss-consensus").match(pair).pairs
        got = get_matcher("coid").match(pair).pairs
        assert {tuple(x) for x in got.tolist()} == {tuple(x) for x in want.tolist()}, n


def test_the_size_guard_refuses_a_larger_scene_in_one_line(tmp_path, capsys, monkeypatch):
    import json

    from coid.cli import main
    from coid.data.packed import observation_to_dict

    pair = crowd_pair(12, seed=0, features=False)
    for side, obs in (("a", pair.a), ("b", pair.b)):
        (tmp_path / f"{side}.json").write_text(json.dumps(observation_to_dict(obs)))
    monkeypatch.setenv("COID_MAX_OBJECTS", "10")
    assert main(["match", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "12 and 12 objects, more than 10" in err
    assert "COID_MAX_OBJECTS" in err
    monkeypatch.setenv("COID_MAX_OBJECTS", "12")
    assert main(["match", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 0


def test_ransac_draw_count():
    from coid.matchers.scale import needed_draws

    assert needed_draws(1.0, 2) == 1.0 and needed_draws(0.0, 1) == np.inf
    assert 0 < needed_draws(0.5, 1) < needed_draws(0.5, 2) < needed_draws(0.1, 2)
    # with 0.999 confidence and half the candidates true, 10 one-point draws suffice
    assert 9 < needed_draws(0.5, 1) < 10


def test_bench_single_and_objects_report_their_keys(capsys):
    import json

    from coid.cli import main

    assert main(["bench", "--method", "gnss-consensus", "--single", "--batch", "4",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["single"] and r["batch"] == 4
    # torch's threads are reported only where something in this process loaded torch
    assert (r["torch_threads"] is None) == ("torch" not in sys.modules)
    assert 0 < r["json_parse_ms_median"] and 0 < r["single_ms_median"] <= r["single_ms_p95"]
    assert r["gnss_pairs_per_s"] > 0 and r["floor_pairs_per_s"] is None
    assert main(["bench", "--objects", "6,30", "--method", "coid", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(x["method"], x["objects"]) for x in rows] == [
        ("gnss", 6), ("coid", 6), ("gnss", 30), ("coid", 30)]
    for x in rows:
        assert x["seconds"] > 0 and x["peak_rss_mb"] >= x["match_rss_mb"] >= 0
        assert x["ratio_to_gnss"] > 0 and 0 < x["true_matches"] <= x["matches"]
