"""CBM, context-based matching (Song et al., "A Spatial Calibration Method for Robust Cooperative
Perception", arXiv 2304.12033), learning-free, re-written for coid from the paper's description.

Each object's local context is the other objects' positions in that object's frame. A candidate
pairing (i, j) is supported by every pairing (k, l) whose context vectors agree in angle (σ₁)
and in L1 distance (σ₂); the pairings that one candidate's support makes one-to-one, grown by
the other supporters' fine matches (σ₃), are its consistent set, and the candidate with the
largest set wins (global consensus). Its pairings give the pose by SVD.

CAD gives object centres, no box yaw, so each object's frame is the common frame's axes: the
GNSS prior's rotation for ``cbm`` (world x-y), a swept rotation of a's bird's-eye view for
``cbm-noprior`` (``rotations`` hypotheses; 1 is the paper's prior-free form, no rotation).
The model card ``checkpoints/peers.md`` lists every departure from the paper.
"""

from __future__ import annotations

import numpy as np

from coid.matchers.base import CostMatcher
from coid.matchers.geometric import class_mask, distances, pose_extra
from coid.matchers.registration import kabsch_2d, residuals


def local_context(x: np.ndarray) -> np.ndarray:
    """[n, n, 2]: entry (i, k) is object k's position in object i's frame (axes shared)."""
    return x[None, :, :] - x[:, None, :]


