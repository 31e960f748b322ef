"""The networks behind the common Matcher interface.

``prepare_many`` runs the network on padded batches and keeps what the decision needs (Y, and
BDGM's row uncertainty); ``decide`` applies the threshold, so that the protocol can fit it
without rerunning the network.
"""

from __future__ import annotations

import numpy as np
import torch

from coid.data.types import Pair
from coid.match.base import Matcher
from coid.models.archs import load_model
from coid.models.checkpoint import packaged
from coid.models.common import Batch, collate, pair_item, unpad


class NetworkMatcher(Matcher):
    """A trained network of ``arch``; the threshold is the config's ``threshold_key`` field.

    Args:
        checkpoint: a checkpoint path; None takes the one shipped for this method name.
        threshold: None takes the checkpoint's (fit on its training runs).
        batch_size: pairs per forward pass.
        threads: torch CPU threads, or None to leave torch's setting alone.
        model: a network in memory instead of a checkpoint (training's monitoring, export).
    """

    arch = "dmgm"
    needs_features = True

    def __init__(self, checkpoint=None, threshold: float | None = None, batch_size: int = 256,
                 threads: int | None = None, model=None, **options):
        if model is None:
            model, ck = load_model(checkpoint or packaged(self.name), self.arch)
            self.checkpoint_info = {k: ck.get(k) for k in ("metrics", "code_version")}
        else:
            model, self.checkpoint_info = model.eval(), {}
        self.model = model
        self.cfg = model.cfg
        self.needs_world = bool(getattr(self.cfg, "gnss", False))
        self.batch_size = batch_size
        if threads:
            torch.set_num_threads(threads)
        stored = getattr(self.cfg, self.cfg.threshold_key)
        super().__init__(stored if threshold is None else threshold, **options)

    @classmethod
    def available(cls) -> bool:
        """Whether the shipped checkpoint of this method is installed."""
        return packaged(cls.name).exists()

    def prepare(self, pair: Pair):
        return self.prepare_many([pair])[0]

    @torch.no_grad()
    def prepare_many(self, pairs: list[Pair]) -> list:
        out: list = []
        for i in range(0, len(pairs), self.batch_size):
            b = collate([pair_item(p, self.cfg) for p in pairs[i:i + self.batch_size]])
            out.extend(self.outputs(b))
        return out

    def outputs(self, b: Batch) -> list:
        """Per pair, what ``decide`` takes: by default the [n, m] SoftMax correspondence Y."""
        return unpad(self.model(b)["Y"], b)

    def grid(self) -> np.ndarray:
        raise NotImplementedError
