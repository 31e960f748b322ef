"""The pose spread's truth and calibration: the sensors' clean poses as a truth where the data has
them, the cover per axis, the factors fit against that truth, and that no decision moves."""

from __future__ import annotations

import numpy as np
import pytest
from fault_rules import refused, strict_json

from coid.data.npz import from_pairs, save
from coid.data.types import Observation, Pair
from coid.eval.pose import clean_true_pose, pose_error
from coid.matchers.pose_answer import pose_estimate, rank_disagreement
from coid.matchers.registry import get_matcher, shipped_weights
from coid.matchers.scorer import read_weights
from coid.sim.synthetic import generate_pairs
from coid.train.spread import cover, fit_spread_scales, least_scale, spread_parts
from conftest import make_pair


def camera(heading_deg: float, xy, height=1.6) -> np.ndarray:
    """[4, 4] camera-to-world (x right, y down, z forward) looking along ``heading_deg``."""
    h = np.radians(heading_deg)
    c, s = np.cos(h), np.sin(h)
    pose = np.eye(4)
    pose[:3, :3] = [[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]]
    pose[:3, 3] = [*xy, height]
    return pose


def yawed(pose, deg, shift):
    """A GNSS pose: ``pose`` turned about the vertical through its camera and shifted."""
    a = np.radians(deg)
    out = pose.copy()
    out[:3, :3] = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) \
        @ pose[:3, :3]
    out[:3, 3] += [*shift, 0.0]
    return out


def observe(points, clean, gnss):
    pos = (points - clean[:3, 3]) @ clean[:3, :3]  # world -> camera
    return Observation(features=np.zeros((len(points), 0)), pos=pos.astype(np.float64),
                       pos_world=pos @ gnss[:3, :3].T + gnss[:3, 3], object_id=np.arange(
                           len(points)), gnss_pose=gnss, clean_pose=clean)


def test_the_clean_truth_is_the_motion_between_the_two_cameras():
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-20, 20, (6, 2)) + [0, 30], np.full(6, 0.8)]
    ca, cb = camera(80.0, (0.0, 0.0)), camera(150.0, (12.0, 25.0))
    ga, gb = yawed(ca, 0.7, (1.0, -0.5)), yawed(cb, -0.4, (-2.0, 1.5))
    pair = Pair(observe(points, ca, ga), observe(points, cb, gb), 0, "001", "0000")
    r, t = clean_true_pose(pair, world=False)  # a's bird's-eye positions onto b's, exactly
    assert np.allclose(pair.a.bev @ r.T + t, pair.b.bev, atol=1e-9)
    r, t = clean_true_pose(pair, world=True)  # a's GNSS-placed world x-y onto b's
    assert np.allclose(pair.a.world_xy @ r.T + t, pair.b.world_xy, atol=1e-9)
    # an estimate off the clean truth by (0.3, -0.05) m has that error per axis
    r, t = clean_true_pose(pair, world=False)
    pose = {"frame": "bird's-eye a -> b", "yaw_deg": float(np.degrees(np.arctan2(r[1, 0],
                                                                                r[0, 0]))),
            "t": (t + [0.3, -0.05]).tolist(), "t_std": [0.1, 0.1], "yaw_std_deg": 0.1}
    e = pose_error(pair, pose, "clean")
    assert e.truth == "clean" and np.allclose(e.axis_err, [0.3, 0.05, 0.0], atol=1e-6)
    assert (e.axis_err <= e.spread).tolist() == [False, True, True]


def test_clean_truth_is_refused_where_the_data_has_no_clean_poses(tmp_path, capsys):
    path = tmp_path / "pairs.npz"
    save(path, from_pairs([make_pair(seed=s) for s in range(2)]))
    refused(capsys, "evaluate", path, "--method", "gnss-consensus", "--pose-truth", "clean",
            match="--pose-truth clean needs the sensors' clean poses")


@pytest.fixture(scope="module")
def sim_pairs():
    return generate_pairs(72, seed=5, n_runs=4)


def test_evaluate_reports_the_cover_against_the_truth_it_used(tmp_path, capsys, sim_pairs):
    from coid.cli import main

    path = tmp_path / "sim.npz"
    save(path, from_pairs(sim_pairs[:20]))
    for truth, label in (("fit", "fit on the true pairs"), ("clean", "the sensors' clean poses")):
        capsys.readouterr()
        assert main(["evaluate", str(path), "--method", "coid-nognss", "--pose-truth", truth,
                     "--json", "--no-progress"]) == 0
        spread = strict_json(capsys.readouterr().out)["pose"]["spread"]
        assert spread["truth"] == label and set(spread["cover"]) == {"x", "z", "yaw"}
        assert spread["n_pairs"] > 10 and all(0 <= v <= 1 for v in spread["cover"].values())


def test_the_calibrated_spread_covers_held_out_pairs_nearer_68_percent(sim_pairs):
    parts = spread_parts(get_matcher("coid-nognss"), sim_pairs, "clean", show=False)
    assert parts["ranked"].all() and parts["dis"].any()  # the re-ranking's alternatives
    runs = sorted(set(parts["run"].tolist()))
    train = np.isin(parts["run"], runs[:2])
    fit_on = {k: v[train] for k, v in parts.items()}
    held = {k: v[~train] for k, v in parts.items()}
    factors = fit_spread_scales(fit_on)
    assert (cover(fit_on, factors) >= 0.68 - 1e-9).all()  # all of the training pairs
    calibrated = np.abs(cover(held, factors) - 0.68)
    one = {"scale": np.ones(3), "ranked_scale": np.ones(3), "rank_scale": np.zeros(3)}
    uncalibrated = np.abs(cover(held, one) - 0.68)
    assert calibrated.mean() < uncalibrated.mean()
    assert (calibrated < 0.2).all()


