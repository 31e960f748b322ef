"""What each sensor sees under a relative pose: the objects a pose puts inside the other
vehicle's field of view and range, and those of them left with no partner there.

A true pose leaves few such lone objects (occlusion and misses only); a chance alignment of a few
objects usually puts others where the other vehicle would have seen them. The pose re-ranking's
visibility cues (``pose_cues``) and the view gate (``view_gate``) read these.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Pair, horizontal_fov


def lone(a, b, allowed, moved, inlier: float) -> tuple[np.ndarray, np.ndarray]:
    """([H, n], [H, m] bool): a's objects that each hypothesis, moving a to ``moved``
    [H, n, 2] in b's frame, leaves with no allowed partner within ``inlier``; and b's."""
    h, n, m = len(moved), len(a), len(b)
    if n == 0 or m == 0:
        return np.ones((h, n), bool), np.ones((h, m), bool)
    diff = moved[:, :, None, :] - b[None, None]
    res = np.where(allowed, np.sqrt(np.einsum("hnmk,hnmk->hnm", diff, diff)), np.inf)
    return res.min(2) > inlier, res.min(1) > inlier


def lone_in_view(a, b, allowed, rs, ts, inlier: float, fov_deg, max_range: float):
    """(va [H, n], vb [H, m], a_in_b [H, n, 2], b_in_a [H, m, 2]): the objects that each pose
    (R [H, 2, 2], t [H, 2]) puts inside the other sensor's view (within its field of view and
    max_range metres) with no allowed partner there within ``inlier`` metres, each side's, and
    each side moved into the other's frame. ``fov_deg``: one for both, or (a's, b's)."""
    fov_a, fov_b = per_side(fov_deg)
    a_in_b = a[None] @ rs.transpose(0, 2, 1) + ts[:, None]
    b_in_a = (b[None] - ts[:, None]) @ rs
    lone_a, lone_b = lone(a, b, allowed, a_in_b, inlier)
    va = in_view(a_in_b.reshape(-1, 2), fov_b, max_range).reshape(lone_a.shape) & lone_a
    vb = in_view(b_in_a.reshape(-1, 2), fov_a, max_range).reshape(lone_b.shape) & lone_b
    return va, vb, a_in_b, b_in_a


def unexplained_in_view(a, b, allowed, r, t, inlier: float, fov_deg, max_range: float):
    """Objects that the pose (R [2, 2], t [2]) puts inside the other sensor's view with no
    partner there, counted on both sides (``lone_in_view``): an int; [H] for poses R [H, 2, 2],
    t [H, 2]. A true pose leaves few (occlusion and misses only); a chance alignment of a few
    objects usually puts others where the other vehicle would have seen them."""
    one = np.ndim(r) == 2
    va, vb, _, _ = lone_in_view(a, b, allowed, r[None] if one else r, t[None] if one else t,
                                inlier, fov_deg, max_range)
    count = va.sum(1) + vb.sum(1)
    return int(count[0]) if one else count


def in_view(p, fov_deg: float, max_range: float) -> np.ndarray:
    """[n] bool: bird's-eye points (x right, z forward) inside a sensor's horizontal field of
    view (360 or more: all round, a LiDAR's) and range."""
    near = np.hypot(p[:, 0], p[:, 1]) < max_range
    if fov_deg >= 360.0:
        return near
    ang = np.degrees(np.arctan2(p[:, 0], p[:, 1]))
    return (p[:, 1] > 0) & (np.abs(ang) < fov_deg / 2) & near


def view_fovs(pair: Pair, camera_fov_deg: float,
              lidar_fov_deg: float = 360.0) -> tuple[float, float]:
    """(a's, b's) horizontal field of view: a camera's ``camera_fov_deg``, a LiDAR's
    ``lidar_fov_deg``."""
    return (horizontal_fov(pair.a.frame, camera_fov_deg, lidar_fov_deg),
            horizontal_fov(pair.b.frame, camera_fov_deg, lidar_fov_deg))


def per_side(fov_deg) -> tuple[float, float]:
    """(a's, b's) field of view: one for both, or the pair ``view_fovs`` gives."""
    return tuple(fov_deg) if np.ndim(fov_deg) else (fov_deg, fov_deg)
