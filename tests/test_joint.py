"""Joint matching of N agents (matchers/joint.py, coid.match_many), the multi-agent storage and
its evaluation (eval/joint.py), on small hand-built scenes."""

import itertools
import json

import numpy as np
import pytest

import coid
from coid.data import npz
from coid.data.types import Observation
from coid.eval.joint import consistent, evaluate_joint, identity_scores
from coid.matchers.joint import cluster, solve
from coid.matchers.registry import get_matcher


def _obs(world_xy, ids, label=2):
    """An agent at the world origin with identity pose: camera x = world x, z = world y."""
    xy = np.asarray(world_xy, np.float64).reshape(-1, 2)
    pos = np.stack([xy[:, 0], np.zeros(len(xy)), xy[:, 1]], 1).astype(np.float32)
    world = np.stack([xy[:, 0], xy[:, 1], np.zeros(len(xy))], 1).astype(np.float32)
    return Observation(np.zeros((len(xy), 0), np.float32), pos, pos_world=world,
                       label=np.full(len(xy), label, np.int16),
                       object_id=np.asarray(ids, np.int64))


def test_third_agent_corrects_a_wrong_pairwise_match():
    # object 1 at (0, 0), object 2 at (2, 0); agent a sees 1 at 1.1 m: pairwise a-b takes 2
    a = _obs([[1.1, 0.0]], [1])
    b = _obs([[0.0, 0.0], [2.0, 0.0]], [1, 2])
    c = _obs([[0.3, 0.0]], [1])
    m = get_matcher("gnss")
    res = solve(m, [a, b, c], threshold=3.0)
    assert res.pairwise[0, 1].pairs.tolist() == [[0, 1]]  # the wrong pairwise answer
    assert res.joint[0, 1].pairs.tolist() == [[0, 0]]  # corrected through c
    assert res.joint[0, 2].pairs.tolist() == [[0, 0]] and res.joint[1, 2].pairs.tolist() == [[0, 0]]
    ids = res.identities()
    assert sorted(map(tuple, ids.tolist())) == [(-1, 1, -1), (0, 0, 0)]  # b's object 2 alone


def test_object_seen_by_one_agent_stays_a_singleton():
    w = {(0, 1): np.array([[2.0, -3.0], [-3.0, -3.0]]), (0, 2): np.array([[1.5], [-2.0]]),
         (1, 2): np.array([[1.0], [-1.0]])}
    labels = cluster([2, 2, 1], w)
    assert labels[0][0] == labels[1][0] == labels[2][0]
    assert len({labels[0][1], labels[1][1]} - {labels[0][0]}) == 2  # each alone


def test_one_pair_against_is_outvoted_but_forbidden_stays_forbidden():
    # a-b and b-c agree; a-c's pose went wrong (log-odds -13 for the true match)
    w = {(0, 1): np.array([[5.0]]), (1, 2): np.array([[5.0]]), (0, 2): np.array([[-13.0]])}
    labels = cluster([1, 1, 1], w)
    assert labels[0][0] == labels[1][0] == labels[2][0]
    assert cluster([1, 1, 1], w, floor=-30.0)[2][0] != labels[0][0]  # without the floor: vetoed
    w[0, 2] = np.array([[-np.inf]])  # another class
    labels = cluster([1, 1, 1], w)
    assert labels[0][0] != labels[2][0]


def test_no_identity_holds_two_objects_of_one_agent_and_triples_agree():
    rng = np.random.default_rng(3)
    for _ in range(20):
        sizes = list(rng.integers(1, 7, size=int(rng.integers(3, 6))))
        w = {(k, m): rng.normal(0, 2, (sizes[k], sizes[m]))
             for k, m in itertools.combinations(range(len(sizes)), 2)}
        labels = cluster(sizes, w)
        for lab in labels:
            assert len(np.unique(lab)) == len(lab)
        found = {(k, m): np.argwhere(labels[k][:, None] == labels[m][None, :]) for k, m in w}
        obs = [_obs(np.zeros((n, 2)), np.arange(n)) for n in sizes]
        for tri in itertools.combinations(range(len(sizes)), 3):
            assert consistent(obs, found, tri)


def test_inconsistent_pairwise_answers_are_counted():
    obs = [_obs(np.zeros((1, 2)), [1]) for _ in range(3)]
    found = {(0, 1): np.array([[0, 0]]), (1, 2): np.array([[0, 0]]),
             (0, 2): np.zeros((0, 2), np.int64)}  # a=b, b=c, but not a=c
    assert not consistent(obs, found, (0, 1, 2))
    found[0, 2] = np.array([[0, 0]])
    assert consistent(obs, found, (0, 1, 2))
    assert identity_scores(obs, found) == (3, 3, 3)


def test_match_many_identities_and_poses():
    truth = np.array([[0.0, 5.0], [4.0, 9.0], [-3.0, 12.0], [6.0, 20.0]])
    a = _obs(truth[[0, 1, 2]], [10, 11, 12])
    b = _obs(truth[[3, 2, 1, 0]], [13, 12, 11, 10])
    c = _obs(truth[[1, 3]], [11, 13])
    out = coid.match_many([a, b, c], method="gnss", threshold=1.0)
    assert out["agents"] == 3 and len(out["identities"]) == 4
    for row in out["identities"]:
        seen = [(k, i) for k, i in enumerate(row) if i >= 0]
        ids = {[a, b, c][k].object_id[i] for k, i in seen}
        assert len(ids) == 1  # every identity one true object
    ab = next(p for p in out["pairs"] if (p["a"], p["b"]) == (0, 1))
    assert sorted((m["a"], m["b"]) for m in ab["matches"]) == [(0, 3), (1, 2), (2, 1)]
    assert ab["relative_pose"]["yaw_deg"] == pytest.approx(0.0, abs=1e-4)
    with pytest.raises(coid.api.DataError):
        coid.match_many([a])


