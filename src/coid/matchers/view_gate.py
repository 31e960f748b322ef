"""Non-covisible removal by the other vehicle's expected view.

An object of a that the relative pose puts outside b's horizontal field of view (or behind b's
camera) cannot have been seen by b, so it has no partner there; the same for b's objects in a's
view. Both sides' camera poses come from their own positions: each side's bird's-eye positions
map onto its world x-y positions by one orthogonal map and a shift (the GNSS pose; ``pos_world =
R pos + t`` holds exactly in CAD), fit by least squares; it may be a reflection (CAD's world x-y
is mirrored against the bird's-eye u-v). Without GNSS the bird's-eye frames are the cameras'.
"""

from __future__ import annotations

import numpy as np

from coid.data.perturb import procrustes
from coid.data.types import Pair
from coid.matchers.views import per_side


def bearing_deg(uv: np.ndarray) -> np.ndarray:
    """[n] degrees off a camera's optical axis of bird's-eye points [n, 2] (u right,
    v forward): 0 straight ahead, 180 straight behind."""
    return np.degrees(np.abs(np.arctan2(uv[:, 0], uv[:, 1])))


def to_own_view(obs_bev: np.ndarray, obs_world: np.ndarray, points_world: np.ndarray):
    """points [k, 2] of a world x-y frame in the bird's-eye frame of the side whose positions
    are ``obs_bev`` [n, 2] / ``obs_world`` [n, 2]; None where n < 2 (no pose to fit)."""
    if len(obs_bev) < 2:
        return None
    r, t = procrustes(obs_bev, obs_world)  # the orthogonal R (det +1 or -1) and its shift
    return (points_world - t) @ r  # R^T (x - t), row-wise


def cross_bearings(pair: Pair, a, b, r, t, world: bool):
    """([n], [m]) degrees off the other camera's axis of a's objects under the pose and of b's;
    None for a side whose camera pose cannot be had."""
    a_in_b = a @ r.T + t  # [n, 2] in b's frame (b's world frame with GNSS)
    b_in_a = (b - t) @ r  # [m, 2] in a's
    if world:
        a_in_b = to_own_view(pair.b.bev, b, a_in_b)
        b_in_a = to_own_view(pair.a.bev, a, b_in_a)
    return (None if a_in_b is None else bearing_deg(a_in_b),
            None if b_in_a is None else bearing_deg(b_in_a))


def view_excess(pair: Pair, a, b, r, t, world: bool, fov_deg) -> np.ndarray:
    """[n, m] degrees by which candidate (i, j) lies outside the other views: the larger of i's
    bearing in b's view less b's ``fov_deg`` / 2 and j's in a's less a's, clipped to [-30, 60]
    (0 where a camera pose cannot be had). ``fov_deg``: one for both, or (a's, b's)."""
    fov_a, fov_b = per_side(fov_deg)
    ba, bb = cross_bearings(pair, a, b, r, t, world)
    ea = np.zeros(len(a)) if ba is None else ba - 0.5 * fov_b
    eb = np.zeros(len(b)) if bb is None else bb - 0.5 * fov_a
    return np.clip(np.maximum(ea[:, None], eb[None, :]), -30.0, 60.0)


def in_other_view(pair: Pair, a: np.ndarray, b: np.ndarray, r: np.ndarray, t: np.ndarray,
                  world: bool, fov_deg, margin_deg: float) -> np.ndarray:
    """[n, m] bool: candidate (i, j) may match, i.e. a's object i lies within b's view under the
    pose (a -> b: x = R a_i + t) and b's object j within a's, each within its viewer's
    ``fov_deg`` / 2 + ``margin_deg`` of the optical axis (``fov_deg``: one for both, or (a's,
    b's); 360: all round). All True where a side's camera pose cannot be had.

    Args:
        a, b: [n, 2], [m, 2] positions in the frame the pose maps between (world x-y with GNSS,
            else each side's bird's-eye frame).
    """
    fov_a, fov_b = per_side(fov_deg)
    ba, bb = cross_bearings(pair, a, b, r, t, world)
    ok_a = np.ones(len(a), bool) if ba is None else ba <= 0.5 * fov_b + margin_deg
    ok_b = np.ones(len(b), bool) if bb is None else bb <= 0.5 * fov_a + margin_deg
    return ok_a[:, None] & ok_b[None, :]
