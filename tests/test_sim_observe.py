"""The observation builder, the HOG feature and the GNSS noise model."""

import numpy as np
import pytest

from coid.observation.camera import Detections, observe
from coid.observation.hog import hog48
from coid.sim import gnss
from coid.sim.render import camera_pose


def test_hog_matches_scikit_image():
    feature = pytest.importorskip("skimage.feature")
    rng = np.random.default_rng(0)
    crops = rng.random((6, 48, 48))
    crops[:2] = np.round(crops[:2] * 3) / 3  # flat patches and steps: orientation bin edges
    ours = hog48(crops)
    ref = np.stack([feature.hog(c, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2),
                                block_norm="L2-Hys") for c in crops])
    np.testing.assert_allclose(ours, ref, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 5.0, atol=1e-4)  # as CAD's rows


def test_observe_positions_and_frames():
    H, W = 90, 160
    K = np.array([[80.0, 0, 80], [0, 80.0, 45], [0, 0, 1]])
    depth = np.full((H, W), np.inf, np.float32)
    depth[30:60, 100:140] = 12.0  # an object right of centre, 12 m ahead
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[30:60, 100:140] = 200
    pose = camera_pose(10.0, 20.0, np.pi / 2, 2.0)  # looking north from (10, 20)
    det = Detections(np.array([[100, 30, 140, 60]]), np.array([2]), ids=np.array([5]))
    o = observe(rgb, depth, det, K, pose)
    assert len(o) == 1 and o.object_id.tolist() == [5] and o.label.tolist() == [2]
    u, v = 120.0, 45.0
    np.testing.assert_allclose(o.pix[0], [u, v])
    np.testing.assert_allclose(o.pos[0], [(u - 80) / 80 * 12, 0.0, 12.0], atol=1e-5)
    # camera right is east when looking north: world x = 10 + 6, y = 20 + 12, z = 2 (camera height)
    np.testing.assert_allclose(o.pos_world[0], [16.0, 32.0, 2.0], atol=1e-4)
    assert o.features.shape == (1, 900)


def test_observe_drops_boxes_without_depth():
    K = np.array([[80.0, 0, 80], [0, 80.0, 45], [0, 0, 1]])
    depth = np.full((90, 160), np.inf, np.float32)
    o = observe(np.zeros((90, 160, 3)), depth, {"boxes": [[10, 10, 30, 30]], "labels": [0]}, K,
                np.eye(4))
    assert len(o) == 0 and o.meta["dropped"] == [0]


def test_gnss_noise_spread():
    rng = np.random.default_rng(1)
    clean = camera_pose(5.0, -3.0, 0.7, 2.4)
    poses = np.stack([gnss.noisy_pose(clean, rng) for _ in range(20000)])
    d = poses[:, :3, 3] - clean[:3, 3]
    # N(0, 1.2 m) on each map axis: the sample spread within 3 % (20,000 draws: ~0.5 % error)
    np.testing.assert_allclose(d[:, :2].std(0), [1.2, 1.2], rtol=0.03)
    np.testing.assert_allclose(d[:, :2].mean(0), [0, 0], atol=0.05)
    assert np.abs(d[:, 2]).max() == 0  # no altitude noise (none in CAD)
    fwd = poses[:, :3, 2]
    yaw_err = np.degrees(np.arctan2(fwd[:, 1], fwd[:, 0]) - 0.7)
    np.testing.assert_allclose(yaw_err.std(), 0.2, rtol=0.03)
    np.testing.assert_allclose(poses[:, 2, 2], clean[2, 2], atol=1e-12)  # still level
    for R in poses[:50, :3, :3]:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_gnss_resample_keeps_camera_frame_and_clean_truth():
    K = np.array([[80.0, 0, 80], [0, 80.0, 45], [0, 0, 1]])
    depth = np.full((90, 160), 15.0, np.float32)
    clean = camera_pose(0.0, 0.0, 0.3, 2.4)
    rng = np.random.default_rng(2)
    o = observe(np.zeros((90, 160, 3)), depth, {"boxes": [[10, 10, 40, 40], [90, 20, 150, 70]],
                                                  "labels": [2, 0]}, K,
                gnss.noisy_pose(clean, rng), clean_pose=clean)
    np.testing.assert_allclose(o.pos_world_clean, o.pos @ clean[:3, :3].T + clean[:3, 3],
                               atol=1e-4)
    r = gnss.resample(o, rng, sigma_xy=3.0)
    np.testing.assert_array_equal(r.pos, o.pos)
    np.testing.assert_array_equal(r.pos_world_clean, o.pos_world_clean)
    R, t = r.gnss_pose[:3, :3], r.gnss_pose[:3, 3]
    np.testing.assert_allclose(r.pos_world, o.pos @ R.T + t, atol=1e-4)
    assert not np.allclose(r.pos_world, o.pos_world)
