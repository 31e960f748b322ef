"""coid-nognss's pose cues, their learned re-ranking, the ambiguity rule and the spread scales."""

import warnings

import numpy as np
import pytest

from coid.data.types import Observation, Pair
from coid.matchers.coid import DEFAULTS, CoidNoGnssMatcher
from coid.matchers.pose_cues import CUES, RANK_CUES, hypothesis_cues, rank_scores, shadowed
from coid.train.pose_rank import fit_ranker
from conftest import make_pair


def _obs(bev, labels):
    pos = np.stack([bev[:, 0], np.full(len(bev), 1.5), bev[:, 1]], 1).astype(np.float32)
    return Observation(features=np.zeros((len(bev), 0), np.float32), pos=pos,
                       label=np.asarray(labels, np.int16))


def test_the_other_vehicle_as_a_detection_supports_the_true_pose_only():
    # b drives 40 m ahead of a, facing it: b's camera sits at (0, 40) in a's frame, where a
    # detected a car; the flipped pose puts b's camera at (0, 0), where a saw nothing
    a = np.array([[0.0, 41.5], [-5.0, 20.0], [5.0, 20.0]])
    flip = -np.eye(2)
    b = (a[1:] - [0.0, 40.0]) @ flip.T  # the two covisible objects in b's frame
    pair = Pair(_obs(a, [2, 0, 0]), _obs(b, [0, 0]))
    allowed = pair.a.label[:, None] == pair.b.label[None]
    true = (flip, np.array([0.0, 40.0]) @ flip.T * -1)
    wrong = (np.eye(2), np.array([0.0, 0.0]))
    np.testing.assert_allclose(a[1:] @ true[0].T + true[1], b, atol=1e-9)
    cues = hypothesis_cues(pair, a, b, allowed, [(*true, 2), (*wrong, 0)], DEFAULTS)
    assert set(cues) == set(CUES)  # the inlier and scorer cues only where asked for
    # each camera lies in the other's view; only a's detections hold a car, 1.5 m from b's
    assert cues["veh_in_view"][0] == 2 and cues["veh_hit"][0] == 1
    assert cues["veh_dist"][0] == pytest.approx(1.5 + 20.0)  # no car near a's camera: 20 m
    assert cues["veh_hit"][1] == 0


def test_an_object_behind_a_nearer_one_is_in_its_shadow():
    p = np.array([[0.0, 30.0], [10.0, 30.0]])
    got = shadowed(p, np.array([[0.2, 10.0]]))
    assert got.tolist() == [True, False]
    assert not shadowed(p, np.array([[0.0, 40.0]])).any()  # farther: no shadow


def test_the_ranker_learns_the_cue_that_separates_right_from_wrong():
    rng = np.random.default_rng(0)
    groups, x, right = [], [], []
    for g in range(200):
        h = 4
        cue = rng.normal(0, 1, (h, 2))
        k = rng.integers(h)
        cue[k, 0] += 3.0  # the first cue marks the right hypothesis; the second is noise
        x.append(cue)
        right.append(np.arange(h) == k)
        groups.append(np.full(h, g))
    w = fit_ranker(np.concatenate(x), np.concatenate(right), np.concatenate(groups))
    assert w[0] > 0.5 and abs(w[1]) < 0.3 * w[0]


def _with_rank(weights):
    from coid.matchers.registry import shipped_weights

    with np.load(shipped_weights("coid", appearance=False)) as z:
        w = {k: z[k] for k in z.files}
    w["nognss_rank_cues"] = np.array(RANK_CUES)
    w["nognss_rank_w"] = np.array([weights.get(c, 0.0) for c in RANK_CUES])
    return w


