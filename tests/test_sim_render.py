"""A small scene renders the expected instance ids, z-depths and colours at known pixels."""

import numpy as np
import pytest

pytest.importorskip("open3d")

from coid.sim import meshes as M  # noqa: E402
from coid.sim.render import Camera, Frame, camera_pose, pixel_grid, render_full  # noqa: E402


def small_scene():
    # camera at the origin 2 m up, looking north (+y); a red box 20 m ahead straight on, a
    # white one 10 m ahead to the right, ground below
    ground = M.box(-100, 100, -100, 100, -0.05, 0.0, [0.3, 0.3, 0.3])
    red = M.box(-1, 1, 19, 21, 0, 4, [1, 0, 0])  # front face at y = 19
    white = M.box(4, 6, 10, 12, 0, 4, [1, 1, 1])  # front face at y = 10
    mesh = M.Mesh.concat([ground, red, white])
    inst = np.concatenate([np.zeros(12), np.full(12, 7), np.full(12, 9)])
    return Frame(mesh, inst), camera_pose(0, 0, np.pi / 2, 2.0)


def test_instances_depth_at_known_pixels():
    frame, pose = small_scene()
    cam = Camera(320, 180, 90.0)  # f = 160 px, centre (160, 90)
    K = cam.intrinsics
    f = K[0, 0]
    # the image centre looks straight ahead: the red box's face, z = 19
    # a point at (x=5, y=10, z=2): right 5 m, ahead 10 m, at camera height -> u = 160 + f/2
    uv = np.array([[160.0, 90.0], [160 + f * 5 / 10, 90.0], [160.0, 10.0], [160.0, 170.0]])
    out = frame.cast(pose, K, uv)
    assert out["instance"].tolist()[:2] == [7, 9]
    assert out["instance"][2] == 0 and np.isinf(out["depth"][2])  # sky
    assert out["instance"][3] == 0 and np.isfinite(out["depth"][3])  # the ground
    # z-depth, not ray length: the off-axis ray to the white face reads 10, not hypot(5, 10)
    np.testing.assert_allclose(out["depth"][:2], [19.0, 10.0], atol=1e-3)
    # ground: the ray through row 170 drops 80/f per metre ahead: hits at z = 2 f / 80
    np.testing.assert_allclose(out["depth"][3], 2.0 * f / 80, rtol=1e-3)
    assert out["colour"][0, 0] > 0.4 and out["colour"][0, 1] < 0.05  # red, shaded


def test_full_render_matches_sparse_rays():
    frame, pose = small_scene()
    cam = Camera(64, 36, 90.0)
    full = render_full(frame, pose, cam)
    sparse = frame.cast(pose, cam.intrinsics, pixel_grid(0, 0, 64, 36, 64, 36))
    np.testing.assert_array_equal(full["instance"].ravel(), sparse["instance"])
    assert full["rgb"].shape == (36, 64, 3) and full["rgb"].dtype == np.uint8
    assert set(np.unique(full["instance"])) == {0, 7, 9}


def test_camera_pose_axes():
    T = camera_pose(3, 4, 0.0, 2.0)  # looking east
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)  # forward
    np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-12)  # right = south
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # down
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)


