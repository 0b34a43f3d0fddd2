"""The survey report (``crustflow report``): maps, tables, profiles, a section gallery, the classifier and
the provenance, as one HTML file with its figures."""
from .build import build_report

__all__ = ["build_report"]
