"""Geostatistical estimate over a survey block (issue #19): arrays in and out, no store access."""
from .estimate import BlockEstimate, block_estimate

__all__ = ["BlockEstimate", "block_estimate"]
