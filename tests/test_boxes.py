"""3D boxes and the frame tag as observation data: the bird's-eye plane of each frame, the NPZ and
JSON forms (older files unchanged), and ``coid.observe_boxes``."""

import json

import numpy as np
import pytest

import coid
from coid.data import DataError, load, save
from coid.data.npz import from_pairs
from coid.data.types import Observation, Pair, bev_basis
from conftest import make_pair, rot2

# lidar (x forward, y left, z up) from camera (x right, y down, z forward) coordinates
CAM_TO_LIDAR = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])


def scene(seed=0, n=8):
    """n boxes in a camera frame: [n, 7] x, y, z, l, w, h, yaw (yaw about +y, down)."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-20, 20, n), rng.uniform(0.5, 1.8, n),
                            rng.uniform(4, 45, n), rng.uniform(3.5, 5.5, n),
                            rng.uniform(1.6, 2.1, n), rng.uniform(1.4, 1.9, n),
                            rng.uniform(-np.pi, np.pi, n)])


def to_lidar(cam_boxes):
    """The same boxes in a lidar frame at the camera's origin; the yaw is found from the length
    axis, so that the test does not assume the rule it checks."""
    out = cam_boxes.copy()
    out[:, :3] = cam_boxes[:, :3] @ CAM_TO_LIDAR.T
    axis_cam = np.column_stack([np.cos(cam_boxes[:, 6]), np.zeros(len(out)),
                                -np.sin(cam_boxes[:, 6])])  # KITTI's length axis at rotation_y
    axis = axis_cam @ CAM_TO_LIDAR.T
    out[:, 6] = np.arctan2(axis[:, 1], axis[:, 0])
    return out


def test_bev_height_and_heading_are_the_same_in_either_frame():
    cam = coid.observe_boxes(scene(), "camera")
    lid = coid.observe_boxes(to_lidar(scene()), "lidar")
    np.testing.assert_allclose(lid.bev, cam.bev, atol=1e-5)
    np.testing.assert_allclose(lid.height, cam.height, atol=1e-5)
    np.testing.assert_allclose(np.cos(lid.heading - cam.heading), 1.0, atol=1e-6)
    np.testing.assert_allclose(cam.bev, scene()[:, [0, 2]].astype(np.float32))  # x right, z fwd
    np.testing.assert_allclose(cam.height, -scene()[:, 1].astype(np.float32))  # up positive
    # the length axis in the plane is (cos, sin) of the heading
    axis = np.column_stack([np.cos(scene()[:, 6]), -np.sin(scene()[:, 6])])  # camera (x, z)
    np.testing.assert_allclose(np.column_stack([np.cos(cam.heading), np.sin(cam.heading)]), axis,
                               atol=1e-6)


@pytest.mark.parametrize("frame", ["camera", "lidar"])
def test_a_rotation_about_the_vertical_is_a_proper_rotation_in_the_plane(frame):
    basis = bev_basis(frame)
    assert np.isclose(np.linalg.det(basis), 1.0)
    up = basis[2]  # the vertical axis in sensor coordinates
    ang = 0.7
    k = np.array([[0, -up[2], up[1]], [up[2], 0, -up[0]], [-up[1], up[0], 0]])
    rot = np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * k @ k  # Rodrigues, about up
    p = np.random.default_rng(1).normal(size=(5, 3))
    obs, moved = (Observation(np.zeros((5, 0)), q, frame=frame) for q in (p, p @ rot.T))
    np.testing.assert_allclose(moved.bev, obs.bev @ rot2(np.degrees(ang)).T, atol=1e-9)
    np.testing.assert_allclose(moved.height, obs.height, atol=1e-9)


def test_observe_boxes_world_positions_labels_and_checks():
    boxes = to_lidar(scene(n=4))
    pose = np.eye(4)
    pose[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    pose[:3, 3] = [100.0, -5.0, 1.8]
    obs = coid.observe_boxes(boxes, "lidar", pose, ["car", "pedestrian", 7, "truck"])
    np.testing.assert_allclose(obs.pos_world, boxes[:, :3] @ pose[:3, :3].T + pose[:3, 3],
                               rtol=1e-6)
    assert obs.label.tolist() == [2, 0, 7, 7] and obs.frame == "lidar"
    assert obs.features.shape == (4, 0) and obs.has_boxes
    np.testing.assert_allclose(obs.box_size, boxes[:, 3:6], rtol=1e-6)
    for bad, why in (((boxes[:, :6], "lidar"), "expected \\[n, 7\\]"),
                     ((boxes, "radar"), "frame 'radar'"),
                     ((np.where(np.arange(7) == 3, -1.0, boxes), "lidar"), "negative")):
        with pytest.raises(DataError, match=why):
            coid.observe_boxes(*bad)
    with pytest.raises(DataError, match="unknown class name 'tram'"):
        coid.observe_boxes(boxes, "lidar", labels=["car", "car", "car", "tram"])


def box_pair(frame_a="camera", frame_b="camera", seed=0):
    """Two views of one street, boxes included: b's sensor is a's turned by 35 deg and moved."""
    pair = make_pair(seed=seed)
    out = []
    for obs, yaw, frame in ((pair.a, 0.0, frame_a), (pair.b, np.radians(35.0), frame_b)):
        ids = obs.object_id
        heading = np.array([np.random.default_rng(i + 7).uniform(-3, 3) for i in ids]) - yaw
        cam = np.column_stack([obs.pos, np.tile([4.5, 1.8, 1.5], (len(obs), 1)), -heading])
        o = coid.observe_boxes(cam if frame == "camera" else to_lidar(cam), frame,
                               labels=obs.label, object_ids=ids)
        out.append(o)
    return Pair(out[0], out[1], 0, "000", "0000")


def test_npz_round_trip_of_boxes_and_frames(tmp_path):
    pairs = [box_pair("lidar", "camera", s) for s in range(3)]
    save(tmp_path / "boxes.npz", from_pairs(pairs))
    ps = load(tmp_path / "boxes.npz")
    assert int(ps.array("format_version")) == 2
    for got, want in zip(ps.pairs(), pairs):
        for g, w in ((got.a, want.a), (got.b, want.b)):
            assert g.frame == w.frame
            np.testing.assert_array_equal(g.box_size, w.box_size)
            np.testing.assert_array_equal(g.box_yaw, w.box_yaw)


def test_a_version_1_file_loads_unchanged(tmp_path):
    """A file written before boxes existed: no frame, no boxes, format_version 1."""
    pairs = [make_pair(seed=s) for s in range(2)]
    arrays = from_pairs(pairs)
    assert not {"box_size", "box_yaw", "frame"} & set(arrays)
    np.savez(tmp_path / "v1.npz", **arrays, format_version=np.int64(1))
    for got, want in zip(load(tmp_path / "v1.npz").pairs(), pairs):
        assert got.a.frame == "camera" and got.a.box_size is None and not got.b.has_boxes
        np.testing.assert_array_equal(got.a.bev, want.a.pos[:, [0, 2]])


@pytest.mark.parametrize("change, why", [
    (lambda a: a.pop("box_yaw"), "without the other"),
    (lambda a: a.update(frame=np.array(["camera", "radar"] * 3)), "'frame' holds"),
    (lambda a: a.update(box_size=-a["box_size"]), "negative"),
    (lambda a: a.update(box_size=a["box_size"][:, :2]), "expected \\[N, 3\\]"),
])
def test_malformed_box_arrays_are_refused(tmp_path, change, why):
    arrays = from_pairs([box_pair("lidar", "camera", s) for s in range(3)])
    change(arrays)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(DataError, match=why):
        load(tmp_path / "bad.npz")


def test_json_observation_with_boxes_follows_the_schema():
    jsonschema = pytest.importorskip("jsonschema")
    from coid.data.jsonio import SCHEMAS

    schema = json.loads((SCHEMAS / "observation.schema.json").read_text())
    obs = coid.observe_boxes(to_lidar(scene(n=3)), "lidar")
    d = {"pos": obs.pos.tolist(), "box_size": obs.box_size.tolist(),
         "box_yaw": obs.box_yaw.tolist(), "frame": "lidar"}
    jsonschema.validate(d, schema)
    back = coid.observation_from_dict(d)
    assert back.frame == "lidar"
    np.testing.assert_array_equal(back.box_yaw, obs.box_yaw)
    np.testing.assert_allclose(back.bev, obs.bev)
    for bad in ({**d, "frame": "radar"}, {k: v for k, v in d.items() if k != "box_yaw"},
                {**d, "box_size": [[-1, 1, 1]] * 3}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema)
        with pytest.raises(DataError):
            coid.observation_from_dict(bad)


@pytest.mark.parametrize("method", ["coid-nognss", "geometric-nognss"])
def test_a_lidar_observation_needs_no_conversion(method):
    """The same pair given in lidar frames gets the camera-frame pair's answer."""
    cam, lid = box_pair("camera", "camera"), box_pair("lidar", "lidar")
    got, want = coid.match(lid.a, lid.b, method), coid.match(cam.a, cam.b, method)
    assert [(m["a"], m["b"]) for m in got["matches"]] == [(m["a"], m["b"]) for m in want["matches"]]
    truth = {tuple(p) for p in cam.ground_truth().tolist()}
    assert len(truth & {(m["a"], m["b"]) for m in got["matches"]}) >= 5


