"""The DMGM matchers (``dmgm``, ``dmgm-nognss``) behind the common Matcher interface.

``prepare_many`` runs the network on a padded batch; ``decide`` applies the row-std θ and the
Hungarian assignment, so the evaluation can fit θ without rerunning the network.

Two decisions (option ``decision``):

- ``paper``, the text's order: rows whose population std of Y is below θ are removed first
  (non-covisible), then Hungarian on the kept rows of Y;
- ``authors``, the authors' ``prediction()``: the pair is oriented so that the rows are the
  graph with fewer objects (swapped when a has strictly more), Hungarian over all rows, then the
  rows whose unbiased std (``torch.std``) of Y is ≥ θ count as retrieved. Indices are mapped back
  to (a, b).

Option ``gnss_prior``: the authors' second use of GNSS, W = Y ⊙ rownorm₁(1 / max(‖p_i − p'_j‖,
eps)) with 3-D world distances, maximised by the Hungarian instead of Y (the std is still Y's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from coid.data.types import DataError, Matches, Pair
from coid.matchers.assign import hungarian
from coid.matchers.base import OptionError
from coid.matchers.network import NetworkMatcher
from coid.models.common import Batch, unpad
from coid.models.padded import int8_available, padded_batch, padded_pairs

DECISIONS = ("paper", "authors")


@dataclass
class Prepared:
    """What ``decide`` takes for one pair, in the network's orientation (swapped: b's objects
    are the rows)."""

    Y: np.ndarray  # [rows, cols] SoftMax correspondence
    W: np.ndarray | None  # [rows, cols] Y ⊙ the GNSS prior, or None without it
    swapped: bool


class DmgmMatcher(NetworkMatcher):
    """DMGM with its GNSS term (as the checkpoint's config says).

    Options: ``decision`` (``authors`` or ``paper``, above), ``gnss_prior`` (the GNSS prior on
    Y before the Hungarian; needs world positions), ``steps`` overrides K (consensus steps) at
    inference, e.g. 0 for an ablation; ``precision`` ``fp32``, ``bf16`` (the products with
    weights in bf16, from copies made once, everything else fp32; pays where the CPU has AMX)
    or ``int8`` (the attention layers' weights in int8: one pair's latency, which reading the
    weights bounds; under ``runtime=onnx`` every weight product in int8,
    ``coid.matchers.onnx_runtime``); ``runtime`` ``torch`` or ``onnx`` (the exported
    network, cached on first use; ``--checkpoint X.onnx`` takes one); ``batch_size``,
    ``threads`` as every network.
    """

    name = "dmgm"
    arch = "dmgm"
    threshold_name = "theta"
    threshold_label = "θ (SoftMax row std)"
    default_threshold = 0.11
    needs_world = True
    # batch_size: the pairs of one padded batch, after sorting by size (``network_views``)
    DEFAULTS = {**NetworkMatcher.DEFAULTS, "batch_size": 32, "steps": None,
                "decision": "authors", "gnss_prior": True, "precision": "fp32",
                "runtime": "torch"}
    TYPES = {**NetworkMatcher.TYPES, "steps": int}
    CHOICES = {**NetworkMatcher.CHOICES, "decision": DECISIONS,
               "precision": ("fp32", "bf16", "int8"), "runtime": ("torch", "onnx")}

    def __init__(self, checkpoint=None, threshold: float | None = None, model=None, **options):
        self.onnx_path = None
        if checkpoint is not None and str(checkpoint).endswith(".onnx"):
            from coid.matchers.onnx_runtime import network_of_onnx

            self.onnx_path, model = checkpoint, network_of_onnx(checkpoint, self.arch)
            options.setdefault("runtime", "onnx")
        self.source = checkpoint
        super().__init__(checkpoint, threshold, model, **options)

    def _apply(self) -> None:
        super()._apply()
        self.needs_world = bool(getattr(self.cfg, "gnss", False)) or self.options["gnss_prior"]
        self._session = None  # the ONNX session, opened on first use
        onnx = self.options["runtime"] == "onnx"
        if onnx and self.options["precision"] == "bf16":
            raise OptionError(f"method '{self.name}': runtime=onnx runs fp32 or int8; "
                              "precision=bf16 is torch's")
        if onnx and self.options["precision"] == "int8":
            from coid.matchers.onnx_runtime import quantization_available

            if not quantization_available():
                raise OptionError(f"method '{self.name}': precision=int8 with runtime=onnx "
                                  "needs onnxruntime.quantization, absent from this onnxruntime")
        elif self.options["precision"] == "int8" and not int8_available():
            raise OptionError(f"method '{self.name}': precision=int8 needs torch's quantized "
                              "ops (torch.ops.quantized.linear_dynamic), absent from this torch")

    def batch_outputs(self, items: list) -> list[np.ndarray]:
        """[n, m] Y of every pair: the padded path of ``coid.models.padded`` (or the exported
        network under ``runtime=onnx``)."""
        if self.options["runtime"] == "onnx":
            from coid.matchers.onnx_runtime import onnx_outputs

            return onnx_outputs(self, items)
        pp = padded_pairs(items)
        Y = self.model.infer(pp, self.options["steps"], self.options["precision"])
        return [a[:n, :m] for a, (n, m) in zip(Y.float().numpy(), pp.sizes)]

    def check(self, pair: Pair) -> None:
        if self.options["gnss_prior"] and (pair.a.pos_world is None or pair.b.pos_world is None):
            raise DataError(f"method '{self.name}' with gnss_prior=true needs world positions "
                            "(a GNSS pose) on both sides; use --option gnss_prior=false")
        super().check(pair)

    def oriented(self, pairs: list[Pair]) -> tuple[list[Pair], list[bool]]:
        """Each pair as the network sees it (``decision=authors``: the graph with fewer objects
        as the rows) and whether it was swapped."""
        swap = [self.options["decision"] == "authors" and len(p.a) > len(p.b) for p in pairs]
        return [Pair(p.b, p.a, p.pair_id, p.run, p.frame) if s else p
                for p, s in zip(pairs, swap)], swap

    def network_batches(self, views: list[Pair]) -> list[list[int]]:
        """The indices of ``views`` that run as one padded batch: sorted by size (rows, then
        columns) and cut into ``batch_size`` chunks, so that a batch pads little and its
        intermediates stay in the cache. ``coid bench``'s floor counts these same batches."""
        order = sorted(range(len(views)), key=lambda k: (len(views[k].a), len(views[k].b)))
        size = self.options["batch_size"]
        return [order[i:i + size] for i in range(0, len(order), size)]

    def prepare_many(self, pairs: list[Pair]) -> list[Prepared]:
        views, swap = self.oriented(pairs)
        if self.options["runtime"] == "onnx":
            Ys = super().prepare_many(views)
        else:
            Ys = self.network_outputs(views)
        eps = float(getattr(self.cfg, "gnss_eps", 0.1))
        return [Prepared(Y, gnss_prior(Y, v.a.pos_world, v.b.pos_world, eps)
                         if self.options["gnss_prior"] else None, s)
                for Y, v, s in zip(Ys, views, swap)]

    @torch.inference_mode()
    def network_outputs(self, views: list[Pair]) -> list[np.ndarray]:
        """[n, m] Y of every pair, in the input order, by ``network_batches``' batches."""
        out: list = [None] * len(views)
        for idx in self.network_batches(views):
            pp = padded_batch([views[k] for k in idx], self.cfg)
            Y = self.model.infer(pp, self.options["steps"], self.options["precision"])
            for k, y, (n, m) in zip(idx, Y.float().numpy(), pp.sizes):
                out[k] = y[:n, :m]
        return out

    def outputs(self, b: Batch) -> list[np.ndarray]:
        """[n, m] SoftMax correspondence Y of every pair."""
        return unpad(self.model(b, steps=self.options["steps"])["Y"], b)

    def decide(self, prepared: Prepared | np.ndarray, threshold: float) -> Matches:
        if isinstance(prepared, np.ndarray):  # a bare Y (training's dev check): no swap, no prior
            prepared = Prepared(prepared, None, False)
        rule = decide_authors if self.options["decision"] == "authors" else decide
        m = rule(prepared.Y, threshold, prepared.W)
        return swap_back(m) if prepared.swapped else m

    def grid(self) -> np.ndarray:
        # a one-hot row of m columns has population std sqrt(m - 1) / m (0.4 at m = 5) and
        # unbiased std 1 / sqrt(m) (0.45 at m = 5)
        return np.round(np.arange(0.0, 0.5001, 0.005), 4)

    def authors_grid(self) -> np.ndarray:
        return np.round(np.linspace(0.0, 0.5, 51), 2)  # test_rural_ours.py's θ sweep


class DmgmNoGnssMatcher(DmgmMatcher):
    """DMGM without the GNSS term: the paper's "w/o GPS" row; needs no world positions (unless
    ``gnss_prior=true`` is asked for)."""

    name = "dmgm-nognss"
    needs_world = False
    DEFAULTS = {**DmgmMatcher.DEFAULTS, "gnss_prior": False}


def gnss_prior(Y: np.ndarray, p_a: np.ndarray, p_b: np.ndarray, eps: float = 0.1
               ) -> np.ndarray:
    """W [n, m] = Y ⊙ rownorm₁(1 / max(‖p_i − p'_j‖, eps)), p the [n, 3] and [m, 3] world
    positions (the authors have no eps: a zero distance gives them inf)."""
    d = np.linalg.norm(np.asarray(p_a, np.float64)[:, None] - np.asarray(p_b, np.float64)[None],
                       axis=-1)
    T = 1.0 / np.maximum(d, eps)
    return Y * (T / np.maximum(T.sum(1, keepdims=True), 1e-12))


def row_std(Y: np.ndarray, ddof: int = 0) -> np.ndarray:
    """[n] standard deviation of each SoftMax row over the valid columns: population (ddof 0,
    the paper's decision) or unbiased (ddof 1, ``torch.std`` as the authors' code)."""
    if Y.shape[1] <= ddof:
        return np.zeros(len(Y))
    return Y.std(axis=1, ddof=ddof)


def decide(Y: np.ndarray, theta: float, W: np.ndarray | None = None) -> Matches:
    """The paper's order: non-covisible removal (population row std ≥ θ keeps the row), then
    Hungarian on the kept rows of Y (of W with the GNSS prior).

    Y is one pair's [n, m] SoftMax correspondence; confidence is Y_ij of each match.
    """
    s = row_std(Y)
    keep = np.flatnonzero(s >= theta) if Y.shape[1] else np.zeros(0, np.int64)
    m = hungarian(Y if W is None else W, keep, {"row_std": s, "kept_rows": keep})
    return _confidence_from(m, Y)


def decide_authors(Y: np.ndarray, theta: float, W: np.ndarray | None = None) -> Matches:
    """The authors' order: Hungarian over all rows of Y (of W with the GNSS prior), then the
    assigned rows whose unbiased row std of Y is ≥ θ are retrieved."""
    s = row_std(Y, ddof=1)
    m = hungarian(Y if W is None else W, None, {"row_std": s})
    keep = s[m.pairs[:, 0]] >= theta if len(m.pairs) else np.zeros(0, bool)
    m.extra["kept_rows"] = m.pairs[keep, 0]
    return _confidence_from(Matches(m.pairs[keep], m.confidence[keep], Y, m.extra), Y)


def _confidence_from(m: Matches, Y: np.ndarray) -> Matches:
    """Confidence and scores are Y's, whatever the Hungarian maximised."""
    conf = Y[m.pairs[:, 0], m.pairs[:, 1]].astype(np.float64) if len(m.pairs) else np.zeros(0)
    return Matches(m.pairs, conf, Y, m.extra)


def swap_back(m: Matches) -> Matches:
    """Matches of the swapped pair (rows = b) as (a, b) index pairs, scores [n_a, n_b]."""
    extra = dict(m.extra)
    extra["swapped"] = True
    return Matches(m.pairs[:, ::-1].copy(), m.confidence, m.scores.T, extra)
