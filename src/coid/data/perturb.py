"""Controlled perturbations of a pair set's geometry: depth noise along the camera rays and a
fresh GNSS pose error, for the robustness studies.

Everything works on the flat arrays of ``npz.to_arrays`` and returns new arrays (the input is
never modified). World positions are carried by each graph's camera-to-world pose: the stored
``gnss_pose`` where the data has one, otherwise the pose an orthogonal Procrustes fit of ``pos``
onto ``pos_world`` recovers (on CAD ``pos_world = R pos + t`` holds exactly within each graph, R
orthogonal of determinant -1: the world frame is CARLA's left-handed one).

Noise is drawn once per seed as standard normals and scaled by the level, so the studies use
common random numbers: a curve over levels is smooth, and level 0 leaves the data unchanged.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import DataError, common_ids


def procrustes(src: np.ndarray, dst: np.ndarray, det: float | None = None):
    """(R, t) minimising |R src + t - dst| over orthogonal R, of determinant ``det`` if given.

    Points are rows. With ``det`` None the best orthogonal matrix is taken (a reflection where it
    fits better); fixing the sign keeps the fit unique when the points are (nearly) coplanar, as
    street objects are, whose reflection through their own plane would fit as well.
    """
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    cs, cd = src.mean(0), dst.mean(0)
    u, _, vt = np.linalg.svd((dst - cd).T @ (src - cs))
    d = np.ones(src.shape[1])
    if det is not None:
        d[-1] = np.sign(det) * np.sign(np.linalg.det(u @ vt))
    r = (u * d) @ vt
    return r, cd - r @ cs


def graph_slices(graph_ptr: np.ndarray) -> list[slice]:
    return [slice(int(a), int(b)) for a, b in zip(graph_ptr[:-1], graph_ptr[1:])]


def camera_poses(arrays: dict, pose_key: str = "gnss_pose", world_key: str = "pos_world"):
    """[G, 3, 3] rotations, [G, 3] translations and [G] max residuals (m) of every graph's
    camera-to-world pose: ``arrays[pose_key]`` where present, otherwise fit ``pos`` ->
    ``arrays[world_key]`` with the determinant sign most graphs of the set have."""
    ptr = arrays["graph_ptr"]
    n_graphs = len(ptr) - 1
    if pose_key in arrays:
        pose = np.asarray(arrays[pose_key], np.float64)
        rot, trans = pose[:, :3, :3], pose[:, :3, 3]
    else:
        pos = np.asarray(arrays["pos"], np.float64)
        world = np.asarray(arrays[world_key], np.float64)
        sl = graph_slices(ptr)
        free = [procrustes(pos[s], world[s]) for s in sl if s.stop - s.start >= 3]
        signs = [np.sign(np.linalg.det(r)) for r, _ in free]
        det = 1.0 if not signs or sum(signs) >= 0 else -1.0
        rot, trans = np.tile(np.eye(3), (n_graphs, 1, 1)), np.zeros((n_graphs, 3))
        for g, s in enumerate(sl):
            if s.stop - s.start >= 3:
                rot[g], trans[g] = procrustes(pos[s], world[s], det)
            elif s.stop > s.start:  # too few points for a rotation: translation only
                trans[g] = (world[s] - pos[s]).mean(0)
    pos = np.asarray(arrays["pos"], np.float64)
    world = np.asarray(arrays[world_key], np.float64)
    resid = np.zeros(n_graphs)
    for g, s in enumerate(graph_slices(ptr)):
        if s.stop > s.start:
            resid[g] = np.abs(pos[s] @ rot[g].T + trans[g] - world[s]).max()
    return rot, trans, resid


def _graph_of_rows(graph_ptr: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(len(graph_ptr) - 1), np.diff(graph_ptr))


def depth_normals(n_objects: int, seed: int) -> np.ndarray:
    """[N] standard normals, one per object, for ``add_depth_noise``."""
    return np.random.default_rng([seed, 17]).standard_normal(n_objects)


def add_depth_noise(arrays: dict, sigma: float, eps: np.ndarray, poses=None,
                    min_range: float = 0.5) -> dict:
    """Each object's range from its camera moved by ``sigma * eps`` metres along its ray.

    ``pos`` changes along the camera ray (its direction is kept); ``pos_world`` (and
    ``pos_world_clean`` through ``clean_pose`` where present) move by the pose-rotated
    displacement, so ``pos_world = R pos + t`` still holds with the graph's pose. ``poses`` is
    ``camera_poses(arrays)``, computed if not given. Ranges stay above ``min_range``.
    """
    out = dict(arrays)
    if sigma == 0:
        return out
    pos = np.asarray(arrays["pos"], np.float64)
    r = np.linalg.norm(pos, axis=1)
    r_new = np.maximum(r + sigma * eps, min_range)
    delta = pos * (r_new / np.maximum(r, 1e-9) - 1.0)[:, None]
    out["pos"] = (pos + delta).astype(np.asarray(arrays["pos"]).dtype)
    g = _graph_of_rows(arrays["graph_ptr"])
    targets = [("pos_world", "gnss_pose")]
    if "pos_world_clean" in arrays:
        targets.append(("pos_world_clean", "clean_pose"))
    for world_key, pose_key in targets:
        if world_key not in arrays:
            continue
        if poses is not None and world_key == "pos_world":
            rot = poses[0]
        else:
            rot = camera_poses(arrays, pose_key, world_key)[0]
        moved = np.asarray(arrays[world_key], np.float64) + np.einsum("nij,nj->ni", rot[g], delta)
        out[world_key] = moved.astype(np.asarray(arrays[world_key]).dtype)
    return out


def _rz(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def gnss_normals(n_graphs: int, seed: int) -> np.ndarray:
    """[G, 3] standard normals (x, y, yaw), one row per graph, for ``add_gnss_noise``."""
    return np.random.default_rng([seed, 29]).standard_normal((n_graphs, 3))


def add_gnss_noise(arrays: dict, sigma: float, yaw_sigma_deg: float, z: np.ndarray,
                   centres: np.ndarray) -> dict:
    """A fresh GNSS error per graph (per vehicle and frame, rigid within the graph):
    ``sigma * z[:, :2]`` metres on world x and y and ``yaw_sigma_deg * z[:, 2]`` degrees of yaw
    about the camera position ``centres[g]``; ``pos_world`` and ``gnss_pose`` move with it."""
    out = dict(arrays)
    if sigma == 0 and yaw_sigma_deg == 0:
        return out
    rz = _rz(np.radians(yaw_sigma_deg) * z[:, 2])
    shift = np.zeros((len(z), 3))
    shift[:, :2] = sigma * z[:, :2]
    g = _graph_of_rows(arrays["graph_ptr"])
    w = np.asarray(arrays["pos_world"], np.float64)
    moved = np.einsum("nij,nj->ni", rz[g], w - centres[g]) + centres[g] + shift[g]
    out["pos_world"] = moved.astype(np.asarray(arrays["pos_world"]).dtype)
    if "gnss_pose" in arrays:
        pose = np.array(arrays["gnss_pose"], np.float64)
        pose[:, :3, :3] = rz @ pose[:, :3, :3]
        pose[:, :3, 3] = np.einsum("gij,gj->gi", rz, pose[:, :3, 3] - centres) + centres + shift
        out["gnss_pose"] = pose
    return out


def gnss_reference(arrays: dict) -> tuple[dict, str]:
    """World positions without relative GNSS error, and how they were obtained.

    With the clean poses of simulated data (``pos_world_clean``): those. Otherwise each pair's
    vehicle-b world positions are moved by the rigid x-y motion (yaw and shift) that best maps
    its covisible objects onto vehicle a's, from the ground truth: what remains is depth noise
    and the two views' different visible surfaces, and only the common error of both vehicles,
    to which matching in the world frame is blind.
    """
    out = dict(arrays)
    if "pos_world_clean" in arrays:
        out["pos_world"] = arrays["pos_world_clean"]
        if "clean_pose" in arrays:
            out["gnss_pose"] = arrays["clean_pose"]
        return out, "the clean poses of the simulation"
    if "scene_id" in arrays:  # the fit below pairs graphs 2k and 2k+1
        raise DataError("a multi-agent set without clean poses has no GNSS reference here")
    ptr = arrays["graph_ptr"]
    w = np.array(arrays["pos_world"], np.float64)
    ids = arrays["actor_id"]
    pose = np.array(arrays["gnss_pose"], np.float64) if "gnss_pose" in arrays else None
    for k in range((len(ptr) - 1) // 2):
        sa = slice(int(ptr[2 * k]), int(ptr[2 * k + 1]))
        sb = slice(int(ptr[2 * k + 1]), int(ptr[2 * k + 2]))
        gt = common_ids(ids[sa], ids[sb])
        if len(gt) == 0:
            continue
        a_xy, b_xy = w[sa][gt[:, 0], :2], w[sb][gt[:, 1], :2]
        if len(gt) >= 2:
            r2, t2 = procrustes(b_xy, a_xy, det=1.0)
        else:
            r2, t2 = np.eye(2), a_xy[0] - b_xy[0]
        w[sb, :2] = w[sb, :2] @ r2.T + t2
        if pose is not None:
            m = np.eye(3)
            m[:2, :2] = r2
            pose[2 * k + 1, :3, :3] = m @ pose[2 * k + 1, :3, :3]
            pose[2 * k + 1, :2, 3] = r2 @ pose[2 * k + 1, :2, 3] + t2
    out["pos_world"] = w.astype(np.asarray(arrays["pos_world"]).dtype)
    if pose is not None:
        out["gnss_pose"] = pose
    return out, "each pair's relative GNSS error removed by a rigid x-y fit of its true pairs"


def markov_gnss_normals(arrays: dict, runs: np.ndarray, frames: np.ndarray, tau_frames: float,
                        seed: int) -> np.ndarray:
    """[G, 3] standard normals for ``add_gnss_noise`` that drift over a run's frames instead of
    being drawn afresh: per vehicle (graph 2k: a, 2k+1: b) and run, a first-order Gauss-Markov
    process in frame order, correlation exp(-gap / tau_frames), stationary N(0, 1). ``runs``,
    ``frames`` [P]: each pair's run and frame number."""
    rng = np.random.default_rng([seed, 31])
    z = np.zeros((len(arrays["graph_ptr"]) - 1, 3))
    for run in np.unique(runs):
        ks = np.nonzero(runs == run)[0]
        ks = ks[np.argsort(frames[ks], kind="stable")]
        for side in (0, 1):
            last, prev = None, None
            for k in ks:
                e = rng.standard_normal(3)
                if last is None:
                    cur = e
                else:
                    rho = np.exp(-max(float(frames[k] - last), 0.0) / tau_frames)
                    cur = rho * prev + np.sqrt(1 - rho ** 2) * e
                z[2 * k + side], last, prev = cur, frames[k], cur
    return z
