"""Joint matching of N agents: one identity per physical object, cycle-consistent.

Every agent pair is prepared by the pairwise matcher as usual; its ``pair_weights`` give the
evidence w_ij that object i of one agent and j of another are one object, positive where the
pair's own decision alone would match them (coid: the log-odds beyond p_min that its Hungarian
sums). The joint answer is the partition of all agents' objects into identities that maximises
the summed w over the pairs inside each identity, under one constraint: no identity holds two
objects of one agent, nor two whose pair is forbidden (weight -inf). An object in no positive
identity stays a singleton (the dustbin). Evidence against a pair counts no less than
``FLOOR``: a pair of agents whose relative pose went wrong gives its true matches p near 0, and
would otherwise veto what the other agent pairs agree on.

The solver is greedy agglomerative correlation clustering: start from singletons, merge the two
identities whose cross pairs sum highest while that sum is positive and their agents differ,
then move single objects between identities while that raises the sum. A merge needs the
*summed* evidence of all agent pairs, so a wrong pairwise match that the third agent contradicts
is outvoted. Identities are a partition, so every triple of answers agrees by construction.

pygmtools 0.6.0 (checked offline): ``cao`` and ``mgm_floyd`` need graphs of one size;
``gamgm`` takes graphs of different sizes with an outlier threshold, but solves its own quadratic
affinities of node and edge features rather than a matcher's pairwise scores, so it cannot join
the scores of coid's matchers; it is not used.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from coid.data.types import Matches, Observation, Pair, yaw_of
from coid.matchers.registration import kabsch_2d
from coid.matchers.sensorpose import sensor_a_to_b

CLIP = 30.0  # evidence for a pair beyond this says nothing more
# evidence against a pair counts at most this much: an agent pair whose pose went wrong would
# otherwise veto every true match it missed (chosen on calibration runs only: checkpoints/coid.md)
FLOOR = -1.0


@dataclass
class JointResult:
    """The identities of N agents' objects.

    Attributes:
        labels: per agent, [n_k] identity index of each object (0..n_identities-1).
        pairwise: (k, q) -> the pairwise matcher's own Matches for agents k < q.
        joint: (k, q) -> Matches implied by the identities (objects sharing one).
        weights: (k, q) -> [n_k, n_q] the pair weights the solver summed.
    """

    labels: list[np.ndarray]
    pairwise: dict = field(default_factory=dict)
    joint: dict = field(default_factory=dict)
    weights: dict = field(default_factory=dict)

    @property
    def n_identities(self) -> int:
        return int(max((lab.max() + 1 for lab in self.labels if len(lab)), default=0))

    def identities(self) -> np.ndarray:
        """[n_identities, N] the object index of each identity in each agent, -1 where unseen."""
        out = -np.ones((self.n_identities, len(self.labels)), np.int64)
        for k, lab in enumerate(self.labels):
            out[lab, k] = np.arange(len(lab))
        return out


def cluster(sizes: list[int], weights: dict, floor: float = FLOOR) -> list[np.ndarray]:
    """Identity labels per agent maximising the summed ``weights`` inside identities.

    Args:
        sizes: the object count of each of the N agents.
        weights: (k, q) with k < q -> [n_k, n_q] pair weights, positive = evidence of one object.
        floor: the least a pair's weight counts (clipped there).
    Returns:
        per agent, [n_k] identity labels, numbered 0.. in order of first appearance.
    """
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    a = np.full((off[-1], off[-1]), -np.inf)  # same agent: forbidden, and stays so when summed
    for (k, q), w in weights.items():
        w = np.asarray(w, np.float64)
        # -inf (a forbidden pair: another class, say) stays forbidden, as one agent's two objects
        w = np.where(w == -np.inf, -np.inf, np.clip(np.nan_to_num(w, nan=floor), floor, CLIP))
        a[off[k]:off[k + 1], off[q]:off[q + 1]] = w
        a[off[q]:off[q + 1], off[k]:off[k + 1]] = w.T
    labels = _agglomerate(a)
    labels = _move_singles(a, labels)
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(np.argsort(first))] = np.arange(len(first))
    labels = rank[np.searchsorted(np.unique(labels), labels)]
    return [labels[off[k]:off[k + 1]] for k in range(len(sizes))]


def _agglomerate(a: np.ndarray) -> np.ndarray:
    """Greedy merges of the two clusters of highest positive summed weight."""
    n = len(a)
    g = a.copy()  # cluster-by-cluster summed weights; row c of a dead cluster is unused
    np.fill_diagonal(g, -np.inf)
    alive = np.ones(n, bool)
    labels = np.arange(n)
    while n > 1:
        masked = np.where(alive[:, None] & alive[None, :], g, -np.inf)
        c, d = np.unravel_index(int(np.argmax(masked)), masked.shape)
        if not masked[c, d] > 0:
            break
        g[c] += g[d]
        g[:, c] += g[:, d]
        g[c, c] = -np.inf
        alive[d] = False
        labels[labels == d] = c
    return labels


def _move_singles(a: np.ndarray, labels: np.ndarray, rounds: int = 3):
    """Move one object at a time to the identity (or a new singleton) it gains most in, never
    one holding an object it is forbidden with (-inf: its own agent's, another class)."""
    forbid = ~np.isfinite(a)
    a = np.where(forbid, 0.0, a)
    n = len(labels)
    for _ in range(rounds):
        moved = False
        for i in range(n):
            size = max(int(labels.max()) + 2, 1)
            gain = np.bincount(labels, weights=a[i], minlength=size)
            others = forbid[i] & (np.arange(n) != i)
            taken = np.bincount(labels[others], minlength=size) > 0
            here = gain[labels[i]]
            gain[taken] = -np.inf
            gain[labels[i]] = -np.inf
            best = int(np.argmax(gain))
            if gain[best] > max(here, 0.0) + 1e-9:
                labels[i], moved = best, True
            elif here < -1e-9 and (labels == labels[i]).sum() > 1:  # better alone
                labels[i], moved = size - 1, True
        if not moved:
            break
    return labels


def implied_matches(labels: list[np.ndarray], k: int, q: int, weights=None) -> Matches:
    """The matches between agents k and q that shared identities imply."""
    lk, ll = labels[k], labels[q]
    i, j = np.nonzero(lk[:, None] == ll[None, :])
    scores = np.zeros((len(lk), len(ll))) if weights is None else weights
    conf = 1.0 / (1.0 + np.exp(-np.clip(scores[i, j], -CLIP, CLIP))) if weights is not None \
        else np.ones(len(i))
    return Matches(np.stack([i, j], 1).astype(np.int64), conf, scores)


def bev_pose(a: Observation, b: Observation, pairs: np.ndarray) -> dict | None:
    """The rigid bird's-eye transform of a's frame onto b's fit on matched objects (two or
    more), with its RMS residual."""
    if len(pairs) < 2:
        return None
    pa, pb = a.bev[pairs[:, 0]], b.bev[pairs[:, 1]]
    r, t = kabsch_2d(pa, pb)
    rms = float(np.sqrt(((pa @ r.T + t - pb) ** 2).sum(1).mean()))
    return {"frame": "bird's-eye a -> b", "yaw_deg": float(np.degrees(yaw_of(r))),
            "t": [float(t[0]), float(t[1])], "n_matches": int(len(pairs)), "rms_m": rms}


def pair_pose(a: Observation, b: Observation, joint: Matches, pairwise: Matches) -> dict | None:
    """Agent a's pose relative to b for ``match_many``: ``bev_pose`` on the joint matches where
    two or more, else the pairwise matcher's own; with ``sensor_a_to_b``, the 4x4 transform from
    a's sensor frame to b's, as ``coid.match`` gives it."""
    pose, found = bev_pose(a, b, joint.pairs), joint.pairs
    if pose is None:
        pose, found = pairwise.extra.get("relative_pose"), pairwise.pairs
    if pose is None:
        return None
    t_ab = sensor_a_to_b(Pair(a, b), pose, found)
    return pose if t_ab is None else {**pose, "sensor_a_to_b": t_ab.tolist()}


def solve(matcher, observations: list[Observation], threshold: float,
          prepared: dict | None = None) -> JointResult:
    """Joint identities of ``observations`` (one per agent) with ``matcher``'s pair weights at
    ``threshold``; ``prepared`` (k, q) -> the matcher's prepared pair, where already computed."""
    prepared = dict(prepared or {})
    res = JointResult(labels=[])
    for k, q in itertools.combinations(range(len(observations)), 2):
        if (k, q) not in prepared:
            pair = Pair(observations[k], observations[q])
            matcher.check(pair)
            prepared[k, q] = matcher.prepare(pair)
        res.pairwise[k, q] = matcher.decide(prepared[k, q], threshold)
        res.weights[k, q] = matcher.pair_weights(prepared[k, q], threshold)
    res.labels = cluster([len(o) for o in observations], res.weights)
    for k, q in res.weights:
        res.joint[k, q] = implied_matches(res.labels, k, q, res.weights[k, q])
    return res
