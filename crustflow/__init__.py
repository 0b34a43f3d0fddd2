"""crustflow: cobalt-rich crust maps and inventories from AUV/ROV survey data."""
__version__ = "0.1.0"

from .fusion import error_budget, sample_estimate  # noqa: E402  (public API at the top level)

__all__ = ["__version__", "error_budget", "sample_estimate"]
