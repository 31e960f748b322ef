"""The matcher interface every method implements, learned or not.

A matcher splits its work in two so that calibration is cheap: ``prepare(pair)`` does everything
that does not depend on the decision threshold (costs, network outputs), ``decide(prepared, t)``
turns that into one-to-one matches for threshold ``t`` (a gate in metres, a SoftMax-deviation
θ, ...). The evaluation fits ``t`` on calibration data by scanning ``grid()``.

Every matcher declares its options in ``DEFAULTS``; an unknown option, or a value of another
type than its default's, is refused with one line (``OptionError``) naming the valid ones.
"""

from __future__ import annotations

import copy
import os
from typing import Any, ClassVar

import numpy as np

from coid.data.types import DataError, Matches, Pair
from coid.matchers.assign import ASSIGNMENTS, gated_matches

# The most objects a side may have: every method's cost is bounded up to here (at 2,000 a side
# each learning-free and coid matcher needs seconds and well under 1 GB, README "Speed"); a
# larger scene is refused in one line, not left to the kernel. COID_MAX_OBJECTS sets another.
MAX_OBJECTS = 2000


def max_objects() -> int:
    """The size guard's limit: ``COID_MAX_OBJECTS`` where set, else ``MAX_OBJECTS``."""
    value = os.environ.get("COID_MAX_OBJECTS", "")
    try:
        return int(value) if value else MAX_OBJECTS
    except ValueError:
        raise DataError(f"COID_MAX_OBJECTS must be an integer, got {value!r}") from None


class OptionError(DataError):
    """A matcher option that does not exist, or whose value has the wrong type or is not one of
    the allowed choices."""


def check_options(method: str, defaults: dict, options: dict, types: dict | None = None,
                  choices: dict | None = None) -> dict:
    """``defaults`` overlaid with ``options``, each checked against its default's type (an int
    passes for a float; a None default takes None or ``types[key]``) and ``choices``."""
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        known = ", ".join(sorted(defaults)) or "none"
        raise OptionError(f"method '{method}' has no option {', '.join(map(repr, unknown))}; "
                          f"its options: {known}")
    out = dict(defaults)
    for key, value in options.items():
        want = type(defaults[key]) if defaults[key] is not None else (types or {}).get(key)
        if value is not None or defaults[key] is not None:
            if want is not None and not _is(value, want):
                raise OptionError(f"method '{method}': option '{key}' takes "
                                  f"{_type_name(want)}, got {value!r}")
        if not _finite(value):
            raise OptionError(f"method '{method}': option '{key}' holds NaN or infinity")
        allowed = (choices or {}).get(key)
        if allowed is not None and value not in allowed:
            raise OptionError(f"method '{method}': option '{key}' is one of "
                              f"{', '.join(map(str, allowed))}, got {value!r}")
        out[key] = float(value) if want is float else value
    return out


def _finite(value) -> bool:
    """No NaN or infinity anywhere in an option's value (a number, list or dict)."""
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    if isinstance(value, (float, np.floating)):
        return bool(np.isfinite(value))
    return True


def is_number(value) -> bool:
    """A number, Python's or numpy's, and not a boolean (which Python counts as an int)."""
    return _is(value, float)


def is_finite_number(value) -> bool:
    """``is_number`` and neither NaN nor infinite: a threshold, a pose's coordinate."""
    return _is(value, float) and bool(np.isfinite(value))


def _is(value, want) -> bool:
    if want is bool:
        return isinstance(value, (bool, np.bool_))
    if want in (int, float) and isinstance(value, (bool, np.bool_)):
        return False
    if want is float:
        return isinstance(value, (int, float, np.integer, np.floating))
    if want is int:
        return isinstance(value, (int, np.integer))
    return isinstance(value, want)


def _type_name(want) -> str:
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string",
            dict: "an object"}.get(want, want.__name__)