def local_matching(a, b, allowed, sigma1: float, sigma2: float, sigma3: float):
    """Each candidate's supporters, coarse M and fine M_G, both [n, m, n, m] bool.

    M[i, j, k, l]: pairing (k, l) agrees with candidate (i, j): the context vectors of k around
    i and of l around j differ by at most σ₁ (radians, sign-free as in the paper) in direction
    and σ₂ metres in L1 norm (σ₃ for M_G). The candidate itself is always its own supporter; a
    candidate with no other supporter is dropped.
    """
    p, q = local_context(a), local_context(b)
    dot = np.einsum("ikd,jld->ijkl", p, q)
    norm = np.linalg.norm(p, axis=2)[:, None, :, None] * np.linalg.norm(q, axis=2)[None, :, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        angle = np.arccos(np.clip(np.abs(dot) / norm, 0.0, 1.0))
    l1 = np.abs(p[:, None, :, None, :] - q[None, :, None, :, :]).sum(4)
    ok = (angle <= sigma1) & allowed[None, None]
    n, m = allowed.shape
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    ok[i, j, i, j] = allowed  # (i, j) supports itself (its context vector is zero)
    coarse, fine = ok & (l1 <= sigma2), ok & (l1 <= sigma3)
    coarse &= allowed[:, :, None, None]
    coarse[coarse.sum((2, 3)) <= 1] = False
    return coarse, fine


def one_to_one(s: np.ndarray) -> np.ndarray:
    """Entries of the [..., n, m] bool s alone in both their row and their column."""
    return s & (s.sum(-1, keepdims=True) == 1) & (s.sum(-2, keepdims=True) == 1)


def global_matching(coarse, fine):
    """[n, m, n, m] each candidate's consistent set: its unambiguous supporters, plus the
    ambiguous ones that a fine match of an unambiguous supporter confirms, kept one-to-one."""
    sure = one_to_one(coarse)
    confirmed = np.tensordot(sure.astype(np.float32), fine.astype(np.float32), 2) >= 1
    return one_to_one(sure | (coarse & ~sure & confirmed))


def consensus(a, b, allowed, sigma1, sigma2, sigma3, absolute_dis_lim=None):
    """The largest consistent set of pairings ([n, m] bool) and its size.

    absolute_dis_lim: where a and b share a frame (the prior applied), a set whose pairings are
    on average farther apart than this (metres) does not count.
    """
    if allowed.size == 0:
        return np.zeros(allowed.shape, bool), 0
    sets = global_matching(*local_matching(a, b, allowed, sigma1, sigma2, sigma3))
    count = sets.sum((2, 3)).astype(np.float64)
    if absolute_dis_lim is not None:
        d = distances(a, b)
        with np.errstate(invalid="ignore"):
            mean = (sets * d).sum((2, 3)) / np.maximum(count, 1)
        count[mean > absolute_dis_lim] = 0
    best = np.unravel_index(int(np.argmax(count)), count.shape)
    return sets[best], int(count[best])


def svd_pose(a, b, chosen: np.ndarray):
    """(R, t) refit on the chosen pairings: SVD for two or more, a translation for one."""
    i, j = np.nonzero(chosen)
    if len(i) >= 2:
        return kabsch_2d(a[i], b[j])
    if len(i) == 1:
        return np.eye(2), b[j[0]] - a[i[0]]
    return np.eye(2), np.zeros(2)


def rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


class CbmMatcher(CostMatcher):
    """Options, as the paper names them: ``sigma1`` (degrees), ``sigma2``, ``sigma3``,
    ``absolute_dis_lim`` (metres); ``matches``: ``pose`` (every allowed pair, by its residual
    under the refit pose) or ``consensus`` (the paper: only the consensus set's pairings);
    ``classes``: forbid class mismatches (coid's; CBM has no classes). The defaults were chosen
    by out-of-fold F1 over runs 069-083 (model card ``checkpoints/peers.md``)."""

    name = "cbm"
    default_threshold = 3.6  # fit on runs 069-083, as every stored gate
    needs_world = True
    frame = "world x-y correction"
    DEFAULTS = {**CostMatcher.DEFAULTS, "sigma1": 10.0, "sigma2": 3.0, "sigma3": 1.0,
                "absolute_dis_lim": 20.0, "matches": "pose", "classes": True}
    CHOICES = {**CostMatcher.CHOICES, "matches": ("consensus", "pose")}

    def points(self, pair):
        return pair.a.world_xy.astype(np.float64), pair.b.world_xy.astype(np.float64)

    def search(self, a, b, allowed):
        """The consensus set, searched in the frame the prior gives."""
        o = self.options
        return consensus(a, b, allowed, np.radians(o["sigma1"]), o["sigma2"], o["sigma3"],
                         o["absolute_dis_lim"])[0]

    def cost(self, pair):
        a, b = self.points(pair)
        allowed = class_mask(pair) if self.options["classes"] else np.ones((len(a), len(b)), bool)
        chosen = self.search(a, b, allowed)
        r, t = svd_pose(a, b, chosen)
        ok = chosen if self.options["matches"] == "consensus" else allowed
        cost = np.where(ok, residuals(a, b, r, t), np.inf)
        return cost, pose_extra(r, t, int(chosen.sum()), self.frame)

    def grid(self):
        return np.arange(0.2, 6.01, 0.2)


class CbmNoPriorMatcher(CbmMatcher):
    """CBM without a prior: a's bird's-eye view turned by each of ``rotations`` evenly spaced
    angles (1: none, the paper's form), the largest consensus over all of them; no absolute
    distance limit (the frames share no origin)."""

    name = "cbm-noprior"
    default_threshold = 3.6
    needs_world = False
    frame = "bird's-eye a -> b"
    DEFAULTS = {**CbmMatcher.DEFAULTS, "rotations": 36}

    def points(self, pair):
        return pair.a.bev.astype(np.float64), pair.b.bev.astype(np.float64)

    def search(self, a, b, allowed):
        o = self.options
        if o["rotations"] < 1:
            raise ValueError("cbm-noprior: rotations must be at least 1")
        best, best_count = np.zeros(allowed.shape, bool), -1
        for theta in np.arange(o["rotations"]) * (2 * np.pi / o["rotations"]):
            chosen, count = consensus(a @ rotation(theta).T, b, allowed,
                                      np.radians(o["sigma1"]), o["sigma2"], o["sigma3"])
            if count > best_count:
                best, best_count = chosen, count
        return best
