"""Numba flags from one place (style.md: stumpy habit)."""
from __future__ import annotations

import os

from numba import njit as _njit

# cache compiled kernels on disk so that a second process (dask worker, CLI) starts fast
CACHE = os.environ.get("CRUSTFLOW_NUMBA_CACHE", "1") != "0"

# Between two parallel kernels numba's OpenMP threads spin, waiting for work, unless told to sleep. On a few
# cores shared by workers (or by the threads of a run) the spinning burns the CPU that the others need: the
# acoustic frame's kernels took 2-4x their CPU time (#18). Read by OpenMP when numba first starts its threads
# (the first parallel kernel), so setting it here, on import, is in time; a value set by the user is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def njit(*args, parallel: bool = False, **kwargs):
    """``numba.njit`` with crustflow's defaults: cached, no fastmath (results must match numpy references)."""
    options = {"cache": CACHE, "fastmath": False, "parallel": parallel, "nogil": True, **kwargs}
    if args and callable(args[0]):
        return _njit(**options)(args[0])
    return _njit(*args, **options)
