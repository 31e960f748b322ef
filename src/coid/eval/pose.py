"""How often a matcher's relative pose is wrong: ``coid pose-errors DATA --method M``.

For every pair whose ground truth defines a pose (two true correspondences in the bird's-eye
plane, one for a world-frame correction), the estimated ``relative_pose`` is compared with the
pose fit on the true correspondences: the error is the largest distance between a's truly
matched objects moved by the one and by the other. Counted per run, since one run's scenario
(two vehicles one behind the other, say) can dominate.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Pair
from coid.matchers.coid import pose_matrix
from coid.matchers.registration import kabsch_2d


def true_pose(pair: Pair, world: bool, r: np.ndarray):
    """(R, t) fit on the true correspondences, and a's points it was fit on; None where the truth
    defines no pose. World frame: the estimate's rotation ``r`` is kept (GNSS yaw is good to
    0.2 deg) and the truth is the mean translation under it."""
    gt = pair.ground_truth()
    if len(gt) < (1 if world else 2):
        return None
    a, b = ((pair.a.world_xy, pair.b.world_xy) if world else (pair.a.bev, pair.b.bev))
    a, b = a[gt[:, 0]].astype(np.float64), b[gt[:, 1]].astype(np.float64)
    if world:
        return r, (b - a @ r.T).mean(0), a
    rt, tt = kabsch_2d(a, b)
    return rt, tt, a


def _truth_and_error(pair: Pair, pose: dict):
    """(true R, true t, error in metres), or None where the truth defines no pose."""
    r, t = pose_matrix(pose)
    truth = true_pose(pair, pose["frame"].startswith("world"), r)
    if truth is None:
        return None
    rt, tt, a = truth
    return rt, tt, float(np.linalg.norm((a @ r.T + t) - (a @ rt.T + tt), axis=1).max())


def pose_error(pair: Pair, pose: dict) -> float | None:
    """Metres between a's true partners moved by ``pose`` and by the ground-truth pose; None
    where the truth defines no pose."""
    found = _truth_and_error(pair, pose)
    return None if found is None else found[2]


def pose_errors(matcher, pairs, tol: float = 3.0, batch: int = 256) -> dict:
    """{run: {"pairs": n with a defined truth, "wrong": n off by >= tol, "true_yaw_deg",
    "true_distance_m": medians of the true relative pose}, ..., "all": {...}}; the true pose's
    yaw and distance say which scenario a run is (one vehicle behind the other: yaw near 0)."""
    rows: dict[str, list] = {}
    pairs = list(pairs)
    for k in range(0, len(pairs), batch):
        chunk = pairs[k:k + batch]
        for pair, (_, extra) in zip(chunk, matcher.prepare_many(chunk), strict=True):
            found = _truth_and_error(pair, extra["relative_pose"]) \
                if "relative_pose" in extra else None
            if found is None:
                continue
            rt, tt, e = found
            yaw = abs(float(np.degrees(np.arctan2(rt[1, 0], rt[0, 0]))))
            for key in (pair.run, "all"):
                rows.setdefault(key, []).append((e >= tol, yaw, float(np.linalg.norm(tt))))
    return {key: {"pairs": len(v), "wrong": int(sum(w for w, _, _ in v)),
                  "true_yaw_deg": float(np.median([y for _, y, _ in v])),
                  "true_distance_m": float(np.median([d for _, _, d in v]))}
            for key, v in rows.items()}
