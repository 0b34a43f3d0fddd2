"""crustflow: cobalt-rich crust maps and inventories from AUV/ROV survey data.

The public functions at the top level are loaded on first use (PEP 562), so that importing any part of
crustflow (``crustflow.errors``, ``crustflow.io``) does not load the stages above it.
"""
from __future__ import annotations

import importlib

__version__ = "0.1.0"

# name at the top level -> module that defines it
_PUBLIC = {"error_budget": "crustflow.fusion.uncertainty", "sample_estimate": "crustflow.fusion.uncertainty",
           "block_estimate": "crustflow.stages.block",
           **{name: "crustflow.products.api" for name in ("ingest", "train", "process", "summary", "open_results")}}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'crustflow' has no attribute {name!r}")
