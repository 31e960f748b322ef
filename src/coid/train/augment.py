"""Training-time augmentation that keeps the problem intact: the same objects, the same ground
truth (it follows the detections kept), another view of them.

- in-plane rotation of each side's camera frame about the camera's vertical axis (camera y, which
  points down): camera-frame positions turn, world positions do not;
- GNSS noise as a rigid error of each side's world positions: a yaw about the world vertical
  (z up) through the vehicle's GNSS position, then an x-y shift, as a pose error moves them;
- dropped detections, each object with probability p, at least one kept per side.

Every draw comes from the generator it is given, which the training loop seeds with (seed, epoch,
pair), so a pair's augmentation is drawn afresh each epoch and a resumed run draws the same.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from coid.data.types import Observation, Pair

# the training config's keys, with the defaults that leave training unaugmented
AUG_DEFAULTS = {"aug_rotate_deg": 0.0, "aug_gnss_xy_m": 0.0, "aug_gnss_yaw_deg": 0.0,
                "aug_drop": 0.0}
_ROWS = ("features", "pos", "pos_world", "pix", "label", "object_id", "pos_world_clean")


def active(cfg: dict) -> bool:
    return any(float(cfg.get(k, 0.0)) > 0 for k in AUG_DEFAULTS)


def rotate_camera(obs: Observation, angle: float) -> Observation:
    """Camera frame turned by ``angle`` (radians) about its vertical axis y."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], np.float32)
    return dataclasses.replace(obs, pos=(np.asarray(obs.pos, np.float32) @ R.T))


def gnss_error(obs: Observation, dx: float, dy: float, yaw: float) -> Observation:
    """World positions moved rigidly: yaw (radians) about the vertical through the GNSS position
    (the objects' centroid where no pose is known), then a shift (dx, dy) in metres."""
    if obs.pos_world is None:
        return obs
    pw = np.asarray(obs.pos_world, np.float64)
    centre = (np.asarray(obs.gnss_pose)[:3, 3] if obs.gnss_pose is not None
              else pw.mean(0) if len(pw) else np.zeros(3))
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = centre - T[:3, :3] @ centre + [dx, dy, 0.0]
    moved = pw @ T[:3, :3].T + T[:3, 3]
    pose = None if obs.gnss_pose is None else T @ np.asarray(obs.gnss_pose, np.float64)
    return dataclasses.replace(obs, pos_world=moved.astype(np.float32), gnss_pose=pose)


def drop(obs: Observation, keep: np.ndarray) -> Observation:
    """Only the detections where ``keep`` [n] is true."""
    return dataclasses.replace(obs, **{k: np.asarray(getattr(obs, k))[keep] for k in _ROWS
                                       if getattr(obs, k) is not None})


def augment(pair: Pair, cfg: dict, rng: np.random.Generator) -> Pair:
    """One augmented draw of ``pair`` under the config's ``aug_*`` keys."""
    sides = []
    for obs in (pair.a, pair.b):
        if cfg["aug_drop"] > 0 and len(obs) > 1:
            keep = rng.random(len(obs)) >= cfg["aug_drop"]
            if not keep.any():  # an empty graph has no Delaunay; keep one detection
                keep[rng.integers(len(obs))] = True
            obs = drop(obs, keep)
        if cfg["aug_rotate_deg"] > 0:
            deg = cfg["aug_rotate_deg"]
            obs = rotate_camera(obs, np.deg2rad(rng.uniform(-deg, deg)))
        if cfg["aug_gnss_xy_m"] > 0 or cfg["aug_gnss_yaw_deg"] > 0:
            dx, dy = rng.normal(0.0, cfg["aug_gnss_xy_m"], 2)
            obs = gnss_error(obs, dx, dy, np.deg2rad(rng.normal(0.0, cfg["aug_gnss_yaw_deg"])))
        sides.append(obs)
    return dataclasses.replace(pair, a=sides[0], b=sides[1])