class Matcher:
    name = "matcher"
    threshold_name = "gate"
    threshold_label = "gate (m)"  # the threshold as a figure's axis names it
    default_threshold = 1.0
    needs_world = False  # needs world positions (a GNSS pose)
    needs_features = False  # needs appearance features (HOG) on both sides
    uses_features = False  # reads them where both sides have them, works without
    uses_labels = False  # reads class labels where given (a class mismatch is never matched)
    takes_prior_pose = False  # coid.match(..., prior_pose=...) is accepted
    DEFAULTS: ClassVar[dict] = {}
    TYPES: ClassVar[dict] = {}  # the type of each option whose default is None
    CHOICES: ClassVar[dict] = {}  # the allowed values of a string option

    def __init__(self, threshold: float | None = None, **options):
        if threshold is not None and not is_finite_number(threshold):
            raise OptionError(f"method '{self.name}': threshold must be a finite number, "
                              f"got {threshold!r}")
        self.threshold = self.default_threshold if threshold is None else float(threshold)
        self.options = check_options(self.name, self.DEFAULTS, options, self.TYPES, self.CHOICES)

    def with_options(self, **options) -> Matcher:
        """A copy with these options changed (checked as the constructor checks them); weights
        and other loaded state are shared."""
        new = copy.copy(self)
        new.options = check_options(self.name, self.DEFAULTS, {**self.options, **options},
                                    self.TYPES, self.CHOICES)
        return new

    def check(self, pair: Pair) -> None:
        limit = max_objects()
        if max(len(pair.a), len(pair.b)) > limit:
            raise DataError(f"method '{self.name}': {len(pair.a)} and {len(pair.b)} objects, "
                            f"more than {limit} a side (COID_MAX_OBJECTS raises the limit)")
        if self.needs_world and (pair.a.pos_world is None or pair.b.pos_world is None):
            raise DataError(f"method '{self.name}' needs world positions (a GNSS pose) "
                            "on both sides")
        if self.needs_features and not all(o.features.ndim == 2 and o.features.shape[1] > 0
                                           for o in (pair.a, pair.b)):
            raise DataError(f"method '{self.name}' needs appearance features ('features', the "
                            "pair file's 'x') on both sides")

    def threshold_for(self, pair: Pair) -> float:
        """The threshold ``match`` uses for this pair when given none."""
        return self.threshold

    def prepare(self, pair: Pair) -> Any:
        raise NotImplementedError

    def prepare_many(self, pairs: list[Pair]) -> list:
        """``prepare`` of several pairs; networks override it to run them as one padded batch."""
        return [self.prepare(p) for p in pairs]

    def decide(self, prepared: Any, threshold: float) -> Matches:
        raise NotImplementedError

    def grid(self) -> np.ndarray:
        raise NotImplementedError

    def pair_weights(self, prepared: Any, threshold: float) -> np.ndarray:
        """[n, m] the evidence that object i of a and j of b are one, positive where this
        pair's decision alone would take the match; the joint solver of many agents
        (``joint.py``) sums it within an identity. By default the decision itself: a match's
        confidence (at least 0.001) where it matches, -1 elsewhere."""
        m = self.decide(prepared, threshold)
        w = -np.ones(m.scores.shape)
        w[m.pairs[:, 0], m.pairs[:, 1]] = np.maximum(m.confidence, 1e-3)
        return w

    def authors_grid(self) -> np.ndarray:
        """The thresholds ``--protocol authors`` sweeps on the report pairs: the method's own
        grid, except where the authors' code fixed one (DMGM's θ)."""
        return self.grid()

    def match(self, pair: Pair, threshold: float | None = None) -> Matches:
        self.check(pair)
        return self.decide(self.prepare(pair),
                           self.threshold_for(pair) if threshold is None else threshold)


class CostMatcher(Matcher):
    """A matcher that prepares an [n, m] cost (inf = forbidden) and gates a clipped Hungarian.

    Option ``assignment``: ``clipped`` (the gate inside the Hungarian) or ``filter-after``."""

    DEFAULTS: ClassVar[dict] = {"assignment": "clipped"}
    CHOICES: ClassVar[dict] = {"assignment": ASSIGNMENTS}

    def cost(self, pair: Pair) -> tuple[np.ndarray, dict]:
        raise NotImplementedError

    def prepare(self, pair: Pair):
        if len(pair.a) == 0 or len(pair.b) == 0:
            return np.zeros((len(pair.a), len(pair.b))), {}
        return self.cost(pair)

    def decide(self, prepared, threshold: float) -> Matches:
        cost, extra = prepared
        return gated_matches(cost, threshold, self.options["assignment"], extra)

    def pair_weights(self, prepared, threshold: float) -> np.ndarray:
        """1 - cost / gate: the confidence of ``gated_matches``, negative beyond the gate."""
        if type(self).decide is not CostMatcher.decide:
            return super().pair_weights(prepared, threshold)
        with np.errstate(invalid="ignore"):
            return 1.0 - np.asarray(prepared[0], np.float64) / threshold
