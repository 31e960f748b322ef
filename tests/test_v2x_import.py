"""The V2X importers on their fixtures (tests/fixtures/v2x/, each folder's README cites the
schema it follows): pairs, ground truth, frames and GNSS; malformed and foreign input in one line,
exit 2; the OpenCOOD writer's round trip gives the same figures."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from coid.cli import main
from coid.data import npz
from coid.data.types import DataError

pytest.importorskip("yaml")

FIX = Path(__file__).parent / "fixtures" / "v2x"


def _import(tmp_path, kind, src, *extra) -> npz.PairSet:
    out = tmp_path / f"{Path(src).name}.npz"
    assert main([f"import-{kind}", str(src), str(out), *extra]) == 0
    return npz.load(out, feature_dim=None)


def _gt_ids(pair) -> set[int]:
    gt = pair.ground_truth()
    return set(pair.a.object_id[gt[:, 0]].tolist())


def _row(obs, ident):
    return int(np.flatnonzero(obs.object_id == ident)[0])


def _refused(capsys, argv, *words):
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's refusals
        code = e.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    for w in words:
        assert w in err, err
    return err


def test_opv2v_pairs_ground_truth_frames_and_gnss(tmp_path):
    ps = _import(tmp_path, "opencood", FIX / "opv2v")
    pairs = list(ps.pairs())
    # three CAVs at 00000 (every unordered pair, smaller id as a), two at 00001
    names = [(p.a.meta["name"], p.b.meta["name"]) for p in pairs]
    run = "2021_08_22_21_41_24"
    assert names == [(f"{run}/1732_00000", f"{run}/1745_00000"),
                     (f"{run}/1732_00000", f"{run}/1760_00000"),
                     (f"{run}/1745_00000", f"{run}/1760_00000"),
                     (f"{run}/1732_00001", f"{run}/1745_00001")]
    assert ps.runs() == [run] and [p.frame for p in pairs] == ["00000"] * 3 + ["00001"]
    assert [_gt_ids(p) for p in pairs] == [{101, 102}, {102}, {102, 105}, {101, 104}]
    a = pairs[0].a
    assert a.frame == "lidar" and a.has_boxes and set(a.label.tolist()) == {2}
    # CAV 1732 at CARLA (10, 20), yaw 90: car 101 at (10, 30) is 10 m ahead, 1 m below the
    # LiDAR; 102 at (15, 40.1) is 20.1 m ahead and 5 m to the left (CARLA's world is mirrored)
    np.testing.assert_allclose(a.pos[_row(a, 101)], [10.0, 0.0, -1.0], atol=1e-5)
    np.testing.assert_allclose(a.pos[_row(a, 102)], [20.1, 5.0, -1.0], atol=1e-5)
    # extent is the half size; 101 heads as the CAV does, 102 turned 90 deg clockwise
    np.testing.assert_allclose(a.box_size[_row(a, 101)], [4.5, 1.9, 1.6], atol=1e-6)
    np.testing.assert_allclose(a.box_yaw[[_row(a, 101), _row(a, 102)]], [0.0, -np.pi / 2],
                               atol=1e-6)
    # 103 has neither "center" nor "angle": at its location, unrotated
    np.testing.assert_allclose(a.pos[_row(a, 103)], [5.0, -5.0, -1.0], atol=1e-5)
    # GNSS through predicted_ego_pos: 1732's is 1 m off in x; 1745's equals its true pose
    np.testing.assert_allclose(a.pos_world - a.pos_world_clean, np.tile([1.0, 0, 0], (3, 1)),
                               atol=1e-5)
    b = pairs[0].b
    np.testing.assert_array_equal(b.gnss_pose, b.clean_pose)
    # the true world positions of one actor agree across CAVs (y mirrored: CARLA's 30 -> -30)
    np.testing.assert_allclose(a.pos_world_clean[_row(a, 101)], [10.0, -30.0, 0.9], atol=1e-5)
    np.testing.assert_allclose(b.pos_world_clean[_row(b, 101)], [10.0, -30.0, 0.9], atol=1e-5)


def test_opencood_scene_of_three_cavs_stores_each_agent_once(tmp_path, capsys):
    """A timestamp of three CAVs is one scene: each CAV's graph once, with its folder id as
    agent_id, so tracks keep the agent pairs apart and the joint evaluation runs."""
    from coid.matchers.coid import track_key

    ps = _import(tmp_path, "opencood", FIX / "opv2v")
    assert ps.multi_agent and ps.array("scene_id").tolist() == [0, 0, 0, 1, 1]
    assert ps.array("agent_id").tolist() == [1732, 1745, 1760, 1732, 1745]
    run = "2021_08_22_21_41_24"
    keys = [track_key(p) for p in ps.pairs()]
    assert keys == [(run, 1732, 1745), (run, 1732, 1760), (run, 1745, 1760), (run, 1732, 1745)]
    capsys.readouterr()
    out = tmp_path / "opv2v.npz"
    assert main(["evaluate", str(out), "--method", "gnss", "--joint", "--no-progress"]) == 0
    assert "2 scenes, 4 agent pairs" in capsys.readouterr().out


def test_two_agent_imports_keep_the_pair_layout(tmp_path):
    for kind, src in (("opencood", FIX / "v2v4real"), ("v2x-seq", FIX / "v2x-seq-spd")):
        assert not _import(tmp_path, kind, src).multi_agent, kind


def test_a_run_whose_agent_pair_changes_is_stored_as_scenes():
    """Two CAVs a timestamp, but CAV 3 takes CAV 2's place: the agents are told apart."""
    from coid.data.v2x_frames import AgentView, scene_arrays

    def view(agent):
        return AgentView(np.zeros((1, 3)), np.ones((1, 3)), np.zeros(1), np.full(1, 2),
                         np.array([7]), np.eye(4), np.eye(4), str(agent))

    same = [("r", "0", [view(1), view(2)], [1, 2]), ("r", "1", [view(1), view(2)], [1, 2])]
    assert "scene_id" not in scene_arrays(same, "t")
    out = scene_arrays([same[0], ("r", "1", [view(1), view(3)], [1, 3])], "t")
    assert out["agent_id"].tolist() == [1, 2, 1, 3]
    ps = npz.PairSet(out, feature_dim=None)
    assert [(p.a.meta["agent_id"], p.b.meta["agent_id"]) for p in ps.pairs()] == [(1, 2), (1, 3)]


