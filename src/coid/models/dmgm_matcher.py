"""The DMGM matchers (``dmgm``, ``dmgm-nognss``) behind the common Matcher interface.

``prepare_many`` runs the network on a padded batch; ``decide`` applies the row-std θ and the
Hungarian assignment, so the protocol can fit θ without rerunning the network.
"""

from __future__ import annotations

import numpy as np
import torch

from coid.data.types import Matches, Pair
from coid.match.base import Matcher
from coid.models.checkpoint import load_checkpoint, packaged
from coid.models.dmgm import DMGM, DmgmConfig, collate, decide, pair_item, unpad


def load_model(path) -> tuple[DMGM, dict]:
    """(model in eval mode, fp32, the checkpoint dict) of a DMGM checkpoint file."""
    ck = load_checkpoint(path)
    model = DMGM(DmgmConfig.from_dict(ck["model"]))
    model.load_state_dict({k: v.float() for k, v in ck["state_dict"].items()})
    return model.eval(), ck


class DmgmMatcher(Matcher):
    """DMGM with its GNSS term (as the checkpoint's config says).

    Args:
        checkpoint: a checkpoint path; None takes the one shipped for this method name.
        threshold: θ; None takes the checkpoint's (fit on its training runs).
        steps: override K (consensus steps) at inference, e.g. 0 for an ablation.
        batch_size: pairs per forward pass.
        threads: torch CPU threads, or None to leave torch's setting alone.
    """

    name = "dmgm"
    threshold_name = "theta"
    default_threshold = 0.11
    needs_world = True
    needs_features = True

    def __init__(self, checkpoint=None, threshold: float | None = None, steps: int | None = None,
                 batch_size: int = 256, threads: int | None = None, model: DMGM | None = None,
                 **options):
        if model is None:
            model, ck = load_model(checkpoint or packaged(self.name))
            self.checkpoint_info = {k: ck.get(k) for k in ("metrics", "code_version")}
        else:
            model, self.checkpoint_info = model.eval(), {}
        self.model = model
        self.cfg = model.cfg
        self.needs_world = self.cfg.gnss
        self.steps = steps
        self.batch_size = batch_size
        if threads:
            torch.set_num_threads(threads)
        super().__init__(self.cfg.theta if threshold is None else threshold, **options)

    @classmethod
    def available(cls) -> bool:
        """Whether the shipped checkpoint of this method is installed."""
        return packaged(cls.name).exists()

    def prepare(self, pair: Pair) -> np.ndarray:
        return self.prepare_many([pair])[0]

    @torch.no_grad()
    def prepare_many(self, pairs: list[Pair]) -> list[np.ndarray]:
        """[n, m] SoftMax correspondence Y of every pair."""
        out: list[np.ndarray] = []
        for i in range(0, len(pairs), self.batch_size):
            block = pairs[i:i + self.batch_size]
            b = collate([pair_item(p, self.cfg) for p in block])
            out.extend(unpad(self.model(b, steps=self.steps)["Y"], b))
        return out

    def decide(self, prepared: np.ndarray, threshold: float) -> Matches:
        return decide(prepared, threshold)

    def grid(self) -> np.ndarray:
        # a one-hot row of m columns has std sqrt(m - 1) / m: 0.4 at m = 5
        return np.round(np.arange(0.0, 0.4501, 0.005), 4)


class DmgmNoGnssMatcher(DmgmMatcher):
    """DMGM without the GNSS term: the paper's "w/o GPS" row; needs no world positions."""

    name = "dmgm-nognss"
    needs_world = False
