"""Fusion and estimates (thesis 3.4-3.5, method.md §4-6). So far: the uncertainty budget and the
sample-based estimate (issue #6, partly)."""
from .uncertainty import error_budget, sample_estimate

__all__ = ["error_budget", "sample_estimate"]
