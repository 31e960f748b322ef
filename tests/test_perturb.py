"""The noise studies' perturbations: depth along the camera rays, fresh GNSS pose errors, and
the Procrustes fit that recovers a camera pose from pos and pos_world."""

from __future__ import annotations

import numpy as np
import pytest

from coid.data import perturb
from coid.data.npz import from_pairs
from coid.sim.synthetic import generate_pairs


def random_rotation(rng, det=1.0):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.sign(np.linalg.det(q)) != np.sign(det):
        q[:, 0] *= -1
    return q


def street_points(rng, n=9):
    """Camera-frame objects of a level camera: nearly one plane (y is the height below it)."""
    return np.stack([rng.uniform(-20, 20, n), rng.uniform(1.3, 1.6, n),
                     rng.uniform(5, 50, n)], 1)


def cad_like(seed=0, n_pairs=4, det=-1.0):
    """Flat arrays whose world positions are R pos + t exactly, no stored pose (as CAD)."""
    rng = np.random.default_rng(seed)
    pos, world, ptr, ids, rots, trans = [], [], [0], [], [], []
    for k in range(n_pairs):
        for side in range(2):
            r = random_rotation(rng, det)
            t = rng.uniform(-100, 100, 3)
            p = street_points(rng, 8)
            pos.append(p)
            world.append(p @ r.T + t)
            ptr.append(ptr[-1] + len(p))
            ids.append(np.r_[np.arange(5), 100 * (side + 1) + np.arange(3)] + 1000 * k)
            rots.append(r)
            trans.append(t)
    arrays = {"graph_ptr": np.array(ptr), "pos": np.concatenate(pos).astype(np.float32),
              "pos_world": np.concatenate(world).astype(np.float32),
              "actor_id": np.concatenate(ids)}
    return arrays, np.array(rots), np.array(trans)


@pytest.mark.parametrize("det", [1.0, -1.0])
def test_procrustes_recovers_a_known_pose(det):
    rng = np.random.default_rng(1)
    r, t = random_rotation(rng, det), rng.normal(size=3) * 50
    p = rng.normal(size=(10, 3)) * 10
    r_fit, t_fit = perturb.procrustes(p, p @ r.T + t)
    np.testing.assert_allclose(r_fit, r, atol=1e-9)
    np.testing.assert_allclose(t_fit, t, atol=1e-7)
    r_fix, t_fix = perturb.procrustes(p, p @ r.T + t, det=det)
    np.testing.assert_allclose(r_fix, r, atol=1e-9)


def test_procrustes_with_the_sign_fixed_is_unique_for_coplanar_points():
    rng = np.random.default_rng(2)
    r, t = random_rotation(rng, -1.0), rng.normal(size=3) * 50
    p = street_points(rng)
    p[:, 1] = 1.5  # exactly one plane: a reflection through it fits as well
    r_fix, t_fix = perturb.procrustes(p, p @ r.T + t, det=-1.0)
    np.testing.assert_allclose(r_fix, r, atol=1e-8)
    np.testing.assert_allclose(t_fix, t, atol=1e-6)


def test_camera_poses_fit_every_graph_with_the_set_s_determinant():
    arrays, rots, trans = cad_like()
    rot, tr, resid = perturb.camera_poses(arrays)
    np.testing.assert_allclose(rot, rots, atol=1e-4)
    np.testing.assert_allclose(tr, trans, atol=1e-2)
    assert resid.max() < 1e-3


def test_depth_noise_keeps_points_on_their_camera_rays():
    arrays, rots, trans = cad_like()
    eps = perturb.depth_normals(len(arrays["pos"]), seed=3)
    out = perturb.add_depth_noise(arrays, 0.5, eps)
    p0, p1 = arrays["pos"].astype(float), out["pos"].astype(float)
    u0 = p0 / np.linalg.norm(p0, axis=1, keepdims=True)
    u1 = p1 / np.linalg.norm(p1, axis=1, keepdims=True)
    np.testing.assert_allclose(u1, u0, atol=1e-5)  # same direction from the camera
    np.testing.assert_allclose(np.linalg.norm(p1, axis=1) - np.linalg.norm(p0, axis=1),
                               0.5 * eps, atol=1e-4)
    g = np.repeat(np.arange(len(rots)), np.diff(arrays["graph_ptr"]))
    world = np.einsum("nij,nj->ni", rots[g], p1) + trans[g]
    np.testing.assert_allclose(out["pos_world"], world, atol=1e-3)  # carried to the world
    assert arrays["pos"] is not out["pos"]  # the input is left alone


def test_depth_noise_uses_stored_poses_and_moves_clean_positions_too():
    arrays = from_pairs(generate_pairs(12, seed=0))
    eps = perturb.depth_normals(len(arrays["pos"]), seed=0)
    out = perturb.add_depth_noise(arrays, 1.0, eps)
    g = np.repeat(np.arange(len(arrays["gnss_pose"])), np.diff(arrays["graph_ptr"]))
    for world, pose in (("pos_world", "gnss_pose"), ("pos_world_clean", "clean_pose")):
        r, t = arrays[pose][g, :3, :3], arrays[pose][g, :3, 3]
        np.testing.assert_allclose(out[world], np.einsum("nij,nj->ni", r, out["pos"]) + t,
                                   atol=2e-3)