def test_a_pair_whose_hypotheses_tie_is_ambiguous_and_keeps_fewer_matches():
    pair = make_pair(n_common=4, n_only_a=4, n_only_b=4, seed=3)
    # all weights 0: every hypothesis ties (the linear ranker alone: the blend reads the MLP too)
    tie = CoidNoGnssMatcher(checkpoint=_with_rank({}), hypotheses=8, prune_ambiguous=True,
                            ranker="linear")
    sure = CoidNoGnssMatcher(checkpoint=_with_rank({"first": 50.0}), hypotheses=8,
                             ranker="linear")
    p_tie, extra_tie = tie.prepare(pair)
    p_sure, extra_sure = sure.prepare(pair)
    assert "rank_probability" in extra_sure["relative_pose"]  # several hypotheses
    one = CoidNoGnssMatcher(checkpoint=_with_rank({}), hypotheses=1)
    assert "ambiguous" not in one.prepare(pair)[1]["relative_pose"]  # nothing re-ranked to flag
    assert CoidNoGnssMatcher().options["hypotheses"] == 8  # the default re-ranks
    assert extra_tie["relative_pose"]["ambiguous"] is True
    assert extra_sure["relative_pose"]["ambiguous"] is False
    assert extra_sure["relative_pose"]["rank_probability"] > 0.99
    assert (p_tie <= p_sure + 1e-12).all()  # the same first pose, then only the surer part
    assert rank_scores({"first": np.array([1.0, 0.0])}, {"first": 2.0}).tolist() == [2.0, 0.0]


def test_a_missing_vehicle_counts_against_a_pose_only_where_it_could_be_seen():
    # a pose puts b's camera 20 m ahead of a, in a's view, with no car detected there
    flip = -np.eye(2)
    t = np.array([0.0, 20.0])  # a's camera in b's frame (b faces a)
    a_empty = np.array([[-5.0, 10.0], [5.0, 10.0]])
    a_car = np.concatenate([a_empty, [[0.5, 21.0]]])  # a car where b's camera is
    a_behind = np.concatenate([a_empty, [[0.0, 12.0]]])  # a nearer pedestrian hides it
    for a, labels, hit, miss in ((a_empty, [0, 0], 0, 1), (a_car, [0, 0, 2], 1, 0),
                                 (a_behind, [0, 0, 0], 0, 0)):
        b = a_empty @ flip.T + t
        pair = Pair(_obs(a, labels), _obs(b, [0, 0]))
        allowed = pair.a.label[:, None] == pair.b.label[None]
        cues = hypothesis_cues(pair, a, b, allowed, [(flip, t, 2)], DEFAULTS)
        # a's camera, 20 m in front of b, is missing from b's detections every time
        assert cues["veh_hit"][0] == hit and cues["veh_miss"][0] == miss + 1
    assert "veh_in_view" not in RANK_CUES  # an encounter prior, not evidence (the model card)


def test_a_track_re_ranks_only_where_it_has_no_prior():
    from coid.matchers.coid import CoidNoGnssTrackMatcher
    from coid.matchers.geometric import class_mask

    pair = make_pair(n_common=4, n_only_a=4, n_only_b=4, seed=3)
    ck = _with_rank({"support": 1.0})
    for rerank, many_with_prior in ((False, False), (True, True)):
        m = CoidNoGnssTrackMatcher(checkpoint=ck, track_rerank=rerank, ranker="linear")
        a, b = m.planes(pair)
        allowed = class_mask(pair)
        fresh, p_fresh = m.ranked_poses(a, b, allowed, None, None, pair)
        assert len(fresh) > 1 and p_fresh is not None  # a track's start: re-ranked
        prior = fresh[0][:2]
        kept, p_kept = m.ranked_poses(a, b, allowed, None, prior, pair)
        assert (len(kept) > 1) == many_with_prior and (p_kept is not None) == many_with_prior


def test_the_inliers_appearance_and_the_scorer_tell_two_equal_supports_apart():
    # two hypotheses each align two of a's objects onto b's; the HOG cosine and the scorer
    # favour the first one's pairs
    from coid.matchers.pose_cues import inlier_cues, scorer_cues

    a = np.array([[0.0, 10.0], [4.0, 10.0], [0.0, 20.0], [4.0, 20.0]])
    b = a[:2].copy()
    allowed = np.ones((4, 2), bool)
    rs = np.stack([np.eye(2), np.eye(2)])
    ts = np.array([[0.0, 0.0], [0.0, -10.0]])  # the first maps a0, a1 onto b; the second a2, a3
    hog = np.array([[0.9, 0.1], [0.1, 0.9], [0.2, 0.1], [0.1, 0.2]])
    got = inlier_cues(a, b, allowed, rs, ts, 3.0, hog=hog)
    assert got["hog_inlier"][0] > got["hog_inlier"][1]
    assert got["rms"].tolist() == [0.0, 0.0] and got["tight"].tolist() == [2.0, 2.0]
    probs = {0: np.where(hog > 0.5, 0.9, 0.05), 1: np.full((4, 2), 0.3)}
    poses = [(rs[0], ts[0], 2), (rs[1], ts[1], 2)]
    sc = scorer_cues(poses, lambda r, t, n: probs[int(t[1] != 0)], p_min=0.5)
    assert sc["n_probable"].tolist() == [2.0, 0.0] and sc["gain"][0] > 0 == sc["gain"][1]


