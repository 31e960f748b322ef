"""The relative pose as coid answers it: its matrix form, and its spread per axis (the residual
spread of the probable matches and the ranked hypotheses' disagreement, under the scorer's
factors, ``train.spread``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from coid.data.types import yaw_of
from coid.matchers.assign import assign

if TYPE_CHECKING:
    from coid.matchers.scorer import PairScorer


def logit(p: np.ndarray) -> np.ndarray:
    """log(p / (1 - p)), p clipped to [1e-6, 1 - 1e-6]."""
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return np.log(p / (1 - p))


def pose_matrix(pose: dict):
    """(R, t) of a relative pose given as {"yaw_deg": .., "t": [x, z]}."""
    y = np.radians(float(pose["yaw_deg"]))
    return (np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]]),
            np.asarray(pose["t"], np.float64).reshape(2))


def pose_estimate(a, b, p, r, t, variant: str, scorer: PairScorer | None = None,
                  poses=None, p_rank=None) -> dict:
    """The relative pose (a's frame onto b's; world-frame correction with GNSS) and its
    uncertainty: ``t_std`` [x, z] (world [x, y] with GNSS) and ``yaw_std_deg``, per axis
    sqrt((s * residual spread)^2 + s_rank^2 * disagreement). The residual spread comes from the
    weighted residuals of the probable matches; the disagreement is the ranking-probability-
    weighted squared offset of the ranked hypotheses (``poses``, ``p_rank``) from (R, t). The
    scorer's factors (``train.spread``: about 68 % of simulated errors against the clean
    poses): s_rank 0 and s ``t_std_scale``, ``yaw_std_scale`` where no hypotheses were ranked,
    else ``ranked_std_scale`` and ``rank_std_scale``."""
    i, j = assign(-logit(p), 0.0)
    w = p[i, j]
    out = {"frame": "world x-y correction" if variant == "gnss" else "bird's-eye a -> b",
           "yaw_deg": float(np.degrees(yaw_of(r))),
           "t": [float(t[0]), float(t[1])], "n_matches": int(len(i))}
    if len(i) >= 2:
        res = b[j] - (a[i] @ r.T + t)
        var = float((w * (res ** 2).sum(1)).sum() / (2 * w.sum()))  # per axis
        spread = float((w * ((a[i] - a[i].mean(0)) ** 2).sum(1)).sum())
        sd = np.array([np.sqrt(var / w.sum())] * 2
                      + [np.degrees(np.sqrt(var / max(spread, 1e-9)))])
        scale, rank_scale = np.ones(3), np.zeros(3)
        if scorer is not None and ranked(poses, p_rank):
            scale, rank_scale = scorer.ranked_std_scale, scorer.rank_std_scale
        elif scorer is not None:
            scale = np.array([*scorer.t_std_scale, scorer.yaw_std_scale])
        std = combined_spread(sd, rank_disagreement(r, t, poses, p_rank), scale, rank_scale)
        out["t_std"] = [float(std[0]), float(std[1])]
        out["yaw_std_deg"] = float(std[2])
    return out


def combined_spread(sd, disagreement, scale, rank_scale):
    """[..., 3] sqrt((scale * sd)^2 + rank_scale^2 * disagreement): the residual spread ``sd``
    and the ranked hypotheses' ``disagreement`` (x, z or y, yaw) under their factors."""
    return np.sqrt((scale * sd) ** 2 + rank_scale ** 2 * disagreement)


def ranked(poses, p_rank) -> bool:
    """Whether the pose was chosen among ranked hypotheses (the learned re-ranking)."""
    return poses is not None and p_rank is not None and len(poses) > 1


def rank_disagreement(r, t, poses, p_rank) -> np.ndarray:
    """[3] sum_h p_h * (t_h - t)^2 per axis and p_h * (yaw_h - yaw)^2 (degrees^2) over the
    ranked hypotheses (R_h, t_h, _) of ``poses`` with probabilities ``p_rank``; zeros where
    none were ranked."""
    if not ranked(poses, p_rank):
        return np.zeros(3)
    ts = np.array([q[1] for q in poses], np.float64)
    yaw = np.degrees(np.array([yaw_of(q[0]) for q in poses]))
    dyaw = (yaw - np.degrees(yaw_of(r)) + 180.0) % 360.0 - 180.0
    d2 = np.concatenate([(ts - np.asarray(t, np.float64)) ** 2, dyaw[:, None] ** 2], 1)
    return np.asarray(p_rank, np.float64) @ d2
