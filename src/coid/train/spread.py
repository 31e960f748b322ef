"""Calibrate coid's pose spreads per axis against a truth that is not refit from the detections.

An answer's spread is, per axis (translation x and z, world x and y with GNSS; yaw),
``sqrt((s * residual)^2 + s_rank^2 * disagreement)`` (``matchers.coid.pose_estimate``).

- ``spread_parts`` runs a matcher over pairs and keeps, for each pair with a defined truth and a
  spread, both unscaled parts and the |error| against a truth (``eval.pose.TRUTHS``; the
  sensors' clean poses where the data has them, since against the pose fit on the true pairs
  the error is exactly 0 wherever the estimate was refit on those pairs).
- ``fit_spread_scales`` picks, per axis, s_rank from ``RANK_SCALES`` and for it the smallest s
  that covers ``coverage`` of the pairs; of those, the one with the smallest mean interval score
  (width plus the misses' excess over 0.32: sharp, yet paying for every miss).
"""

from __future__ import annotations

import numpy as np

from coid.data.progress import progress
from coid.eval.pose import pose_error
from coid.matchers.coid import pose_estimate, rank_disagreement

RANK_SCALES = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
ALPHA = 0.32  # a +-1 std interval's miss rate


def spread_parts(matcher, pairs, truth: str = "clean", show: bool = True) -> dict:
    """{"err", "sd", "dis"} [P, 3] (|error|, residual spread, disagreement; x, z or y, yaw
    degrees), "ambiguous" [P], "wrong" [P] (off the pose fit on the true pairs by more than
    2 m or 2 deg: the known failure), "run" [P], over the pairs, in order (a track follows
    them), that have a defined truth and a spread."""
    m = matcher.with_options()  # a fresh copy: no track of earlier pairs
    rows = {k: [] for k in ("err", "sd", "dis", "ambiguous", "wrong", "run")}
    for pair in progress(pairs, len(pairs), f"spread {m.name}", show):
        scorer = m.scorer_for(pair)
        app = m.appearance([pair])[0] if scorer.uses_appearance else (None, None)
        q = m.pose_stage(pair, *app, scorer)
        p, _ = m.finish(q)
        if q.empty:
            continue
        raw = pose_estimate(q.a, q.b, p, q.r, q.t, m.variant)  # the unscaled residual spread
        e = pose_error(pair, raw, truth)
        fit = pose_error(pair, raw, "fit")
        if e is None or e.spread is None:
            continue
        rows["err"].append(e.axis_err)
        rows["sd"].append(e.spread)
        rows["dis"].append(rank_disagreement(q.r, q.t, q.poses, q.p_rank))
        rows["ambiguous"].append(bool(q.ambiguous))
        rows["wrong"].append(fit.rte_m > 2.0 or fit.rre_deg > 2.0)
        rows["run"].append(pair.run)
    return {k: np.array(v) for k, v in rows.items()}


def spread_of(parts: dict, scale, rank_scale) -> np.ndarray:
    """[P, 3] the spreads the factors give."""
    return np.sqrt((np.asarray(scale) * parts["sd"]) ** 2
                   + np.asarray(rank_scale) ** 2 * parts["dis"])


def cover(parts: dict, scale, rank_scale, rows=None) -> np.ndarray:
    """[3] share of pairs (``rows``: a mask, default all) with |error| <= spread."""
    hit = parts["err"] <= spread_of(parts, scale, rank_scale)
    return hit[rows].mean(0) if rows is not None else hit.mean(0)


def interval_score(parts: dict, scale, rank_scale) -> np.ndarray:
    """[3] mean interval score of +-spread (lower is better)."""
    s = spread_of(parts, scale, rank_scale)
    return (2 * s + (2 / ALPHA) * np.maximum(parts["err"] - s, 0.0)).mean(0)


def least_scale(err, sd, dis, rank_scale: float, coverage: float) -> float:
    """The smallest s with |error| <= sqrt((s sd)^2 + rank_scale^2 dis) for ``coverage`` of
    the pairs: the order statistic of each pair's own least s."""
    need = np.sqrt(np.maximum(err ** 2 - rank_scale ** 2 * dis, 0.0)) / np.maximum(sd, 1e-12)
    k = int(np.ceil(coverage * len(need))) - 1
    return float(np.sort(need)[min(max(k, 0), len(need) - 1)])


def fit_spread_scales(parts: dict, coverage: float = 0.68, rank_scales=RANK_SCALES):
    """(scale [3], rank_scale [3]) per axis (x, z or y, yaw), as the module says; (ones,
    zeros) where there are no pairs. A set without ranked hypotheses (no disagreement) keeps
    rank_scale 0."""
    if not len(parts["err"]):
        return np.ones(3), np.zeros(3)
    scale, rank_scale = np.ones(3), np.zeros(3)
    for ax in range(3):
        err, sd, dis = parts["err"][:, ax], parts["sd"][:, ax], parts["dis"][:, ax]
        best = None
        for r in rank_scales if dis.any() else (0.0,):
            s = least_scale(err, sd, dis, r, coverage)
            width = np.sqrt((s * sd) ** 2 + r ** 2 * dis)
            score = float((2 * width + (2 / ALPHA) * np.maximum(err - width, 0.0)).mean())
            if best is None or score < best[0]:
                best = (score, s, r)
        scale[ax], rank_scale[ax] = best[1], best[2]
    return scale, rank_scale