def test_the_mlp_ranker_learns_a_cue_that_matters_only_against_the_pairs_best():
    from coid.matchers.pose_cues import mlp_scores
    from coid.train.pose_rank import fit_mlp_ranker

    rng = np.random.default_rng(1)
    x, right, group = [], [], []
    for g in range(150):
        cue = rng.normal(0, 1, (5, 2))
        k = rng.integers(5)
        cue[k, 0] = cue[:, 0].max() + 1.0  # right: the pair's largest first cue, by a margin
        x.append(cue)
        right.append(np.arange(5) == k)
        group.append(np.full(5, g))
    x, right, group = np.concatenate(x), np.concatenate(right), np.concatenate(group)
    model = fit_mlp_ranker(x[:500], right[:500], group[:500], hidden=4)
    again = fit_mlp_ranker(x[:500], right[:500], group[:500], hidden=4)
    assert all(np.array_equal(model[k], again[k]) for k in model)  # seeded: reproducible
    s = mlp_scores(model, x[500:], group[500:])
    top = [np.flatnonzero(group[500:] == g)[np.argmax(s[group[500:] == g])]
           for g in np.unique(group[500:])]
    assert right[500:][top].mean() > 0.9  # held-out pairs


def test_the_road_grid_cues_measure_the_relative_yaw_against_multiples_of_90_degrees():
    pair = make_pair(n_common=4, n_only_a=2, n_only_b=2, seed=5)
    m = CoidNoGnssMatcher(hypotheses=8)
    a, b = m.planes(pair)
    allowed = np.ones((len(a), len(b)), bool)
    rot = [np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]])
           for y in np.radians([90.0, 45.0, -183.0])]
    cues = hypothesis_cues(pair, a, b, allowed, [(r, np.zeros(2), 0) for r in rot], m.options)
    np.testing.assert_allclose(cues["grid_dev"], [0.0, 45.0, 3.0], atol=1e-9)
    assert cues["off_grid"].tolist() == [0.0, 1.0, 0.0]


def test_an_mlp_ranker_in_the_weights_file_ranks_and_the_grid_prior_can_be_dropped():
    from coid.matchers.pose_cues import Ranker

    names = ("support", "grid_dev")
    # an MLP whose linear part alone reads: + support, - 10 per degree off the grid
    mlp = {"mu": np.zeros(4), "sd": np.ones(4), "w": np.array([1.0, -10.0, 0.0, 0.0]),
           "W": np.zeros((2, 4)), "c": np.zeros(2), "v": np.zeros(2)}
    w = _with_rank({})  # the linear ranker's weights all 0: it would keep the support's order
    w["nognss_rank_mlp_cues"] = np.array(names)
    w.update({f"nognss_rank_mlp_{k}": v for k, v in mlp.items()})
    rank = Ranker.of(w, "nognss_", "mlp")
    assert rank.names == names and rank.linear is None
    got = rank.scores({"support": np.array([3.0, 2.0]), "grid_dev": np.array([30.0, 0.0])})
    assert got[1] > got[0]  # the grid outweighs one inlier
    pair = make_pair(n_common=4, n_only_a=4, n_only_b=4, seed=3)
    with_grid = CoidNoGnssMatcher(checkpoint=w, ranker="mlp")
    without = CoidNoGnssMatcher(checkpoint=w, ranker="mlp", grid_prior=False)
    # the defaults (the model card, issue 15h): both blend the two rankers
    assert CoidNoGnssMatcher().options["ranker"] == "blend"
    assert CoidNoGnssMatcher().options["ranker_mlp_share"] == 0.95
    from coid.matchers.coid import CoidNoGnssTrackMatcher
    track = CoidNoGnssTrackMatcher()
    assert track.options["ranker"] == "blend" and track.options["track_rerank"]
    assert track.options["ranker_mlp_share"] == 0.9
    a, b = with_grid.planes(pair)
    allowed = np.ones((len(a), len(b)), bool)
    poses, _ = without.ranked_poses(a, b, allowed, None, None, pair)
    support = [hypothesis_cues(pair, a, b, allowed, [q], without.options)["support"][0]
               for q in poses]
    assert support == sorted(support, reverse=True)  # without the grid: support alone ranks
    ranked, _ = with_grid.ranked_poses(a, b, allowed, None, None, pair)
    yaw = np.degrees([np.arctan2(q[0][1, 0], q[0][0, 0]) for q in ranked])
    dev = np.abs(yaw - 90 * np.round(yaw / 90))
    assert dev[0] == dev.min()  # with it, the hypothesis nearest the grid first


