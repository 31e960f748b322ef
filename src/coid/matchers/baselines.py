"""The paper's baselines behind the common Matcher interface: ``gcn-gm``, ``dgmc``, ``bdgm``.

GCN-GM and DGMC have no covisibility handling: Hungarian on every row, with a confidence τ on
the assigned Y_ij as their one threshold (τ = 0, in the grid, keeps every assignment). BDGM
removes rows whose Monte-Carlo uncertainty exceeds u_max.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Matches
from coid.matchers.assign import confident_hungarian, hungarian
from coid.matchers.network import NetworkMatcher
from coid.models.common import Batch, unpad


class GcnGmMatcher(NetworkMatcher):
    name = "gcn-gm"
    arch = "gcn-gm"
    threshold_name = "tau"
    threshold_label = "tau"
    default_threshold = 0.0

    def decide(self, prepared: np.ndarray, threshold: float):
        return confident_hungarian(prepared, threshold)

    def grid(self) -> np.ndarray:
        return np.round(np.arange(0.0, 0.951, 0.01), 3)


class DgmcMatcher(GcnGmMatcher):
    """DGMC; option ``steps`` overrides K at inference."""

    name = "dgmc"
    arch = "dgmc"
    DEFAULTS = {**NetworkMatcher.DEFAULTS, "steps": None}
    TYPES = {**NetworkMatcher.TYPES, "steps": int}

    def outputs(self, b: Batch) -> list[np.ndarray]:
        return unpad(self.model(b, steps=self.options["steps"])["Y"], b)


class BdgmMatcher(NetworkMatcher):
    """BDGM; option ``samples`` overrides T at inference."""

    name = "bdgm"
    arch = "bdgm"
    threshold_name = "u_max"
    threshold_label = "u_max"
    default_threshold = 1.0
    DEFAULTS = {**NetworkMatcher.DEFAULTS, "samples": None}
    TYPES = {**NetworkMatcher.TYPES, "samples": int}

    def outputs(self, b: Batch) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per pair (Ȳ [n, m], row uncertainty [n])."""
        out = self.model(b, samples=self.options["samples"])
        U = out["U"].detach().float().numpy()
        return [(Y, U[k, :n]) for k, (Y, (n, _)) in enumerate(zip(unpad(out["Y"], b), b.sizes))]

    def decide(self, prepared, threshold: float):
        Y, U = prepared
        return bdgm_decide(Y, U, threshold)

    def grid(self) -> np.ndarray:
        return np.round(np.arange(0.0, 1.0001, 0.01), 3)


def bdgm_decide(Y: np.ndarray, U: np.ndarray, u_max: float) -> Matches:
    """Rows with uncertainty U_i > u_max removed, Hungarian on the rest of Ȳ."""
    keep = np.flatnonzero(U <= u_max + 1e-9)
    return hungarian(Y, keep, {"uncertainty": U, "kept_rows": keep})
