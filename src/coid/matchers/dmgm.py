"""The DMGM matchers (``dmgm``, ``dmgm-nognss``) behind the common Matcher interface.

``prepare_many`` runs the network on a padded batch; ``decide`` applies the row-std θ and the
Hungarian assignment, so the evaluation can fit θ without rerunning the network.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Matches
from coid.matchers.assign import hungarian
from coid.matchers.network import NetworkMatcher
from coid.models.common import Batch, unpad


class DmgmMatcher(NetworkMatcher):
    """DMGM with its GNSS term (as the checkpoint's config says).

    Options: ``steps`` overrides K (consensus steps) at inference, e.g. 0 for an ablation;
    ``batch_size``, ``threads`` as every network.
    """

    name = "dmgm"
    arch = "dmgm"
    threshold_name = "theta"
    threshold_label = "θ (SoftMax row std)"
    default_threshold = 0.11
    needs_world = True
    DEFAULTS = {**NetworkMatcher.DEFAULTS, "steps": None}
    TYPES = {**NetworkMatcher.TYPES, "steps": int}

    def outputs(self, b: Batch) -> list[np.ndarray]:
        """[n, m] SoftMax correspondence Y of every pair."""
        return unpad(self.model(b, steps=self.options["steps"])["Y"], b)

    def decide(self, prepared: np.ndarray, threshold: float):
        return decide(prepared, threshold)

    def grid(self) -> np.ndarray:
        # a one-hot row of m columns has std sqrt(m - 1) / m: 0.4 at m = 5
        return np.round(np.arange(0.0, 0.4501, 0.005), 4)


class DmgmNoGnssMatcher(DmgmMatcher):
    """DMGM without the GNSS term: the paper's "w/o GPS" row; needs no world positions."""

    name = "dmgm-nognss"
    needs_world = False


def row_std(Y: np.ndarray) -> np.ndarray:
    """[n] population standard deviation of each SoftMax row (over the valid columns)."""
    return Y.std(axis=1) if Y.shape[1] else np.zeros(len(Y))


def decide(Y: np.ndarray, theta: float) -> Matches:
    """Non-covisible removal (row std ≥ θ keeps the row), then Hungarian on the kept rows.

    Y is one pair's [n, m] SoftMax correspondence; confidence is Y_ij of each match.
    """
    s = row_std(Y)
    keep = np.flatnonzero(s >= theta) if Y.shape[1] else np.zeros(0, np.int64)
    return hungarian(Y, keep, {"row_std": s, "kept_rows": keep})
