"""Cues that tell a true relative pose from a chance alignment, without GNSS.

A few covisible objects often fit several rigid alignments about equally well; these cues look
at what else each hypothesis (R, t) (a's bird's-eye frame onto b's) implies:

- ``vehicle``: the other vehicle is often one of the detections. A hypothesis puts b's camera at
  R^T (-t) in a's frame; where that lies inside a's view, a detection of a vehicle class near it
  supports the pose (and the same for a's camera at t in b's frame). Its distance absorbs the
  camera's mounting offset. ``veh_in_view`` alone (the other camera inside the view) is no
  evidence: it says which encounter a pose implies (a follower sees its leader, not the other way
  round), so a ranker that reads it learns the training runs' mix of encounters. ``veh_miss``
  is the evidence against: the other camera in view, near, in no nearer object's shadow, and no
  vehicle detected there.
- ``occluded_lone``: objects a pose puts inside the other camera's view with no partner there,
  but not counting those in the shadow of a nearer object (or of the observing vehicle).
- ``first``, ``vis_first``: the hypothesis the support (and any prior) ranked first, and the one
  the visibility re-ranking (support - visibility_weight * lone objects in view) would choose.
- ``height``: both sensors sit at about the same height above the road, so matched objects
  have about the same height in their sensor frames (``Observation.height``).

``hypothesis_cues`` returns them as arrays over the hypotheses; ``rank_scores`` combines them
with weights fit out of fold (``coid fit-coid``) into one score per hypothesis.
"""

from __future__ import annotations

import numpy as np

from coid.matchers.assign import assign
from coid.matchers.registration import (
    in_view,
    lengths,
    lone_in_view,
    residuals,
    score_poses,
    view_fovs,
)

VEHICLES = (2, 5, 7)  # car, bus, truck: what the other connected vehicle is detected as
VEHICLE_NEAR = 4.0  # m, camera to its vehicle's detected centre (mounting offset + depth)
VEHICLE_RANGE = 100.0  # m: the two vehicles are 28-60 m apart in most of CAD's pairs
VEHICLE_MISS_RANGE = 40.0  # m: nearer than this, an unoccluded vehicle is expected detected
CAR_WIDTH = 2.0  # m, the shadow an occluder casts
CUES = ("first", "vis_first", "support", "n_inliers", "lone_in_view", "occluded_lone",
        "veh_in_view", "veh_hit", "veh_dist", "veh_miss", "height", "height_bad")
# the ones the learned re-ranking reads: chosen out of fold over three folds of whole runs
# 069-083 and on simulated follow-the-leader pairs (the model card, checkpoints/coid.md)
RANK_CUES = ("first", "vis_first", "support", "n_inliers", "lone_in_view", "occluded_lone",
             "veh_hit", "veh_miss")


def _vehicle(points, labels, cameras, fov_deg):
    """[H] arrays (camera inside the view, a vehicle detection within VEHICLE_NEAR, distance to
    it, the camera near, unshadowed and with no such detection) of the other camera placed at
    each of ``cameras`` [H, 2] by the hypotheses."""
    seen = in_view(cameras, fov_deg, VEHICLE_RANGE)
    cars = points[(labels[:, None] == VEHICLES).any(1)] if labels is not None else points
    d = (lengths(cars[None] - cameras[:, None]).min(1) if len(cars)
         else np.full(len(cameras), np.inf))
    hit = seen & (d < VEHICLE_NEAR)
    miss = (~hit & in_view(cameras, fov_deg, VEHICLE_MISS_RANGE)
            & ~shadowed(cameras[:, None], points)[:, 0])
    return seen, hit, np.where(seen, np.minimum(d, 20.0), 0.0), miss


