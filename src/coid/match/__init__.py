"""Matchers: scores into one-to-one correspondences."""

from coid.match.assign import assign, gated_matches
from coid.match.base import CostMatcher, Matcher
from coid.match.registry import get_matcher, method_names

__all__ = ["CostMatcher", "Matcher", "assign", "gated_matches", "get_matcher", "method_names"]