def sensor_pose(frame, yaw_deg, t):
    """[4, 4] sensor-to-world: a vehicle at t (world x-y) heading yaw_deg, sensor 1.6 m up."""
    g = np.eye(4)
    rz = np.eye(3)
    rz[:2, :2] = rot2(yaw_deg)
    g[:3, :3] = rz @ (CAM_TO_LIDAR if frame == "camera" else np.eye(3))
    g[:3, 3] = [t[0], t[1], 1.6]
    return g


@pytest.mark.parametrize("frames", [("camera", "camera"), ("lidar", "camera"), ("lidar", "lidar")])
@pytest.mark.parametrize("method", ["coid", "coid-nognss", "geometric-nognss"])
def test_the_answer_gives_the_transform_between_the_sensors(frames, method):
    rng = np.random.default_rng(3)
    world = np.column_stack([rng.uniform(5, 40, 9), rng.uniform(-12, 12, 9), rng.uniform(0, 1, 9)])
    poses = [sensor_pose(frames[0], 0.0, (0, 0)), sensor_pose(frames[1], 30.0, (6.0, -4.0))]
    obs = []
    for frame, g, keep in zip(frames, poses, (slice(0, 8), slice(1, 9))):
        p = (world[keep] - g[:3, 3]) @ g[:3, :3]  # world -> sensor
        d = np.array([1.0, 0, 0]) @ g[:3, :3]  # every box along world x, in this sensor
        yaw = np.arctan2(d[1], d[0]) if frame == "lidar" else np.arctan2(-d[2], d[0])
        boxes = np.column_stack([p, np.tile([4.5, 1.8, 1.5, yaw], (len(p), 1))])
        obs.append(coid.observe_boxes(boxes, frame, g, labels=[2] * len(p)))
    pose = coid.match(*obs, method)["relative_pose"]
    t_ab = np.asarray(pose["sensor_a_to_b"])
    want = np.linalg.inv(poses[1]) @ poses[0]
    np.testing.assert_allclose(t_ab, want, atol=0.05)


def test_concat_keeps_the_frames_of_tagged_and_untagged_parts(tmp_path):
    from coid.data.npz import concat

    save(tmp_path / "lidar.npz", from_pairs([box_pair("lidar", "lidar")]))
    save(tmp_path / "camera.npz", from_pairs([box_pair("camera", "camera")]))  # untagged
    both = concat([load(tmp_path / "lidar.npz"), load(tmp_path / "camera.npz")], "both")
    assert [(p.a.frame, p.b.frame) for p in both.pairs()] == [("lidar", "lidar"),
                                                              ("camera", "camera")]


def test_simulate_takes_the_box_noise_flags():
    import argparse

    from coid.sim.cli import add_parser, config_from_args

    sub = argparse.ArgumentParser().add_subparsers()
    add_parser(sub)
    parse = sub.choices["simulate"].parse_args
    assert config_from_args(parse(["--out", "x"])).sensor == {}  # defaults: config.json as before
    cfg = config_from_args(parse(["--out", "x", "--box-yaw-noise", "2", "--box-size-noise", "0"]))
    assert cfg.sensor == {"box_yaw_noise_deg": 2.0, "box_size_noise": 0.0}
    with pytest.raises(SystemExit):
        parse(["--out", "x", "--box-size-noise", "-1"])
