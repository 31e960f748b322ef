"""Statistics of a pair set, to set generated data beside CAD's: objects per view, covisible per
pair, class mix, range, pixel rows, and the world-position error of true matches."""

from __future__ import annotations

import numpy as np

from coid.data.npz import PairSet
from coid.data.types import CLASS_NAMES


def pair_stats(ps: PairSet) -> dict:
    sizes, cov, err, err_clean = [], [], [], []
    labels, ranges, rows = [], [], []
    for p in ps.pairs():
        sizes += [len(p.a), len(p.b)]
        gt = p.ground_truth()
        cov.append(len(gt))
        err += list(np.linalg.norm(p.a.world_xy[gt[:, 0]] - p.b.world_xy[gt[:, 1]], axis=1))
        if p.a.pos_world_clean is not None:
            err_clean += list(np.linalg.norm(p.a.pos_world_clean[gt[:, 0], :2]
                                             - p.b.pos_world_clean[gt[:, 1], :2], axis=1))
        for o in (p.a, p.b):
            labels.append(o.labels_or_zeros())
            ranges.append(o.pos[:, 2])
            if o.pix is not None:
                rows.append(o.pix[:, 1])
    sizes, cov = np.array(sizes), np.array(cov)
    lab = np.concatenate(labels)
    u, c = np.unique(lab, return_counts=True)
    z = np.concatenate(ranges)

    def summary(x):
        x = np.asarray(x, float)
        return {"min": float(x.min()), "mean": float(x.mean()), "max": float(x.max())} if len(x) \
            else {}

    out = {"pairs": len(cov), "objects_per_view": summary(sizes),
           "covisible_per_pair": summary(cov),
           "class_mix": {CLASS_NAMES.get(int(k), str(k)): round(float(v / c.sum()), 4)
                         for k, v in zip(u, c, strict=False)},
           "range_z_m_p5_50_95": [round(float(v), 1) for v in np.percentile(z, [5, 50, 95])],
           "world_error_true_matches_m_p25_50_75": [round(float(v), 2)
                                                    for v in np.percentile(err, [25, 50, 75])]}
    if err_clean:
        out["world_error_clean_pose_m_p25_50_75"] = [round(float(v), 2)
                                                     for v in np.percentile(err_clean,
                                                                            [25, 50, 75])]
    if rows:
        out["pixel_row_p5_50_95"] = [round(float(v)) for v in
                                     np.percentile(np.concatenate(rows), [5, 50, 95])]
    return out
