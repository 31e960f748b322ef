"""Observations, pairs, and the readers and writers of pair sets."""

from coid.data.npz import PairSet, load, save
from coid.data.types import CLASS_NAMES, FEATURE_DIM, DataError, Matches, Observation, Pair

__all__ = ["CLASS_NAMES", "FEATURE_DIM", "DataError", "Matches", "Observation", "Pair", "PairSet",
           "load", "save"]