def test_match_many_gives_each_pair_the_transform_between_the_sensors():
    """Three lidar agents around one junction: every pair's ``sensor_a_to_b`` is the true
    transform from a's sensor frame to b's, as ``coid.match`` gives it."""
    rng = np.random.default_rng(5)
    world = np.column_stack([rng.uniform(-15, 15, 10), rng.uniform(-15, 15, 10),
                             rng.uniform(0, 1, 10)])
    poses = []
    for yaw, t in ((0.0, (-20.0, 0.0)), (90.0, (0.0, -20.0)), (200.0, (18.0, 6.0))):
        g = np.eye(4)
        c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
        g[:2, :2] = [[c, -s], [s, c]]
        g[:3, 3] = [t[0], t[1], 1.6]
        poses.append(g)
    obs = []
    for g, keep in zip(poses, (slice(0, 8), slice(1, 10), slice(2, 10))):
        p = (world[keep] - g[:3, 3]) @ g[:3, :3]
        d = np.array([1.0, 0, 0]) @ g[:3, :3]  # every box along world x, in this sensor
        boxes = np.column_stack([p, np.tile([4.5, 1.8, 1.5, np.arctan2(d[1], d[0])],
                                            (len(p), 1))])
        obs.append(coid.observe_boxes(boxes, "lidar", g, labels=[2] * len(p)))
    for method in ("gnss", "coid-nognss"):
        out = coid.match_many(obs, method=method)
        assert len(out["pairs"]) == 3
        for entry in out["pairs"]:
            k, q = entry["a"], entry["b"]
            want = np.linalg.inv(poses[q]) @ poses[k]
            got = np.asarray(entry["relative_pose"]["sensor_a_to_b"])
            np.testing.assert_allclose(got, want, atol=0.05, err_msg=f"{method} {k}-{q}")


def _scene_file(tmp_path, n_scenes=4):
    rng = np.random.default_rng(0)
    scenes = []
    for s in range(n_scenes):
        objs = rng.uniform(-20, 20, (8, 2))
        views = []
        for _k in range(3 + s % 2):
            seen = np.sort(rng.choice(8, 6, replace=False))
            views.append(_obs(objs[seen] + rng.normal(0, 0.2, (6, 2)), seen + 100))
        scenes.append((s, f"{s % 2:04d}", f"{s:05d}", views))
    path = tmp_path / "scenes.npz"
    npz.save(path, npz.from_scenes(scenes))
    return path


def test_scene_storage_pairs_every_agent_pair_once(tmp_path):
    path = _scene_file(tmp_path)
    ps = npz.load(path, feature_dim=None)
    assert ps.multi_agent and ps.array("graph_ptr").shape[0] - 1 == 3 + 4 + 3 + 4  # once each
    pairs = list(ps.pairs())
    assert len(pairs) == 3 + 6 + 3 + 6
    for p in pairs:
        assert p.a.meta["scene_id"] == p.b.meta["scene_id"]
        assert p.a.meta["agent_id"] < p.b.meta["agent_id"]
    scenes = list(ps.scenes())
    assert [len(obs) for _, _, obs, _ in scenes] == [3, 4, 3, 4]
    # a shard directory reads as the one file
    (tmp_path / "d").mkdir()
    npz.save(tmp_path / "d" / "0.npz", npz.to_arrays(ps.select("0000")))
    npz.save(tmp_path / "d" / "1.npz", npz.to_arrays(ps.select("0001")))
    npz.write_manifest(tmp_path / "d", ["0.npz", "1.npz"])
    sharded = npz.load(tmp_path / "d", feature_dim=None)
    assert len(sharded) == len(ps) and sharded.multi_agent
    assert sorted(p.pair_id for p in sharded.pairs()) == sorted(p.pair_id for p in pairs)
    from coid.data.stats import describe

    info = describe(ps)
    assert info["n_scenes"] == 4 and info["agents_per_scene"]["max"] == 4


def test_evaluate_multi_agent_json(tmp_path, capsys):
    from coid.cli import main

    path = _scene_file(tmp_path, 6)
    ps = npz.load(path, feature_dim=None)
    s = evaluate_joint(get_matcher("gnss"), ps, threshold=1.5, show=False, n_boot=0)
    assert s["joint"]["cycle_consistency"] == 1.0
    assert set(s["pairwise"]) >= {"precision", "recall", "f1", "cycle_consistency", "purity",
                                  "completeness"}
    held = evaluate_joint(get_matcher("gnss"), ps.select("0001"), ps.select("0000"),
                          show=False, n_boot=0)
    assert held["joint"]["threshold_source"].startswith("fit by joint F1 on runs 0000")
    assert held["threshold_source"].startswith("calibrated on runs 0000")
    assert held["joint"]["threshold"] in get_matcher("gnss").grid()
    assert main(["evaluate", str(path), "--method", "gnss", "--joint", "--json",
                 "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["headline"] == "joint" and out["f1"] == out["joint"]["f1"]
    assert out["f1_gain"]["f1"] == pytest.approx(out["joint"]["f1"] - out["pairwise"]["f1"])


def test_two_agent_sets_evaluate_as_before(tmp_path, capsys):
    from tiny_pairs import tiny_pair

    from coid.cli import main

    path = tmp_path / "pairs.npz"
    npz.save(path, npz.from_pairs([tiny_pair(k) for k in range(3)]))
    assert not npz.load(path).multi_agent
    assert main(["evaluate", str(path), "--method", "gnss", "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "pairwise" not in out and "f1" in out