def test_gnss_noise_where_no_predicted_pose(tmp_path):
    clean = list(_import(tmp_path, "opencood", FIX / "opv2v").pairs())
    noisy = list(_import(tmp_path, "opencood", FIX / "opv2v", "--gnss-noise", "1.2,0.2",
                         "--seed", "3").pairs())
    again = list(_import(tmp_path, "opencood", FIX / "opv2v", "--gnss-noise", "1.2,0.2",
                         "--seed", "3").pairs())
    b, nb = clean[1].b, noisy[1].b  # CAV 1760 has no predicted_ego_pos
    np.testing.assert_array_equal(b.gnss_pose, b.clean_pose)
    assert np.abs(nb.gnss_pose - nb.clean_pose).max() > 1e-3
    np.testing.assert_array_equal(nb.gnss_pose, again[1].b.gnss_pose)  # seeded
    np.testing.assert_array_equal(noisy[0].a.gnss_pose, clean[0].a.gnss_pose)  # predicted wins


def test_info_says_where_gnss_equals_the_true_pose(tmp_path, capsys):
    _import(tmp_path, "opencood", FIX / "opv2v")
    capsys.readouterr()
    assert main(["info", str(tmp_path / "opv2v.npz")]) == 0
    out = capsys.readouterr().out
    # each graph once: 1745's two frames, 1732's 00001, 1760's (no predicted_ego_pos)
    assert "GNSS pose = true pose" in out and "4 of 5 graphs" in out
    assert "predicted_ego_pos equals true_ego_pos" in out
    assert main(["import-opencood", str(FIX / "opv2v"), str(tmp_path / "n.npz"),
                 "--gnss-noise", "1,1"]) == 0
    capsys.readouterr()
    assert main(["info", str(tmp_path / "n.npz"), "--json"]) == 0
    # 1760's frame gets the noise; the three with predicted_ego_pos keep theirs
    assert json.loads(capsys.readouterr().out)["graphs_gnss_equals_clean_pose"] == 3


def test_min_points_keeps_boxes_with_enough_lidar_points(tmp_path):
    pytest.importorskip("pypcd4")
    pairs = list(_import(tmp_path, "opencood", FIX / "opv2v", "--min-points", "1").pairs())
    assert sorted(pairs[0].a.object_id.tolist()) == [101, 102]  # 103 has no point in its box
    assert sorted(pairs[0].b.object_id.tolist()) == [101, 102]  # one point per box but the last
    pairs = list(_import(tmp_path, "opencood", FIX / "opv2v", "--min-points", "2").pairs())
    assert pairs[0].a.object_id.tolist() == [101]