def test_sparse_observation_matches_full_render():
    """The simulator's rays (coarse grid, per-box grids, crops) give what observe() computes on
    the full rendered image with the same boxes and instance masks."""
    from coid.observation.camera import Detections, observe
    from coid.sim.generate import _corners
    from coid.sim.sensor import ObjectInfo, SensorConfig, detect, observe_detections

    rng = np.random.default_rng(3)
    ground = M.box(-100, 100, -100, 100, -0.05, 0.0, [0.3, 0.3, 0.3])
    parts, inst, objects = [ground], [np.zeros(12)], {}
    for oid, (kind, x, y, yaw) in enumerate([("car", -3, 14, 0.3), ("bus", 6, 30, 1.2),
                                             ("person", 1, 9, 0.0), ("van", -8, 25, 2.0)], 1):
        m = M.vehicle(kind, rng)
        parts.append(M.Mesh(m.placed(x, y, yaw), m.f, m.c))
        inst.append(np.full(len(m.f), oid))
        objects[oid] = ObjectInfo(M.KINDS[kind][0], _corners(kind, x, y, yaw))
    frame = Frame(M.Mesh.concat(parts), np.concatenate(inst))
    pose = camera_pose(0, 0, np.pi / 2, 2.4)
    cfg = SensorConfig(width=640, height=360, image_noise=0.0, box_jitter=0.0, miss_rate=0.0)
    dets = detect(frame, pose, objects, cfg, rng)
    assert sorted(d.oid for d in dets) == [1, 2, 3, 4]
    sparse = observe_detections(frame, pose, dets, cfg, rng)
    full = render_full(frame, pose, cfg.camera)
    det = Detections(np.array([d.box for d in dets]), np.array([d.label for d in dets]),
                     np.array([d.oid for d in dets]), [full["instance"] == d.oid for d in dets])
    ref = observe(full["rgb"], full["depth"], det, cfg.camera.intrinsics, sparse.gnss_pose)
    np.testing.assert_allclose(sparse.pos, ref.pos, atol=0.05)
    np.testing.assert_allclose(sparse.pos_world, ref.pos_world, atol=0.05)
    fa = sparse.features / np.linalg.norm(sparse.features, axis=1, keepdims=True)
    fb = ref.features / np.linalg.norm(ref.features, axis=1, keepdims=True)
    same = 1 - (fa * fb).sum(1)
    other = 1 - fa @ fb.T
    assert same.max() < 0.1  # ray positions differ from pixel centres by under half a pixel
    assert same.max() < np.min(other[~np.eye(len(dets), dtype=bool)])


def test_coarse_grid_culled_by_screen_boxes_finds_the_same_candidates():
    """Casting the coarse grid only inside the objects' screen boxes (mesh extents projected,
    clipped at the camera plane) finds exactly what the whole grid finds, for objects in front,
    beside (straddling the camera plane) and behind the camera."""
    from coid.sim.sensor import ObjectInfo, SensorConfig, candidates, mesh_extent

    rng = np.random.default_rng(5)
    ground = M.box(-100, 100, -100, 100, -0.05, 0.0, [0.3, 0.3, 0.3])
    parts, inst, objects = [ground], [np.zeros(12)], {}
    placements = [("car", -3, 14, 0.3), ("bus", 6, 30, 1.2), ("person", 1, 9, 0.0),
                  ("car", 3.5, 0.5, np.pi / 2), ("truck", -4, -1, np.pi / 2), ("van", 0, -12, 0)]
    for oid, (kind, x, y, yaw) in enumerate(placements, 1):
        m = M.vehicle(kind, rng)
        v = m.placed(x, y, yaw)
        parts.append(M.Mesh(v, m.f, m.c))
        inst.append(np.full(len(m.f), oid))
        objects[oid] = ObjectInfo(M.KINDS[kind][0], np.zeros((8, 3)), mesh_extent(v))
    frame = Frame(M.Mesh.concat(parts), np.concatenate(inst))
    pose = camera_pose(0, 0, np.pi / 2, 2.4)
    cfg = SensorConfig(width=640, height=360, min_area=50.0)
    culled = candidates(frame, pose, objects, cfg)
    rays = frame.rays_cast
    full = candidates(frame, pose, {k: ObjectInfo(o.label, o.corners) for k, o in
                                    objects.items()}, cfg)
    assert [k for k, _ in culled] == [k for k, _ in full]
    assert {1, 2, 3, 4, 5} <= {k for k, _ in full}  # the straddling car and truck are seen
    for (_, a), (_, b) in zip(culled, full, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rays < frame.rays_cast - rays  # fewer rays than the whole grid
