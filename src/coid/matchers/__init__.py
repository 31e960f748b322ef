"""Every matcher, learned or not: scores into one-to-one correspondences.

``get_matcher(name, **options)`` builds one by name (``registry.METHODS``); the integrator's
call on two observations is the function ``coid.match``.
"""

from coid.matchers.assign import assign, gated_matches
from coid.matchers.base import CostMatcher, Matcher, OptionError
from coid.matchers.registry import available_methods, get_matcher, method_names

__all__ = ["CostMatcher", "Matcher", "OptionError", "assign", "available_methods",
           "gated_matches", "get_matcher", "method_names"]