def test_v2xset_infrastructure_agent_and_the_additional_files(tmp_path):
    (pair,) = _import(tmp_path, "opencood", FIX / "v2xset").pairs()
    assert pair.a.meta["name"].endswith("/-1_00068") and pair.b.meta["name"].endswith("/650_00068")
    assert _gt_ids(pair) == {201}


def test_v2v4real_numpy_tags_matrix_pose_and_ass_id(tmp_path):
    pairs = list(_import(tmp_path, "opencood", FIX / "v2v4real").pairs())
    assert [p.frame for p in pairs] == ["000078", "000079"]  # 6-digit stamps
    p = pairs[0]
    # ass_id links 5 and 7; the unlinked (-1) objects never match, though their keys agree
    assert _gt_ids(p) == {5, 7} and len(p.ground_truth()) == 2
    assert sorted(p.a.label.tolist()) == [2, 2, 7]
    # objects in the CAV's own frame, not mirrored; lidar_pose is LiDAR-to-world
    np.testing.assert_allclose(p.a.pos[_row(p.a, 5)], [12.0, 0.0, -1.0], atol=1e-5)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    np.testing.assert_allclose(p.a.pos_world[_row(p.a, 5)], [100 + 12 * c, 50 + 12 * s, 0.8],
                               atol=1e-4)
    np.testing.assert_allclose(p.b.pos_world[_row(p.b, 5)], p.a.pos_world[_row(p.a, 5)],
                               atol=1e-4)
    np.testing.assert_allclose(p.a.box_yaw[_row(p.a, 7)], np.radians(10), atol=1e-6)


def test_yaml_loader_builds_numpy_values_and_nothing_else(tmp_path):
    from coid.data.v2x_yaml import load_yaml

    f = next((FIX / "v2v4real").rglob("000078.yaml"))
    body = load_yaml(f)
    assert isinstance(body["lidar_pose"], np.ndarray) and body["lidar_pose"].shape == (4, 4)
    assert body["gps"] == [39.9, -83.0]
    bad = {"code.yaml": "x: !!python/object/apply:os.system ['echo owned']\n",
           "name.yaml": "x: !!python/name:os.system ''\n",
           "objdtype.yaml": "x: !!python/object/apply:numpy.dtype {args: [O, false, true]}\n",
           "short.yaml": ("x: !!python/object/apply:numpy.core.multiarray.scalar\n"
                          "- !!python/object/apply:numpy.dtype {args: [f8, false, true]}\n"
                          "- !!binary AAAA\n")}
    for name, text in bad.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(DataError, match=name):
            load_yaml(tmp_path / name)


def test_v2x_seq_calibration_chains_offset_and_track_ids(tmp_path):
    pairs = list(_import(tmp_path, "v2x-seq", FIX / "v2x-seq-spd").pairs())
    assert [p.run for p in pairs] == ["0058", "0058"] and [p.frame for p in pairs] == [
        "010482", "010483"]
    # frame 1 links B only (A is seen by both, but no cooperative object names both tracks)
    assert [len(p.ground_truth()) for p in pairs] == [1, 2]
    for p in pairs:
        assert p.a.frame == p.b.frame == "lidar"
        gt = p.ground_truth()
        # LiDAR -> NovAtel -> world for the vehicle, virtual LiDAR -> world plus the offset for
        # the infrastructure: one object lands on one world point from both sides
        np.testing.assert_allclose(p.a.pos_world[gt[:, 0]], p.b.pos_world[gt[:, 1]], atol=1e-3)
        assert sorted(p.a.label.tolist()) == [0, 2, 2]  # Pedestrian, Car, Van


def test_v2x_seq_offset_applied_as_the_dev_kit_does(tmp_path):
    root = tmp_path / "seq"
    shutil.copytree(FIX / "v2x-seq-spd", root)
    info = json.loads((root / "cooperative" / "data_info.json").read_text())
    for e in info:
        e["system_error_offset"] = {"delta_x": 0.0, "delta_y": 0.0}
    (root / "cooperative" / "data_info.json").write_text(json.dumps(info))
    p = next(_import(tmp_path, "v2x-seq", root).pairs())
    gt = p.ground_truth()
    miss = np.linalg.norm(p.a.pos_world[gt[:, 0], :2] - p.b.pos_world[gt[:, 1], :2], axis=1)
    np.testing.assert_allclose(miss, np.hypot(0.7, 0.1), atol=1e-3)


def test_dair_v2x_c_refused_with_its_reason(tmp_path, capsys):
    _refused(capsys, ["import-v2x-seq", str(FIX / "dair-v2x-c"), str(tmp_path / "c.npz")],
             "DAIR-V2X-C", "fused", "no ground truth")
    assert not (tmp_path / "c.npz").exists()


