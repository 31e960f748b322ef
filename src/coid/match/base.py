"""The matcher interface every method implements, learned or not.

A matcher splits its work in two so that calibration is cheap: ``prepare(pair)`` does everything
that does not depend on the decision threshold (costs, network outputs), ``decide(prepared, t)``
turns that into one-to-one matches for threshold ``t`` (a gate in metres, a SoftMax-deviation
θ, ...). The protocol fits ``t`` on calibration data by scanning ``grid()``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coid.data.types import DataError, Matches, Pair
from coid.match.assign import gated_matches


class Matcher:
    name = "matcher"
    threshold_name = "gate"
    default_threshold = 1.0
    needs_world = False  # needs world positions (a GNSS pose)
    needs_features = False

    def __init__(self, threshold: float | None = None, **options):
        self.threshold = self.default_threshold if threshold is None else float(threshold)
        self.options = options

    def check(self, pair: Pair) -> None:
        if self.needs_world and (pair.a.pos_world is None or pair.b.pos_world is None):
            raise DataError(f"method '{self.name}' needs world positions (a GNSS pose) "
                            "on both sides")

    def prepare(self, pair: Pair) -> Any:
        raise NotImplementedError

    def prepare_many(self, pairs: list[Pair]) -> list:
        """``prepare`` of several pairs; networks override it to run them as one padded batch."""
        return [self.prepare(p) for p in pairs]

    def decide(self, prepared: Any, threshold: float) -> Matches:
        raise NotImplementedError

    def grid(self) -> np.ndarray:
        raise NotImplementedError

    def match(self, pair: Pair, threshold: float | None = None) -> Matches:
        self.check(pair)
        return self.decide(self.prepare(pair), self.threshold if threshold is None else threshold)


class CostMatcher(Matcher):
    """A matcher that prepares an [n, m] cost (inf = forbidden) and gates a clipped Hungarian."""

    def __init__(self, threshold: float | None = None, assignment: str = "clipped", **options):
        super().__init__(threshold, **options)
        self.assignment = assignment

    def cost(self, pair: Pair) -> tuple[np.ndarray, dict]:
        raise NotImplementedError

    def prepare(self, pair: Pair):
        if len(pair.a) == 0 or len(pair.b) == 0:
            return np.zeros((len(pair.a), len(pair.b))), {}
        return self.cost(pair)

    def decide(self, prepared, threshold: float) -> Matches:
        cost, extra = prepared
        return gated_matches(cost, threshold, self.assignment, extra)
