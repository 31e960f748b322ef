"""Metrics, the evaluation protocol, experiments and plots."""