def test_malformed_and_foreign_input_one_line_exit_2(tmp_path, capsys):
    out = str(tmp_path / "o.npz")
    _refused(capsys, ["import-opencood", str(FIX / "v2x-seq-spd"), out], "no OpenCOOD scenario")
    _refused(capsys, ["import-v2x-seq", str(FIX / "opv2v"), out], "not V2X-Seq-SPD")
    _refused(capsys, ["import-opencood", str(tmp_path / "absent"), out], "no such directory")
    _refused(capsys, ["import-opencood", str(FIX / "opv2v"), out, "--gnss-noise", "1"], "XY,YAW")
    scen = tmp_path / "broken" / "s1"
    shutil.copytree(FIX / "opv2v" / "train" / "2021_08_22_21_41_24", scen)
    frame = scen / "1745" / "00000.yaml"
    text = frame.read_text()
    frame.write_text(text.replace("lidar_pose", "lidar_pos"))
    _refused(capsys, ["import-opencood", str(scen), out], "1745/00000.yaml", "lidar_pose")
    frame.write_text(text.replace("location: [10.0, 30.0, 0.9]", "location: [10.0, .nan, 0.9]"))
    _refused(capsys, ["import-opencood", str(scen), out], "NaN")
    frame.write_text(text.replace("  101:", "  car101:"))
    _refused(capsys, ["import-opencood", str(scen), out], "must be integers")
    frame.write_text("lidar_pose: [1, 2\n")
    _refused(capsys, ["import-opencood", str(scen), out], "not readable OpenCOOD yaml")
    frame.write_text(text)
    label = FIX / "v2x-seq-spd" / "vehicle-side" / "label" / "lidar" / "010482.json"
    seq = tmp_path / "seq"
    shutil.copytree(FIX / "v2x-seq-spd", seq)
    (seq / label.relative_to(FIX / "v2x-seq-spd")).write_text('[{"type": "Car"}]')
    _refused(capsys, ["import-v2x-seq", str(seq), out], "010482.json", "3D box")


def _synthetic_round_trip(tmp_path, n_pairs=60):
    from coid.data.opencood import import_opencood
    from coid.data.opencood_write import write_opencood
    from coid.sim.synthetic import generate_pairs

    pairs = generate_pairs(n_pairs, seed=3, n_runs=3)
    write_opencood(pairs, tmp_path / "oc")
    own = npz.PairSet(npz.from_pairs(pairs), "coid", feature_dim=None)
    return own, npz.PairSet(import_opencood(tmp_path / "oc"), "opencood", feature_dim=None)


def test_writer_round_trip_same_geometry_and_figures(tmp_path):
    from coid.eval.protocol import evaluate
    from coid.matchers.registry import get_matcher

    own, back = _synthetic_round_trip(tmp_path)
    assert len(own) == len(back) and own.runs() == back.runs()
    for p, q in zip(own.pairs(), back.pairs()):
        assert p.frame.lstrip("0") == q.frame.lstrip("0") and q.a.frame == "lidar"
        for o, r in ((p.a, q.a), (p.b, q.b)):
            np.testing.assert_array_equal(o.object_id, r.object_id)
            np.testing.assert_array_equal(o.label, r.label)
            np.testing.assert_allclose(o.bev, r.bev, atol=1e-4)
            np.testing.assert_allclose(o.pos_world, r.pos_world, atol=1e-3)
    noapp = str(Path(__file__).parents[1] / "src/coid/checkpoints/coid-noapp.npz")
    calib = own.runs()[:1]
    # coid-nognss at one hypothesis: the re-ranking of 8 reads each sensor's field of view, and
    # OpenCOOD's frame is a LiDAR's (all round) where the synthetic pairs are a camera's
    for method, kw, opts in (("gnss-consensus", {}, {}), ("geometric-nognss", {}, {}),
                             ("coid-nognss", {"checkpoint": noapp}, {"hypotheses": 1})):
        figures = []
        for ps in (own, back):
            ev = evaluate(get_matcher(method, **kw).with_options(**opts),
                          ps.select(",".join(ps.runs()[1:])),
                          ps.select(calib[0]), n_boot=0, breakdown=False, show=False)
            figures.append({k: ev.summary[k] for k in ("threshold", "precision", "recall",
                                                         "f1")})
        assert figures[0] == figures[1], method