def test_the_blend_scores_the_two_rankers_shares_and_falls_back_to_the_one_a_file_holds():
    from coid.matchers.pose_cues import Ranker

    names = ("support", "grid_dev")
    mlp = {"mu": np.zeros(4), "sd": np.ones(4), "w": np.array([0.0, -1.0, 0.0, 0.0]),
           "W": np.zeros((2, 4)), "c": np.zeros(2), "v": np.zeros(2)}
    w = _with_rank({"support": 2.0})
    w["nognss_rank_mlp_cues"] = np.array(names)
    w.update({f"nognss_rank_mlp_{k}": v for k, v in mlp.items()})
    cues = {c: np.array([3.0, 2.0]) for c in RANK_CUES}
    cues["grid_dev"] = np.array([8.0, 0.0])
    m = CoidNoGnssMatcher(checkpoint=w, ranker="blend", ranker_mlp_share=0.75)
    blend = m.ranker_of(m.scorer)
    lin, net = Ranker.of(w, "nognss_"), Ranker.of(w, "nognss_", "mlp")
    np.testing.assert_allclose(blend.scores(cues),
                               0.25 * lin.scores(cues) + 0.75 * net.scores(cues), rtol=1e-12)
    assert set(blend.names) == {*RANK_CUES, "grid_dev"}  # the cues either reads
    only_linear = CoidNoGnssMatcher(checkpoint=_with_rank({"support": 2.0}))
    only_linear.scorer.rank_mlp = None  # a file from before the MLP ranker
    with pytest.warns(UserWarning, match="no mlp pose ranker .*ranked by the other one"):
        assert only_linear.ranker_of(only_linear.scorer) is only_linear.scorer.rank
    with pytest.warns(UserWarning, match="no mlp pose ranker .*support and visibility"):
        assert only_linear.with_options(ranker="mlp").ranker_of(only_linear.scorer) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the ranker the file holds: no warning
        assert only_linear.with_options(ranker="linear").ranker_of(only_linear.scorer) \
            is only_linear.scorer.rank


def test_simulated_rank_pairs_train_the_rankers_as_more_training_pairs_would():
    from coid.train.coid_fit import fit_rank

    pairs = [make_pair(n_common=4, n_only_a=3, n_only_b=3, seed=s) for s in range(6)]
    w = _with_rank({})
    apart, joined = dict(w), dict(w)
    fit_rank(apart, pairs[:4], show=False, rank_pairs=pairs[4:])
    fit_rank(joined, pairs, show=False)
    for k in [k for k in joined if k.startswith("nognss_rank_")]:
        np.testing.assert_array_equal(apart[k], joined[k])


def test_one_pairs_relative_cues_are_the_grouped_ones():
    """The matcher's one-pair path of ``relative_cues`` (no grouping) gives the grouped numbers
    bit for bit, and so the MLP ranker's scores."""
    from coid.matchers.pose_cues import mlp_scores, relative_cues

    rng = np.random.default_rng(3)
    x = rng.normal(size=(8, 5))
    group = np.zeros(8, np.int64)
    assert np.array_equal(relative_cues(x), relative_cues(x, group))
    model = {"mu": rng.normal(size=10), "sd": rng.uniform(0.5, 2, 10), "w": rng.normal(size=10),
             "W": rng.normal(size=(4, 10)), "c": rng.normal(size=4), "v": rng.normal(size=4)}
    assert np.array_equal(mlp_scores(model, x), mlp_scores(model, x, group))
    two = np.concatenate([x, x + 1.0])
    assert not np.array_equal(relative_cues(two), relative_cues(two, np.repeat([0, 1], 8)))
