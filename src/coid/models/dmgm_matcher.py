"""The DMGM matchers (``dmgm``, ``dmgm-nognss``) behind the common Matcher interface.

``prepare_many`` runs the network on a padded batch; ``decide`` applies the row-std θ and the
Hungarian assignment, so the protocol can fit θ without rerunning the network.
"""

from __future__ import annotations

import numpy as np

from coid.models.common import Batch, unpad
from coid.models.dmgm import decide
from coid.models.net_matcher import NetworkMatcher


class DmgmMatcher(NetworkMatcher):
    """DMGM with its GNSS term (as the checkpoint's config says).

    Args:
        checkpoint: a checkpoint path; None takes the one shipped for this method name.
        threshold: θ; None takes the checkpoint's (fit on its training runs).
        steps: override K (consensus steps) at inference, e.g. 0 for an ablation.
        batch_size: pairs per forward pass.
        threads: torch CPU threads, or None to leave torch's setting alone.
    """

    name = "dmgm"
    arch = "dmgm"
    threshold_name = "theta"
    default_threshold = 0.11
    needs_world = True

    def __init__(self, checkpoint=None, threshold: float | None = None, steps: int | None = None,
                 batch_size: int = 256, threads: int | None = None, model=None, **options):
        self.steps = steps
        super().__init__(checkpoint, threshold, batch_size, threads, model, **options)

    def outputs(self, b: Batch) -> list[np.ndarray]:
        """[n, m] SoftMax correspondence Y of every pair."""
        return unpad(self.model(b, steps=self.steps)["Y"], b)

    def decide(self, prepared: np.ndarray, threshold: float):
        return decide(prepared, threshold)

    def grid(self) -> np.ndarray:
        # a one-hot row of m columns has std sqrt(m - 1) / m: 0.4 at m = 5
        return np.round(np.arange(0.0, 0.4501, 0.005), 4)


class DmgmNoGnssMatcher(DmgmMatcher):
    """DMGM without the GNSS term: the paper's "w/o GPS" row; needs no world positions."""

    name = "dmgm-nognss"
    needs_world = False