def test_writer_boxes_round_trip_and_no_made_up_boxes(tmp_path):
    from dataclasses import replace

    from coid.data.opencood import import_opencood
    from coid.data.opencood_write import write_opencood
    from coid.sim.synthetic import generate_pairs

    pairs = generate_pairs(4, seed=5, n_runs=1)
    write_opencood(pairs, tmp_path / "plain")
    plain = npz.PairSet(import_opencood(tmp_path / "plain"), "p", feature_dim=None)
    assert not plain.has("box_size")  # the writer's typical boxes are not read back as boxes
    rng = np.random.default_rng(0)

    def boxed(o):
        return replace(o, box_size=rng.uniform(0.5, 5, (len(o), 3)).astype(np.float32),
                       box_yaw=rng.uniform(-np.pi, np.pi, len(o)).astype(np.float32))

    pairs = [replace(p, a=boxed(p.a), b=boxed(p.b)) for p in pairs]
    write_opencood(pairs, tmp_path / "boxed")
    back = npz.PairSet(import_opencood(tmp_path / "boxed"), "b", feature_dim=None)
    for p, q in zip(pairs, back.pairs()):
        for o, r in ((p.a, q.a), (p.b, q.b)):
            np.testing.assert_allclose(o.box_size, r.box_size, atol=1e-5)
            turn = np.angle(np.exp(1j * (o.heading - r.heading)))
            np.testing.assert_allclose(turn, 0.0, atol=1e-5)


def test_writer_refuses_what_it_cannot_write(tmp_path):
    from coid.data.opencood_write import write_opencood
    from coid.data.types import Observation, Pair

    o = Observation(features=np.zeros((1, 0)), pos=np.zeros((1, 3), np.float32))
    with pytest.raises(DataError, match="clean pose"):
        write_opencood([Pair(o, o, 0, "000", "0001")], tmp_path)


def _simulate_opencood(tmp_path, *args):
    """``coid simulate ARGS --format opencood`` at a small image size, seed 4; its folder."""
    pytest.importorskip("open3d")
    pytest.importorskip("libsumo")
    out = tmp_path / "sim"
    assert main(["simulate", *args, "--seed", "4", "--width", "320", "--height", "180",
                 "--out", str(out), "--format", "opencood", "--no-progress"]) == 0
    return out


def test_simulate_opencood_import_evaluate_same_figures(tmp_path):
    """coid simulate --format opencood, then import-opencood: the methods that need no
    appearance score the imported set as they score the simulator's own shards."""
    from coid.eval.protocol import evaluate
    from coid.matchers.registry import get_matcher

    out = _simulate_opencood(tmp_path, "--scenarios", "tee,cross", "--pairs", "6",
                             "--pairs-per-run", "2")
    assert sorted(p.name for p in (out / "opencood").iterdir()) == ["0000", "0001", "0002"]
    back = _import(tmp_path, "opencood", out / "opencood")
    own = npz.load(out)
    assert len(back) == len(own) == 6 and back.runs() == own.runs()
    for p, q in zip(own.pairs(), back.pairs()):
        np.testing.assert_array_equal(p.a.object_id, q.a.object_id)
        np.testing.assert_allclose(p.b.bev, q.b.bev, atol=1e-4)
    noapp = str(Path(__file__).parents[1] / "src/coid/checkpoints/coid-noapp.npz")
    for method, kw in (("gnss", {}), ("gnss-consensus", {}), ("geometric-nognss", {}),
                       ("coid", {"checkpoint": noapp})):
        figures = [{k: ev.summary[k] for k in ("threshold", "precision", "recall", "f1")}
                   for ev in (evaluate(get_matcher(method, **kw), ps, n_boot=0, breakdown=False,
                                       show=False) for ps in (own, back))]
        assert figures[0] == figures[1], method


def test_simulate_opencood_writes_every_agent_of_a_scene(tmp_path):
    """With --agents 3 each timestamp has three CAV files, and the import yields every agent
    pair of the scene, as the simulator's own shards do."""
    out = _simulate_opencood(tmp_path, "--scenarios", "cross", "--pairs", "2", "--agents", "3")
    frames: dict[tuple, int] = {}
    for f in (out / "opencood").glob("*/*/*.yaml"):
        frames[(f.parts[-3], f.stem)] = frames.get((f.parts[-3], f.stem), 0) + 1
    assert len(frames) == 2 and set(frames.values()) == {3}
    back = _import(tmp_path, "opencood", out / "opencood")
    own = npz.load(out)
    assert len(back) == len(own) == 6 and back.multi_agent and own.multi_agent
    assert [(p.a.meta["agent_id"], p.b.meta["agent_id"]) for p in back.pairs()] == \
        [(1, 2), (1, 3), (2, 3)] * 2
    assert sorted(p.ground_truth().shape[0] for p in back.pairs()) == \
        sorted(p.ground_truth().shape[0] for p in own.pairs())