def test_zero_noise_leaves_the_data_unchanged():
    arrays, _, _ = cad_like()
    eps = perturb.depth_normals(len(arrays["pos"]), 0)
    out = perturb.add_depth_noise(arrays, 0.0, eps)
    z = perturb.gnss_normals(len(arrays["graph_ptr"]) - 1, 0)
    out2 = perturb.add_gnss_noise(arrays, 0.0, 0.0, z, np.zeros((len(z), 3)))
    for o in (out, out2):
        for k, v in arrays.items():
            np.testing.assert_array_equal(o[k], v)


def test_gnss_noise_is_one_rigid_motion_per_graph_about_its_camera():
    arrays, rots, trans = cad_like(n_pairs=3)
    z = perturb.gnss_normals(len(rots), seed=5)
    out = perturb.add_gnss_noise(arrays, 2.0, 1.0, z, trans)
    for g, (a, b) in enumerate(zip(arrays["graph_ptr"][:-1], arrays["graph_ptr"][1:])):
        w0, w1 = arrays["pos_world"][a:b].astype(float), out["pos_world"][a:b].astype(float)
        d0 = np.linalg.norm(w0[:, None] - w0[None], axis=2)
        d1 = np.linalg.norm(w1[:, None] - w1[None], axis=2)
        np.testing.assert_allclose(d1, d0, atol=1e-3)  # rigid
        np.testing.assert_allclose(w1[:, 2], w0[:, 2], atol=1e-4)  # horizontal only
        yaw = np.radians(z[g, 2])
        rz = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        expect = (w0[:, :2] - trans[g, :2]) @ rz.T + trans[g, :2] + 2.0 * z[g, :2]
        np.testing.assert_allclose(w1[:, :2], expect, atol=1e-3)


def test_gnss_reference_on_consistent_views_aligns_true_pairs_exactly():
    rng = np.random.default_rng(7)
    world_obj = rng.uniform(-30, 30, (6, 2))
    ptr, pos, world, ids = [0], [], [], []
    for dx, dy, yaw in ((0, 0, 0), (2.0, -1.5, 0.02)):
        c, s = np.cos(yaw), np.sin(yaw)
        xy = world_obj @ np.array([[c, -s], [s, c]]).T + [dx, dy]
        world.append(np.c_[xy, np.ones(6)])
        pos.append(np.c_[world_obj[:, 0], np.full(6, 1.5), world_obj[:, 1] + 40])
        ids.append(np.arange(6))
        ptr.append(ptr[-1] + 6)
    arrays = {"graph_ptr": np.array(ptr), "pos": np.concatenate(pos),
              "pos_world": np.concatenate(world), "actor_id": np.concatenate(ids)}
    ref, _ = perturb.gnss_reference(arrays)
    np.testing.assert_allclose(ref["pos_world"][6:, :2], ref["pos_world"][:6, :2], atol=1e-9)


def test_gnss_reference_takes_the_clean_poses_of_simulated_data():
    arrays = from_pairs(generate_pairs(8, seed=1))
    ref, how = perturb.gnss_reference(arrays)
    np.testing.assert_array_equal(ref["pos_world"], arrays["pos_world_clean"])
    np.testing.assert_array_equal(ref["gnss_pose"], arrays["clean_pose"])
    assert "clean" in how


def test_cad_camera_poses_are_exact_and_left_handed():
    from coid.data.noise import subset
    from coid.data.npz import load, to_arrays
    from coid.data.types import common_ids
    from conftest import need_cad

    arrays = to_arrays(subset(load(need_cad()).select("084-087"), 60))
    rot, _, resid = perturb.camera_poses(arrays)
    assert resid.max() < 1e-4  # pos_world = R pos + t within every graph
    np.testing.assert_allclose(np.linalg.det(rot), -1.0, atol=1e-6)
    ref, _ = perturb.gnss_reference(arrays)
    ptr, ids = arrays["graph_ptr"], arrays["actor_id"]
    gaps_before, gaps_after = [], []
    for k in range(len(ptr) // 2):
        sa, sb = slice(ptr[2 * k], ptr[2 * k + 1]), slice(ptr[2 * k + 1], ptr[2 * k + 2])
        gt = common_ids(ids[sa], ids[sb])
        for w, gaps in ((arrays["pos_world"], gaps_before), (ref["pos_world"], gaps_after)):
            gaps.append(np.linalg.norm(w[sa][gt[:, 0], :2] - w[sb][gt[:, 1], :2], axis=1).mean())
    # true pairs 2.6 m apart as recorded, 0.6 m once the relative GNSS error is removed (the
    # rest: depth noise and the two views' different visible surfaces)
    assert np.mean(gaps_after) < 0.5 * np.mean(gaps_before)
