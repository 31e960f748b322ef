"""pygmtools' classic solvers (Wang et al., "Pygmtools: A Python Graph Matching Toolkit", JMLR
2024) on coid's cues: the optional ``gm`` extra, numpy backend, no network weights.

- ``gm-rrwm`` (Cho et al. 2010), ``gm-ipfp`` (Leordeanu et al. 2009), ``gm-sm`` (Leordeanu and
  Hebert 2005): quadratic assignment on the affinity K [nm, nm]. Its diagonal is the node
  affinity; entry ((i, j), (k, l)) is how well the span i-k in a's bird's-eye view and j-l in
  b's agree in length (any rigid motion keeps it). The solver's soft answer is made one-to-one
  by Hungarian, and a pairing is kept where its node affinity reaches τ.
- ``gm-sinkhorn``: Sinkhorn with a dustbin row and column on the node affinity alone, then
  Hungarian where leaving a pair unmatched is worth τ (pygmtools' ``unmatch``).

The node affinity of (i, j): zero across classes, else exp(-d² / 2σ²) of the GNSS world distance
d, times (1 - w) + w · the HOG cosine similarity (``appearance`` w).
"""

from __future__ import annotations

import numpy as np
import pygmtools

from coid.data.types import Matches
from coid.matchers.assign import assign
from coid.matchers.base import Matcher
from coid.matchers.geometric import class_mask, distances
from coid.matchers.scorer import cosine

pygmtools.set_backend("numpy")
SOLVERS = {"gm-rrwm": pygmtools.rrwm, "gm-ipfp": pygmtools.ipfp, "gm-sm": pygmtools.sm}


def node_affinity(pair, sigma: float, appearance: float) -> np.ndarray:
    """[n, m] in [0, 1]: class agreement x GNSS proximity x appearance."""
    d = distances(pair.a.world_xy.astype(np.float64), pair.b.world_xy.astype(np.float64))
    out = class_mask(pair) * np.exp(-0.5 * (d / sigma) ** 2)
    if appearance:
        sim = np.clip(cosine(pair.a.features, pair.b.features), 0.0, 1.0)
        out = out * ((1.0 - appearance) + appearance * sim)
    return out


def edge_affinity(a, b, sigma: float) -> np.ndarray:
    """[n, m, n, m] exp(-(|a_i a_k| - |b_j b_l|)² / 2σ²) for i ≠ k and j ≠ l, else 0."""
    da, db = distances(a, a), distances(b, b)
    e = np.exp(-0.5 * ((da[:, None, :, None] - db[None, :, None, :]) / sigma) ** 2)
    n, m = len(a), len(b)
    e[np.arange(n), :, np.arange(n), :] = 0.0
    e[:, np.arange(m), :, np.arange(m)] = 0.0
    return e


def affinity_matrix(node: np.ndarray, edge: np.ndarray, n1max: int, n2max: int) -> np.ndarray:
    """[n1max·n2max, n1max·n2max] K in pygmtools' order (entry (i, j) at j·n1max + i, padded
    with zeros); edges only between pairings that are both allowed."""
    n, m = node.shape
    allowed = node > 0
    k = np.zeros((n1max, n2max, n1max, n2max))
    k[:n, :m, :n, :m] = edge * allowed[:, :, None, None] * allowed[None, None]
    i, j = np.arange(n)[:, None], np.arange(m)[None]
    k[i, j, i, j] = node
    return k.transpose(1, 0, 3, 2).reshape(n1max * n2max, n1max * n2max)


def batches(sizes: list[tuple[int, int]], batch: int) -> list[np.ndarray]:
    """Indices in groups of ``batch``, pairs of like size together (less padding)."""
    order = np.argsort([n * m for n, m in sizes], kind="stable")
    return [order[k:k + batch] for k in range(0, len(order), batch)]


def unmatched_hungarian(x: np.ndarray, tau: float) -> np.ndarray:
    """[k, 2] pairings of the one-to-one x where a pairing is kept only if x_ij beats leaving
    both unmatched, τ (pygmtools' unmatch scores, τ/2 a side)."""
    n, m = x.shape
    hard = pygmtools.hungarian(x, unmatch1=np.full(n, tau / 2), unmatch2=np.full(m, tau / 2))
    return np.argwhere(hard > 0.5).astype(np.int64)


