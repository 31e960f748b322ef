"""Method names -> matcher classes; learned methods are imported only when asked for."""

from __future__ import annotations

import importlib

from coid.match.base import Matcher
from coid.match.geometric import (
    GeometricNoGnssMatcher,
    GnssConsensusMatcher,
    GnssMatcher,
    HogMatcher,
)

LEARNING_FREE = {m.name: m for m in (GnssMatcher, HogMatcher, GnssConsensusMatcher,
                                     GeometricNoGnssMatcher)}
# name -> "module:attribute", so that torch is imported only for the networks
LEARNED: dict[str, str] = {
    "coid": "coid.match.coid:CoidMatcher",
    "coid-nognss": "coid.match.coid:CoidNoGnssMatcher",
    "coid-nognss-track": "coid.match.coid:CoidNoGnssTrackMatcher",
    "dmgm": "coid.models.dmgm_matcher:DmgmMatcher",
    "dmgm-nognss": "coid.models.dmgm_matcher:DmgmNoGnssMatcher",
    # the paper's baselines (no GNSS): spline GNN + SoftMax, + consensus, + MC-dropout uncertainty
    "gcn-gm": "coid.models.baseline_matchers:GcnGmMatcher",
    "dgmc": "coid.models.baseline_matchers:DgmcMatcher",
    "bdgm": "coid.models.baseline_matchers:BdgmMatcher",
}


def method_names() -> list[str]:
    return list(LEARNING_FREE) + list(LEARNED)


def available_methods() -> list[str]:
    """The learning-free methods, and the learned ones whose dependencies and weights exist."""
    names = list(LEARNING_FREE)
    for name, target in LEARNED.items():
        try:
            cls = getattr(importlib.import_module(target.split(":")[0]), target.split(":")[1])
        except ImportError:
            continue
        if getattr(cls, "available", lambda: True)():
            names.append(name)
    return names


def get_matcher(name: str, **kwargs) -> Matcher:
    if name in LEARNING_FREE:
        return LEARNING_FREE[name](**kwargs)
    if name in LEARNED:
        module, attr = LEARNED[name].split(":")
        return getattr(importlib.import_module(module), attr)(**kwargs)
    raise KeyError(f"unknown method {name!r}; known: {', '.join(method_names())}")
