"""Method names -> matcher classes; learned methods are imported only when asked for."""

from __future__ import annotations

import importlib

from coid.match.base import Matcher
from coid.match.geometric import (GeometricNoGnssMatcher, GnssConsensusMatcher, GnssMatcher,
                                  HogMatcher)

LEARNING_FREE = {m.name: m for m in (GnssMatcher, HogMatcher, GnssConsensusMatcher,
                                     GeometricNoGnssMatcher)}
# name -> "module:attribute", so that torch is imported only for the networks
LEARNED: dict[str, str] = {}


def method_names() -> list[str]:
    return list(LEARNING_FREE) + list(LEARNED)


def get_matcher(name: str, **kwargs) -> Matcher:
    if name in LEARNING_FREE:
        return LEARNING_FREE[name](**kwargs)
    if name in LEARNED:
        module, attr = LEARNED[name].split(":")
        return getattr(importlib.import_module(module), attr)(**kwargs)
    raise KeyError(f"unknown method {name!r}; known: {', '.join(method_names())}")
