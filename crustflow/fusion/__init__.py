"""Fusion and estimates on arrays (thesis 3.4-3.5, method.md §4-6): window sums on the cell grid, per-transect
and cruise estimates, the uncertainty budget and the sample-based estimate."""
from .uncertainty import error_budget, sample_estimate

__all__ = ["error_budget", "sample_estimate"]
