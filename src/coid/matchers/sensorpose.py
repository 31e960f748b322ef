"""The 4x4 transform between the two sensors' frames, from a matcher's relative pose.

A matcher estimates the pose in a plane: the bird's-eye plane of each sensor (``bird's-eye
a -> b``: b's bev = R a's bev + t) or the world's x-y (``world x-y correction``: b's world
positions = R a's + t). Either is lifted to 3D about the vertical axis, with the vertical offset
the matched objects' mean height difference (0 without matches), and expressed in the sensors'
own coordinates (``types.bev_basis`` for each frame, the GNSS poses for the world correction), so
that a camera and a lidar observation get their transform without the user converting axes.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Pair, bev_basis


def _lift(yaw_deg: float, t, dz: float) -> np.ndarray:
    y = np.radians(yaw_deg)
    m = np.eye(4)
    m[:2, :2] = [[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]]
    m[:3, 3] = [t[0], t[1], dz]
    return m


def _basis4(frame: str) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = bev_basis(frame)
    return m


def sensor_a_to_b(pair: Pair, pose: dict, matches: np.ndarray) -> np.ndarray | None:
    """[4, 4] T with b's sensor-frame point = T @ a's (homogeneous), or None where the pose is a
    world correction and a side has no GNSS pose.

    Args:
        pose: ``relative_pose`` as the matchers give it (``frame``, ``yaw_deg``, ``t``).
        matches: [k, 2] the matched index pairs (for the vertical offset).
    """
    i, j = (np.asarray(matches, np.int64).reshape(-1, 2).T if len(matches)
            else (np.zeros(0, np.int64),) * 2)
    if str(pose["frame"]).startswith("world"):
        ga, gb = pair.a.gnss_pose, pair.b.gnss_pose
        if ga is None or gb is None:
            return None
        wa = pair.a.pos[i].astype(np.float64) @ ga[:3, :3].T + ga[:3, 3]
        wb = pair.b.pos[j].astype(np.float64) @ gb[:3, :3].T + gb[:3, 3]
        dz = float((wb[:, 2] - wa[:, 2]).mean()) if len(i) else 0.0
        correction = _lift(pose["yaw_deg"], pose["t"], dz)
        return np.linalg.inv(np.asarray(gb, np.float64)) @ correction @ np.asarray(ga, np.float64)
    ha, hb = pair.a.height.astype(np.float64), pair.b.height.astype(np.float64)
    dz = float((hb[j] - ha[i]).mean()) if len(i) else 0.0
    return _basis4(pair.b.frame).T @ _lift(pose["yaw_deg"], pose["t"], dz) @ _basis4(pair.a.frame)
