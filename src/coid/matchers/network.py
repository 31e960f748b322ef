"""The networks behind the common Matcher interface.

``prepare_many`` runs the network on padded batches and keeps what the decision needs (Y, and
BDGM's row uncertainty); ``decide`` applies the threshold, so that the evaluation can fit it
without rerunning the network.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import torch

from coid.data.types import DataError, Pair
from coid.matchers.base import Matcher, OptionError
from coid.matchers.registry import arch_of, build_network, installed_weights
from coid.models.checkpoint import load_checkpoint
from coid.models.common import Batch, collate, pair_item, unpad


def load_network(path, arch: str | None = None):
    """(network in eval mode, fp32, the checkpoint dict) of a checkpoint file; with ``arch``, a
    checkpoint of another architecture is refused."""
    ck = load_checkpoint(path)
    found = arch_of(ck)
    if arch is not None and found != arch:
        raise DataError(f"{path}: a {found} checkpoint, not {arch}")
    model = build_network(found, ck["model"], stored=True)
    model.load_state_dict({k: v.float() if v.is_floating_point() else v
                           for k, v in ck["state_dict"].items()})
    return model.eval(), ck


class NetworkMatcher(Matcher):
    """A trained network of ``arch``; the threshold is the config's ``threshold_key`` field.

    Args:
        checkpoint: a checkpoint path; None takes the one shipped for this method name.
        threshold: None takes the checkpoint's (fit on calibration runs at export).
        model: a network in memory instead of a checkpoint (training's monitoring, export).

    Options: ``batch_size`` (pairs per forward pass), ``threads`` (torch CPU threads, None
    leaves torch's setting alone).
    """

    arch = "dmgm"
    needs_features = True
    DEFAULTS: ClassVar[dict] = {"batch_size": 256, "threads": None}
    TYPES: ClassVar[dict] = {"threads": int}

    def __init__(self, checkpoint=None, threshold: float | None = None, model=None, **options):
        if model is None:
            model, ck = load_network(checkpoint or installed_weights(self.name), self.arch)
            self.checkpoint_info = {k: ck.get(k) for k in ("metrics", "code_version")}
        else:
            model, self.checkpoint_info = model.eval(), {}
        self.model = model
        self.cfg = model.cfg
        self.needs_world = bool(getattr(self.cfg, "gnss", False))
        stored = getattr(self.cfg, self.cfg.threshold_key)
        super().__init__(stored if threshold is None else threshold, **options)
        self._apply()

    def with_options(self, **options) -> NetworkMatcher:
        new = super().with_options(**options)
        new._apply()
        return new

    def _apply(self) -> None:
        if self.options["batch_size"] < 1:
            raise OptionError(f"method '{self.name}': option 'batch_size' must be >= 1, got "
                              f"{self.options['batch_size']}")
        if self.options["threads"]:
            torch.set_num_threads(self.options["threads"])

    def prepare(self, pair: Pair):
        return self.prepare_many([pair])[0]

    @torch.inference_mode()
    def prepare_many(self, pairs: list[Pair]) -> list:
        out: list = []
        size = self.options["batch_size"]
        for i in range(0, len(pairs), size):
            out.extend(self.batch_outputs([pair_item(p, self.cfg) for p in pairs[i:i + size]]))
        return out

    def batch_outputs(self, items: list) -> list:
        """``outputs`` of one batch of pair items (a network with its own batching overrides)."""
        return self.outputs(collate(items))

    def outputs(self, b: Batch) -> list:
        """Per pair, what ``decide`` takes: by default the [n, m] SoftMax correspondence Y."""
        return unpad(self.model(b)["Y"], b)

    def grid(self) -> np.ndarray:
        raise NotImplementedError
