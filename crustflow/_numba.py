"""Numba flags from one place (style.md: stumpy habit)."""
from __future__ import annotations

import os

from numba import njit as _njit

# cache compiled kernels on disk so that a second process (dask worker, CLI) starts fast
CACHE = os.environ.get("CRUSTFLOW_NUMBA_CACHE", "1") != "0"


def njit(*args, parallel: bool = False, **kwargs):
    """``numba.njit`` with crustflow's defaults: cached, no fastmath (results must match numpy references)."""
    options = {"cache": CACHE, "fastmath": False, "parallel": parallel, "nogil": True, **kwargs}
    if args and callable(args[0]):
        return _njit(**options)(args[0])
    return _njit(*args, **options)
