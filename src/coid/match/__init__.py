"""Matchers: scores into one-to-one correspondences."""

import sys
import types

from coid.match.assign import assign, gated_matches
from coid.match.base import CostMatcher, Matcher
from coid.match.registry import get_matcher, method_names

__all__ = ["CostMatcher", "Matcher", "assign", "gated_matches", "get_matcher", "method_names"]


class _CallableModule(types.ModuleType):
    """Makes ``coid.match(obs_a, obs_b, ...)`` the integrator's call (coid.api.match) while
    ``coid.match`` stays the matchers' package."""

    def __call__(self, obs_a, obs_b, **kwargs):
        from coid.api import match

        return match(obs_a, obs_b, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
