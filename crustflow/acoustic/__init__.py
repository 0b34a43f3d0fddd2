"""Acoustic stage: crust thickness from sub-bottom pings (thesis 3.3, method.md §3)."""
from .csd import csd_envelope, reference_kernel
from .thickness import section_thickness

__all__ = ["csd_envelope", "reference_kernel", "section_thickness"]
