"""Calibrate coid's pose spreads per axis against a truth that is not refit from the detections.

An answer's spread is, per axis (translation x and z, world x and y with GNSS; yaw),
``sqrt((s * residual)^2 + s_rank^2 * disagreement)`` (``matchers.pose_answer.pose_estimate``).

- ``spread_parts`` runs a matcher over pairs and keeps, for each pair with a defined truth and a
  spread, both unscaled parts and the |error| against a truth (``eval.pose.TRUTHS``; the
  sensors' clean poses where the data has them, since against the pose fit on the true pairs
  the error is exactly 0 wherever the estimate was refit on those pairs).
- ``fit_spread_scales`` fits, per axis, the least s that covers ``coverage`` of the pairs by the
  residual spread alone (answers without ranked alternatives), and for answers chosen among
  ranked hypotheses (s, s_rank) such that all of those and the ambiguous ones among them are
  covered about as often (the rule the study chose; the interval score, width plus the
  misses' excess over 0.32, is reported beside it).
"""

from __future__ import annotations

import numpy as np

from coid.data.progress import progress
from coid.eval.pose import pose_error
from coid.matchers.pose_answer import combined_spread, pose_estimate, rank_disagreement, ranked

ALPHA = 0.32  # a +-1 std interval's miss rate


def spread_parts(matcher, pairs, truth: str = "clean", show: bool = True) -> dict:
    """{"err", "sd", "dis"} [P, 3] (|error|, residual spread, disagreement; x, z or y, yaw
    degrees), "ranked" [P] (the pose was chosen among ranked hypotheses), "ambiguous" [P],
    "wrong" [P] (off the pose fit on the true pairs by more than
    2 m or 2 deg: the known failure), "run" [P], over the pairs, in order (a track follows
    them), that have a defined truth and a spread."""
    m = matcher.with_options()  # a fresh copy: no track of earlier pairs
    rows = {k: [] for k in ("err", "sd", "dis", "ranked", "ambiguous", "wrong", "run")}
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
        rows["ranked"].append(ranked(q.poses, q.p_rank))
        rows["ambiguous"].append(bool(q.ambiguous))
        rows["wrong"].append(fit.rte_m > 2.0 or fit.rre_deg > 2.0)
        rows["run"].append(pair.run)
    return {k: np.array(v) for k, v in rows.items()}


def spread_of(parts: dict, factors: dict) -> np.ndarray:
    """[P, 3] the spreads ``fit_spread_scales``' factors give (as ``pose_estimate`` does)."""
    ranked = parts["ranked"].astype(bool)[:, None]
    scale = np.where(ranked, factors["ranked_scale"], factors["scale"])
    rank = np.where(ranked, factors["rank_scale"], 0.0)
    return combined_spread(parts["sd"], parts["dis"], scale, rank)


def cover(parts: dict, factors: dict, rows=None) -> np.ndarray:
    """[3] share of pairs (``rows``: a mask, default all) with |error| <= spread."""
    hit = parts["err"] <= spread_of(parts, factors)
    return hit[rows].mean(0) if rows is not None else hit.mean(0)


def least_scale(err, sd, dis, rank_scale: float, coverage: float) -> float:
    """The smallest s with |error| <= sqrt((s sd)^2 + rank_scale^2 dis) for ``coverage`` of
    the pairs: the order statistic of each pair's own least s, raised by a relative 1e-12 so
    that the pair it sits on is covered after rounding too (sqrt((s sd)^2) can come out an ulp
    under |error|)."""
    need = np.sqrt(np.maximum(err ** 2 - rank_scale ** 2 * dis, 0.0)) / np.maximum(sd, 1e-12)
    k = int(np.ceil(coverage * len(need))) - 1
    return float(np.sort(need)[min(max(k, 0), len(need) - 1)]) * (1.0 + 1e-12)


RULES = ("ambiguous", "none", "mixture", "joint")
GRID = np.round(np.arange(0.0, 3.0001, 0.05), 2)  # s_rank's candidates


def _score(err, width) -> float:
    return float((2 * width + (2 / ALPHA) * np.maximum(err - width, 0.0)).mean())


def _ranked_factors(err, sd, dis, amb, coverage: float, rule: str) -> tuple[float, float]:
    """(s, s_rank) of one axis for the pairs chosen among ranked hypotheses."""
    if rule == "none" or not dis.any():
        return least_scale(err, sd, dis, 0.0, coverage), 0.0
    if rule == "mixture":
        return least_scale(err, sd, dis, 1.0, coverage), 1.0
    best = None
    for r in GRID:  # s covers `coverage` of all these pairs at every s_rank
        s = least_scale(err, sd, dis, r, coverage)
        width = np.sqrt((s * sd) ** 2 + r ** 2 * dis)
        if rule == "joint":
            key = _score(err, width)
        elif amb.any():  # and s_rank brings all and the ambiguous ones nearest `coverage`
            hit = err <= width  # (all: more than it where even s = 0 covers more)
            key = max(abs(float(hit.mean()) - coverage), abs(float(hit[amb].mean()) - coverage))
        else:
            key = r
        if best is None or key < best[0] - 1e-12:
            best = (key, s, float(r))
    return best[1], best[2]


def fit_spread_scales(parts: dict, coverage: float = 0.68, rule: str = "ambiguous") -> dict:
    """{"scale", "ranked_scale", "rank_scale"}, each [3] per axis (x, z or y, yaw):

    - "scale": the least s with which the residual spread alone covers ``coverage`` of all
      pairs: for the answers whose pose had no ranked alternatives (GNSS, a track's prior);
    - "ranked_scale", "rank_scale": (s, s_rank) for the answers chosen among ranked hypotheses,
      fit on those pairs by ``rule`` (chosen by scripts/spread_study.py): "ambiguous", s_rank
      (on a 0.05 grid) that brings the cover of all of them and of the ambiguous ones nearest
      ``coverage`` (the larger miss the least), s the least that covers ``coverage`` of all;
      "mixture", s_rank 1 (a mixture's variance);
      "joint", the (s, s_rank) of least interval score; "none", s_rank 0.

    Ones and zeros where there are no pairs."""
    if rule not in RULES:
        raise ValueError(f"rule {rule!r}: expected one of {', '.join(RULES)}")
    out = {"scale": np.ones(3), "ranked_scale": np.ones(3), "rank_scale": np.zeros(3)}
    if not len(parts["err"]):
        return out
    ranked = parts["ranked"].astype(bool)
    amb = parts["ambiguous"].astype(bool)[ranked]
    for ax in range(3):
        err, sd, dis = parts["err"][:, ax], parts["sd"][:, ax], parts["dis"][:, ax]
        out["scale"][ax] = least_scale(err, sd, dis, 0.0, coverage)
        if ranked.any():
            out["ranked_scale"][ax], out["rank_scale"][ax] = _ranked_factors(
                err[ranked], sd[ranked], dis[ranked], amb, coverage, rule)
        else:
            out["ranked_scale"][ax] = out["scale"][ax]
    return out
