"""coid-nognss-track's prior as learned cues (option pose_prior "learned", issue 15j): the cues,
the track ranker reading them, the confidence carried from frame to frame, and its fit."""

import warnings

import numpy as np
import pytest

from coid.matchers.coid import CoidNoGnssTrackMatcher
from coid.matchers.geometric import class_mask
from coid.matchers.pose_cues import PRIOR_CUES, RANK_CUES, prior_cues
from coid.matchers.registration import prior_bonus
from conftest import make_pair


def _rot(deg):
    y = np.radians(deg)
    return np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]])


def _weights(track=None):
    """The shipped geometry-only weights, a support-only linear ranker, and a track ranker
    {cue: weight} where given."""
    from coid.matchers.registry import shipped_weights

    with np.load(shipped_weights("coid", appearance=False)) as z:
        w = {k: z[k] for k in z.files}
    w["nognss_rank_cues"] = np.array(RANK_CUES)
    w["nognss_rank_w"] = np.array([1.0 if c == "support" else 0.0 for c in RANK_CUES])
    if track is not None:
        w["nognss_track_rank_cues"] = np.array(list(track))
        w["nognss_track_rank_w"] = np.array(list(track.values()))
    return w


def _sequence(n, run="001"):
    pairs = []
    for k in range(n):
        p = make_pair(n_common=4, n_only_a=4, n_only_b=4, seed=k)
        p.run, p.frame, p.pair_id = run, f"{k:04d}", k
        pairs.append(p)
    return pairs


def test_the_prior_cues_measure_each_pose_against_the_prior():
    a = np.array([[0.0, 10.0], [5.0, 20.0], [-5.0, 15.0]])
    prior = (_rot(30.0), np.array([1.0, 2.0]))
    rs = np.stack([prior[0], prior[0], _rot(40.0)])
    ts = np.stack([prior[1], prior[1] + [3.0, 0.0], prior[1]])
    got = prior_cues(a, rs, ts, prior, sigma=3.0, confidence=0.5)
    assert got["prior_dist"][:2] == pytest.approx([0.0, 3.0])
    assert got["prior_kernel"][:2] == pytest.approx([1.0, np.exp(-0.5)])
    assert got["prior_dyaw"] == pytest.approx([0.0, 0.0, 10.0])
    np.testing.assert_array_equal(got["prior_nearest"], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(got["prior_kernel_conf"], 0.5 * got["prior_kernel"])
    # the kernel is the fixed bonus's at weight 1
    np.testing.assert_allclose(got["prior_kernel"], prior_bonus(a, rs, ts, prior, 1.0, 3.0))
    assert set(got) | {"rank_score"} == set(PRIOR_CUES)


def test_a_track_ranker_of_score_plus_w_times_kernel_ranks_as_the_fixed_bonus_w():
    pair = make_pair(n_common=4, n_only_a=4, n_only_b=4, seed=3)
    w = _weights({"rank_score": 1.0, "prior_kernel": 4.0})
    bonus = CoidNoGnssTrackMatcher(checkpoint=w, ranker="linear", pose_prior_weight=4.0)
    learned = bonus.with_options(pose_prior="learned")
    a, b = bonus.planes(pair)
    allowed = class_mask(pair)
    fresh, _ = bonus.ranked_poses(a, b, allowed, None, None, pair)
    prior = fresh[1][:2]  # a prior that disagrees with the support's first
    got = [m.ranked_poses(a, b, allowed, None, prior, pair) for m in (bonus, learned)]
    assert len(got[0][0]) > 1
    for (pb, rb), (pl, rl) in zip([got[0]], [got[1]]):
        np.testing.assert_allclose(rl, rb, rtol=1e-12)
        assert all(np.allclose(x[1], y[1]) for x, y in zip(pb, pl))
    # weights without a track ranker: the fixed bonus, and a warning that says so
    plain = CoidNoGnssTrackMatcher(checkpoint=_weights(), ranker="linear",
                                   pose_prior_weight=4.0, pose_prior="learned")
    with pytest.warns(UserWarning, match="no track ranker"):
        _, r_plain = plain.ranked_poses(a, b, allowed, None, prior, pair)
    np.testing.assert_allclose(r_plain, got[0][1], rtol=1e-12)
    assert CoidNoGnssTrackMatcher().options["pose_prior"] == "bonus"  # lost out of fold


def test_the_track_carries_its_last_answers_ranking_probability_as_the_confidence():
    seq = _sequence(3)
    m = CoidNoGnssTrackMatcher(checkpoint=_weights({"rank_score": 1.0,
                                                    "prior_kernel_conf": 4.0}),
                               ranker="linear", pose_prior="learned")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the file holds a track ranker: no warning
        for prev, pair in zip(seq, seq[1:]):
            pose = m.prepare(prev)[1]["relative_pose"]
            assert m.prior(pair) is not None
            assert m.confidence(pair) == pytest.approx(pose["rank_probability"])


def test_the_track_ranker_is_fit_causally_on_the_tracks_own_answers():
    from coid.matchers.pose_cues import Ranker
    from coid.train.coid_fit import fit_track_rank
    from coid.train.pose_rank import track_table

    seq = _sequence(6)
    m = CoidNoGnssTrackMatcher(checkpoint=_weights(), ranker="linear")
    short = track_table(m.with_options(), seq[:4], show=False)
    full = track_table(m.with_options(), seq, show=False)
    assert len(short[0]) and len(full[0]) > len(short[0])
    n = len(short[0])  # a frame's rows never depend on later frames
    np.testing.assert_array_equal(full[0][:n], short[0])
    np.testing.assert_array_equal(full[1][:n], short[1])
    assert not np.isin(0, full[2])  # the first frame has no prior: no rows
    w = _weights()
    got = fit_track_rank(w, seq, show=False, names=("rank_score", "prior_kernel"))
    assert set(got) == {"rank_score", "prior_kernel"}
    rank = Ranker.of(w, "nognss_track_")
    assert rank.names == ("rank_score", "prior_kernel")
    assert CoidNoGnssTrackMatcher(checkpoint=w).scorer.track_rank is not None


def test_held_out_drivers_make_the_same_table_as_one_pass_and_options_reach_the_track(
        monkeypatch):
    """fit_track_rank's ``drivers`` (issue 15k: each run's track driven by its own weights)
    with the fit's own weights over two runs fit what one pass over both runs fits; ``options``
    set the track's hypotheses while it makes its table."""
    from coid.train import coid_fit

    one, two = _sequence(5, run="001"), _sequence(5, run="002")
    names = ("rank_score", "prior_kernel_conf")
    w_pass, w_drive = _weights(), _weights()
    got = coid_fit.fit_track_rank(w_pass, [*one, *two], show=False, names=names)
    other = _weights()
    driven = coid_fit.fit_track_rank(w_drive, [], show=False, names=names,
                                     drivers=[(other, one), (other, two)])
    assert driven == pytest.approx(got)
    seen = []
    table = coid_fit.track_table
    monkeypatch.setattr(coid_fit, "track_table",
                        lambda m, ps, show: seen.append(m.options["hypotheses"])
                        or table(m, ps, show))
    coid_fit.fit_track_rank(_weights(), one, show=False, names=names, options={"hypotheses": 16})
    assert seen == [16]
    assert "nognss_track_rank_w" not in other  # a driver's weights are only read
