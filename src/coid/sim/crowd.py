"""Crowded synthetic pairs of N objects per side: how a matcher's cost grows with the scene.

Unlike ``synthetic`` (CAD-like intersections, 5-18 objects a view), a crowd pair scatters
objects uniformly at a fixed density (``area_per_object`` m² each, about dense urban traffic),
so the number of candidate partners within a few metres stays what it is in CAD while N grows
to LiDAR-scale scenes. A fraction ``covisible`` of each side's objects is seen by both; vehicle
b's camera is turned and shifted, its depth noisy, and both GNSS poses carry one rigid error.

    pair = crowd_pair(500, seed=0)
"""

from __future__ import annotations

import numpy as np

from coid.data.types import FEATURE_DIM, Observation, Pair

CLASSES = (0, 2, 7)  # person, car, truck
CLASS_P = (0.2, 0.7, 0.1)


def crowd_pair(n: int, seed: int = 0, covisible: float = 0.6, area_per_object: float = 60.0,
               depth_noise: float = 0.2, gnss_error: float = 2.0, features: bool = True) -> Pair:
    """One pair with ``n`` objects per side, ``round(covisible * n)`` of them seen by both.

    The world is a square of ``n_all * area_per_object`` m²; vehicle a's camera sits at its
    centre, b's 10 m away, turned by up to 180°. Camera frame: x right, y down, z forward.
    """
    rng = np.random.default_rng(seed)
    shared = int(round(covisible * n))
    n_all = shared + 2 * (n - shared)
    half = 0.5 * np.sqrt(n_all * area_per_object)
    world = rng.uniform(-half, half, (n_all, 2))
    label = rng.choice(CLASSES, n_all, p=CLASS_P).astype(np.int16)
    looks = rng.random((n_all, FEATURE_DIM)).astype(np.float32)
    idx_a = np.r_[np.arange(shared), shared + np.arange(n - shared)]
    idx_b = rng.permutation(np.r_[np.arange(shared), n + np.arange(n - shared)])
    offset = rng.normal(0, gnss_error, 2)  # one GNSS error, rigid over the pair
    poses = [(0.0, np.zeros(2)), (rng.uniform(-np.pi, np.pi), rng.normal(0, 10.0, 2))]
    obs = []
    for (yaw, origin), idx in zip(poses, (idx_a, idx_b)):
        c, s = np.cos(yaw), np.sin(yaw)
        local = (world[idx] - origin) @ np.array([[c, -s], [s, c]])  # world -> camera x-z
        local += depth_noise * rng.normal(size=local.shape)
        pos = np.stack([local[:, 0], rng.uniform(1, 2, len(idx)), local[:, 1]], 1)
        seen = local @ np.array([[c, s], [-s, c]]) + origin + offset  # back through GNSS
        pos_world = np.stack([seen[:, 0], seen[:, 1], np.zeros(len(idx))], 1)
        f = (np.clip(looks[idx] + 0.05 * rng.normal(size=(len(idx), FEATURE_DIM)), 0, None)
             if features else np.zeros((len(idx), 0), np.float32))
        obs.append(Observation(features=f.astype(np.float16), pos=pos.astype(np.float32),
                               pos_world=pos_world.astype(np.float32), label=label[idx],
                               object_id=idx.astype(np.int64)))
    return Pair(obs[0], obs[1], seed, "crowd", f"{seed:06d}")