def test_least_scale_and_the_rules():
    err = np.array([0.5, 1.0, 2.0, 4.0])
    sd = np.ones(4)
    # half covered at s = 1 (raised by 1e-12, so that rounding cannot uncover that pair)
    assert least_scale(err, sd, np.zeros(4), 0.0, 0.5) == pytest.approx(1.0, rel=1e-11)
    # the disagreement alone covers the two largest errors: s covers the smaller ones
    dis = np.array([0.0, 0.0, 4.0, 16.0])
    assert least_scale(err, sd, dis, 1.0, 1.0) == pytest.approx(1.0, rel=1e-11)
    rng = np.random.default_rng(1)  # the least s covers its share as spread_of computes it
    for _ in range(50):
        e, d, v = rng.uniform(0.1, 9.0, 31), rng.uniform(0.01, 3.0, 31), rng.uniform(0, 4, 31)
        for r in (0.0, 0.7):
            s_least = least_scale(e, d, v, r, 0.68)
            assert (e <= np.sqrt((s_least * d) ** 2 + r ** 2 * v)).mean() >= 0.68
    parts = {"err": err[:, None].repeat(3, 1), "sd": np.ones((4, 3)), "dis": np.zeros((4, 3)),
             "ranked": np.zeros(4, bool), "ambiguous": np.zeros(4, bool)}
    f = fit_spread_scales(parts, coverage=0.75)
    assert np.allclose(f["scale"], 2.0) and not f["rank_scale"].any()  # nothing ranked
    # ranked pairs: a quarter ambiguous, far off, by about as much as their alternatives disagree
    rng = np.random.default_rng(0)
    amb = np.arange(200) >= 150
    err = np.abs(rng.normal(0, 1, 200)) + np.where(amb, 5.0, 0.0)
    parts = {"err": err[:, None].repeat(3, 1), "sd": np.ones((200, 3)),
             "dis": np.where(amb, err ** 2 * rng.uniform(0.5, 1.5, 200), 0.0)[:, None]
             .repeat(3, 1), "ranked": np.ones(200, bool), "ambiguous": amb}
    f, none = fit_spread_scales(parts, 0.68), fit_spread_scales(parts, 0.68, rule="none")
    assert (f["rank_scale"] > 0).all() and not none["rank_scale"].any()
    assert (cover(parts, f) >= 0.68).all() and (cover(parts, none) >= 0.68).all()
    assert (np.abs(cover(parts, f, amb) - 0.68) < 0.1).all()
    assert (cover(parts, none, amb) < 0.3).all()  # the residual alone misses them
    assert (f["ranked_scale"] < none["ranked_scale"]).all()  # the others' spreads narrower


def test_the_spreads_change_no_decision(sim_pairs):
    pairs = sim_pairs[:12]
    w = dict(read_weights(shipped_weights("coid-nognss")))
    wide = {**w, "nognss_t_std_scale": np.array([9.0, 7.0]),
            "nognss_yaw_std_scale": np.float64(5.0),
            "nognss_ranked_std_scale": np.array([2.0, 2.0, 2.0]),
            "nognss_rank_std_scale": np.array([3.0, 3.0, 3.0])}
    base, other = get_matcher("coid-nognss"), get_matcher("coid-nognss", checkpoint=wide)
    changed = 0
    for pair, (p0, e0), (p1, e1) in zip(pairs, base.prepare_many(pairs),
                                        other.prepare_many(pairs)):
        assert np.array_equal(p0, p1)
        t = base.threshold_for(pair)
        assert np.array_equal(base.decide((p0, e0), t).pairs, other.decide((p1, e1), t).pairs)
        a, b = e0["relative_pose"], e1["relative_pose"]
        assert a["t"] == b["t"] and a["yaw_deg"] == b["yaw_deg"]
        changed += "t_std" in a and a["t_std"] != b["t_std"]
    assert changed > 0


def test_the_tracks_every_frame_answers_carry_the_ranked_factors_and_disagreement(sim_pairs):
    """coid-nognss-track re-ranks every frame (its MLP ranker, the prior among its cues), so
    every answer, the track's start or not, is a ranked one: its spread the ranked factors'."""
    m = get_matcher("coid-nognss-track")
    pairs = sim_pairs[:24]
    scorer = m.scorer_for(pairs[0])
    with_prior = 0
    for pair in pairs:
        with_prior += m.prior(pair) is not None
        app = m.appearance([pair])[0] if scorer.uses_appearance else (None, None)
        q = m.pose_stage(pair, *app, scorer)
        p, extra = m.finish(q)
        pose = extra["relative_pose"]
        if "t_std" not in pose:
            continue
        assert q.p_rank is not None and len(q.poses) > 1
        bare = pose_estimate(q.a, q.b, p, q.r, q.t, m.variant)  # factors 1, no disagreement
        raw = np.array([*bare["t_std"], bare["yaw_std_deg"]])
        want = np.sqrt((scorer.ranked_std_scale * raw) ** 2 + scorer.rank_std_scale ** 2
                       * rank_disagreement(q.r, q.t, q.poses, q.p_rank))
        np.testing.assert_allclose([*pose["t_std"], pose["yaw_std_deg"]], want, rtol=1e-9)
    assert with_prior > len(pairs) // 2  # most frames had the previous frame's prior
