"""How the two vehicles of a pair meet: their relative heading, and the viewpoint change of each
true correspondence.

Appearance (HOG) matches an object seen from nearly the same side and fails beyond about 30 deg
of viewpoint change, so a data set's mix of encounters sets how far appearance can go on it. The
CAD runs are each one encounter: the two vehicles on the same arm (relative heading near 0),
from crossing arms (near 90) or from opposite arms (near 180).

Camera poses come from the observation: the clean pose where there is one (simulated data), else
the GNSS pose, else an orthogonal Procrustes fit of ``pos`` onto ``pos_world`` (CAD stores no
pose; there ``pos_world = R pos + t`` holds exactly). A camera's heading is its optical axis
(camera z) projected on the map plane, which a reflection through the ground plane, the one
ambiguity of a fit to nearly coplanar points, leaves unchanged.
"""

from __future__ import annotations

import numpy as np

from coid.data.perturb import procrustes
from coid.data.types import Observation, Pair

ENCOUNTERS = ("same arm", "crossing", "opposite")
SAME_BELOW_DEG, OPPOSITE_ABOVE_DEG = 30.0, 150.0


def camera_pose(obs: Observation) -> tuple[np.ndarray, np.ndarray] | None:
    """(R [3, 3], t [3]) camera-to-world, or None where the observation cannot give one."""
    pose = obs.clean_pose if obs.clean_pose is not None else obs.gnss_pose
    if pose is not None:
        pose = np.asarray(pose, np.float64)
        return pose[:3, :3], pose[:3, 3]
    if obs.pos_world is None or len(obs) < 3:
        return None
    world = obs.pos_world_clean if obs.pos_world_clean is not None else obs.pos_world
    return procrustes(obs.pos, world)


Poses = tuple  # (camera_pose(pair.a), camera_pose(pair.b)), to fit them once for several questions


def pair_poses(pair: Pair) -> Poses:
    return camera_pose(pair.a), camera_pose(pair.b)


def heading_xy(r: np.ndarray) -> np.ndarray:
    f = r[:2, 2]
    return f / max(float(np.linalg.norm(f)), 1e-12)


def relative_heading_deg(pair: Pair, poses: Poses | None = None) -> float | None:
    """|angle| between the two cameras' headings on the map, in [0, 180] degrees."""
    pa, pb = poses or pair_poses(pair)
    if pa is None or pb is None:
        return None
    c = float(np.clip(heading_xy(pa[0]) @ heading_xy(pb[0]), -1.0, 1.0))
    return float(np.degrees(np.arccos(c)))


def encounter(pair: Pair, poses: Poses | None = None) -> str:
    """"same arm", "crossing", "opposite", or "unknown" where no pose can be had."""
    a = relative_heading_deg(pair, poses)
    if a is None:
        return "unknown"
    return ENCOUNTERS[0] if a < SAME_BELOW_DEG else ENCOUNTERS[2] if a > OPPOSITE_ABOVE_DEG \
        else ENCOUNTERS[1]


def viewpoint_change_deg(pair: Pair, poses: Poses | None = None) -> np.ndarray:
    """[g] the angle at each true correspondence's object between the two camera centres (0: both
    see it from the same direction), in degrees; empty where poses or ids are missing."""
    if pair.a.object_id is None or pair.b.object_id is None:
        return np.zeros(0)
    gt = pair.ground_truth()
    pa, pb = poses or pair_poses(pair)
    if pa is None or pb is None or not len(gt):
        return np.zeros(0)
    world = pair.a.pos_world_clean if pair.a.pos_world_clean is not None else pair.a.pos_world
    o = np.asarray(world, np.float64)[gt[:, 0], :2]
    da, db = o - pa[1][:2], o - pb[1][:2]
    cos = (da * db).sum(1) / np.maximum(np.linalg.norm(da, axis=1) * np.linalg.norm(db, axis=1),
                                        1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