class GmMatcher(Matcher):
    """Options: ``sigma`` (m, the GNSS distance scale of the node affinity), ``edge_sigma`` (m,
    the span-length tolerance), ``appearance`` (the HOG weight w), ``max_iter``. Defaults
    chosen by out-of-fold F1 over runs 069-083 (model card ``checkpoints/peers.md``)."""

    name = "gm-rrwm"
    threshold_name = "tau"
    threshold_label = "τ (node affinity)"
    default_threshold = 0.4  # fit on runs 069-083 (all three QAP solvers), as every stored gate
    needs_world = True
    DEFAULTS = {"sigma": 5.0, "edge_sigma": 2.0, "appearance": 0.0, "max_iter": 50}

    BATCH = 32  # pairs per solver call: pygmtools' numpy loops cost per call, not per pair

    @property
    def needs_features(self) -> bool:  # HOG only enters with an appearance weight
        return self.options["appearance"] > 0

    def prepare(self, pair):
        return self.prepare_many([pair])[0]

    def prepare_many(self, pairs):
        o = self.options
        nodes = [node_affinity(p, o["sigma"], o["appearance"]) for p in pairs]
        out = [(node, np.zeros(node.shape)) for node in nodes]
        live = [k for k, node in enumerate(nodes) if node.size]
        for group in batches([nodes[k].shape for k in live], self.BATCH):
            ks = [live[g] for g in group]
            n1 = np.array([nodes[k].shape[0] for k in ks])
            n2 = np.array([nodes[k].shape[1] for k in ks])
            K = np.stack([affinity_matrix(
                nodes[k], edge_affinity(pairs[k].a.bev.astype(np.float64),
                                        pairs[k].b.bev.astype(np.float64), o["edge_sigma"]),
                n1.max(), n2.max()) for k in ks])
            # IPFP's line search divides by a zero curvature on flat steps, then takes the
            # full step (pygmtools' own rule): the warning says nothing to a user
            with np.errstate(invalid="ignore", divide="ignore"):
                x = SOLVERS[self.name](K, n1, n2, max_iter=o["max_iter"])
            hard = pygmtools.hungarian(x, n1, n2)
            for b, k in enumerate(ks):
                out[k] = (nodes[k], hard[b, :n1[b], :n2[b]] * (nodes[k] > 0))
        return out

    def decide(self, prepared, threshold):
        node, hard = prepared
        keep = (hard > 0.5) & (node >= threshold) & (node > 0)
        pairs = np.argwhere(keep).astype(np.int64)
        return Matches(pairs, node[pairs[:, 0], pairs[:, 1]], node + hard, {})

    def grid(self):
        return np.r_[np.arange(0.005, 0.1, 0.005), np.arange(0.1, 0.96, 0.05)]


class GmIpfpMatcher(GmMatcher):
    name = "gm-ipfp"


class GmSmMatcher(GmMatcher):
    name = "gm-sm"


class GmSinkhornMatcher(GmMatcher):
    """Options: ``sigma``, ``appearance`` (as the others), ``temperature`` (Sinkhorn's τ),
    ``dustbin`` (the dustbin's score, on the node affinity's scale), ``max_iter``."""

    name = "gm-sinkhorn"
    threshold_label = "τ (transport mass)"
    default_threshold = 0.55
    DEFAULTS = {"sigma": 5.0, "appearance": 0.0, "temperature": 0.05, "dustbin": 0.05,
                "max_iter": 50}

    def prepare_many(self, pairs):
        o = self.options
        nodes = [node_affinity(p, o["sigma"], o["appearance"]) for p in pairs]
        out = [np.zeros(node.shape) for node in nodes]
        live = [k for k, node in enumerate(nodes) if node.size]
        for group in batches([nodes[k].shape for k in live], self.BATCH):
            ks = [live[g] for g in group]
            n1 = np.array([nodes[k].shape[0] for k in ks])
            n2 = np.array([nodes[k].shape[1] for k in ks])
            s = np.zeros((len(ks), n1.max(), n2.max()))
            for b, k in enumerate(ks):
                s[b, :n1[b], :n2[b]] = nodes[k]
            x = pygmtools.sinkhorn(s, n1, n2, unmatch1=np.full(s.shape[:2], o["dustbin"]),
                                   unmatch2=np.full((len(ks), s.shape[2]), o["dustbin"]),
                                   max_iter=o["max_iter"], tau=o["temperature"],
                                   batched_operation=True)
            for b, k in enumerate(ks):
                out[k] = np.where(nodes[k] > 0, x[b, :n1[b], :n2[b]], 0.0)
        return out

    def decide(self, prepared, threshold):
        # the clipped Hungarian is pygmtools' unmatch Hungarian (unmatched_hungarian) exactly,
        # without its per-call overhead: a pair is kept where x_ij beats τ
        x = prepared
        r, c = assign(np.where(x > 0, 1.0 - x, np.inf), 1.0 - threshold)
        pairs = np.stack([r, c], 1)
        return Matches(pairs, x[r, c], x, {})