def shadowed(p, occluders, width: float = CAR_WIDTH) -> np.ndarray:
    """[..., n] bool: bird's-eye points p [..., n, 2] (camera at the origin) behind one of
    ``occluders`` [..., k, 2] (leading dimensions broadcast: one set per hypothesis, say):
    nearer by more than a metre, within the angle its width subtends."""
    lead = np.broadcast_shapes(p.shape[:-2], occluders.shape[:-2])
    if p.shape[-2] == 0 or occluders.shape[-2] == 0:
        return np.zeros((*lead, p.shape[-2]), bool)
    rp, ro = lengths(p), lengths(occluders)
    ang = (np.arctan2(p[..., 0], p[..., 1])[..., :, None]
           - np.arctan2(occluders[..., 0], occluders[..., 1])[..., None, :])
    ang = np.abs((ang + np.pi) % (2 * np.pi) - np.pi)
    half = np.arctan2(width / 2, np.maximum(ro, 0.5))[..., None, :]
    return ((ro[..., None, :] < rp[..., :, None] - 1.0) & (ang < half)).any(-1)


def hypothesis_cues(pair, a, b, allowed, poses, options, names=CUES) -> dict[str, np.ndarray]:
    """{cue: [H]} for the poses [(R, t, n_inliers), ...] of a pair (a, b: [n, 2], [m, 2]), all
    hypotheses at once; the height cues (an assignment per pose) only where ``names`` holds
    them."""
    inlier, rng = options["inlier"], options["visibility_range"]
    fov_a, fov_b = view_fovs(pair, options["fov_deg"], options["lidar_fov_deg"])
    rs = np.stack([q[0] for q in poses])
    ts = np.stack([q[1] for q in poses])
    out = {c: np.zeros(len(poses)) for c in CUES}
    out["first"][0] = 1.0  # the best by support (and prior) before re-ranking
    out["support"] = score_poses(a, b, allowed, rs, ts, inlier)
    out["n_inliers"] = np.array([float(q[2]) for q in poses])
    # the lone objects in view, and each frame in the other's, per hypothesis
    va, vb, a_in_b, b_in_a = lone_in_view(a, b, allowed, rs, ts, inlier, (fov_a, fov_b), rng)
    out["lone_in_view"] = (va.sum(1) + vb.sum(1)).astype(np.float64)
    cam_b = (-ts[:, None] @ rs)[:, 0]  # b's camera, -t @ R, in a's frame
    # the shadows of what each camera saw, and of the other vehicle itself
    occ_b = np.concatenate([np.broadcast_to(b, (len(ts), *b.shape)), ts[:, None]], 1)
    occ_a = np.concatenate([np.broadcast_to(a, (len(ts), *a.shape)), cam_b[:, None]], 1)
    out["occluded_lone"] = ((va & ~shadowed(a_in_b, occ_b)).sum(1)
                            + (vb & ~shadowed(b_in_a, occ_a)).sum(1)).astype(np.float64)
    sa, ha, da, ma = _vehicle(a, pair.a.label, cam_b, fov_a)
    sb, hb, db, mb = _vehicle(b, pair.b.label, ts, fov_b)  # a's camera, in b's frame
    out["veh_in_view"] = (sa.astype(np.float64) + sb)
    out["veh_hit"] = (ha.astype(np.float64) + hb)
    out["veh_dist"] = da + db
    out["veh_miss"] = (ma.astype(np.float64) + mb)
    if "height" in names:
        ya, yb = pair.a.height, pair.b.height
        for h, r, t in zip(range(len(poses)), rs, ts):
            i, j = assign(np.where(allowed, residuals(a, b, r, t), np.inf), inlier)
            if len(i):
                dy = np.abs(ya[i] - yb[j])
                out["height"][h] = float(dy.mean())
                out["height_bad"][h] = float((dy > 1.0).sum())
    vis = out["support"] - options["visibility_weight"] * out["lone_in_view"]
    out["vis_first"][int(np.argmax(vis))] = 1.0
    return out


def rank_scores(cues: dict[str, np.ndarray], weights: dict[str, float]) -> np.ndarray:
    """[H] sum of weight * cue (the support's weight is among them)."""
    return sum(float(w) * np.asarray(cues[c], np.float64) for c, w in weights.items())
