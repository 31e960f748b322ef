"""With GNSS: several world x-y corrections to choose among by what the scorer makes of them.

``translation_consensus`` keeps the translation with the most soft support. Where two
translations tie (a row of parked cars, a pair of 2-3 covisible objects), support cannot tell
them apart, but the match probabilities after each can: ``best_by_assignment`` keeps the one
whose one-to-one assignment sums the most log-odds beyond p_min (what ``decide`` maximises).
"""

from __future__ import annotations

import numpy as np

from coid.matchers.assign import assign
from coid.matchers.registration import refit, translation_candidates, translation_consensus
from coid.matchers.scale import DENSE_PAIRS


def translation_hypotheses(a, b, allowed, candidate_radius: float, inlier: float,
                           prior_sigma: float | None, k: int, distinct: float = 1.0) -> list:
    """Up to k corrections [(R = I, t, n_inliers), ...], best support first, each refit on its
    inliers and at least ``distinct`` metres from every earlier one; the first is
    ``translation_consensus``'s. Large scenes (its sampled path) get that one alone.

    Args:
        a, b: [n, 2], [m, 2] world positions; allowed: [n, m] bool.
    """
    first = translation_consensus(a, b, allowed, candidate_radius, inlier, prior_sigma)
    if k <= 1 or len(a) * len(b) > DENSE_PAIRS:
        return [first]
    ts, score = translation_candidates(a, b, allowed, candidate_radius, inlier, prior_sigma)
    if len(ts) < 2:
        return [first]
    poses = [first]
    eye = np.eye(2)
    for h in np.argsort(-score, kind="stable"):
        if len(poses) == k:
            break
        if min(np.linalg.norm(ts[h] - q[1]) for q in poses) < distinct:
            continue
        r, t, n_in = refit(a, b, allowed, eye, ts[h], inlier, False)
        if min(np.linalg.norm(t - q[1]) for q in poses) >= distinct:
            poses.append((r, t, n_in))
    return poses


def assignment_gain(p: np.ndarray, p_min: float) -> float:
    """The summed log-odds beyond p_min of the one-to-one assignment of p [n, m]."""
    z = np.log(np.clip(p, 1e-6, 1 - 1e-6) / np.clip(1 - p, 1e-6, None))
    z0 = float(np.log(p_min / (1 - p_min)))
    i, j = assign(-z, -z0)
    return float((z[i, j] - z0).sum())


def best_by_assignment(poses: list, probabilities, p_min: float):
    """(index, p [n, m]) of the pose whose probabilities (``probabilities(R, t, n_in)``) give
    the largest ``assignment_gain``; the first wins ties."""
    best, best_p, best_gain = 0, None, -np.inf
    for h, (r, t, n_in) in enumerate(poses):
        p = probabilities(r, t, n_in)
        gain = assignment_gain(p, p_min)
        if gain > best_gain + 1e-9:
            best, best_p, best_gain = h, p, gain
    return best, best_p
