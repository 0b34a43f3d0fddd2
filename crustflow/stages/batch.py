"""What the sections of one batch share (issue #18): the sections that start in the same acoustic frame are one
batch of work (``crustflow.pipeline.batches``: one task of a cluster, one thread's run of consecutive sections),
so a batch's stage computes what its sections have in common once - the visual stage's cell features over their
points, the fusion stage's fused grid - and gives each section its part, when that part is the same, to the
bit, as the section computed on its own (each stage checks this, and computes the section on its own when it
does not hold). At the default 10 m a section is a batch of its own and nothing is shared; at 1 m ten are."""
from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np

from ..config import Config
from ..store import CruiseStore
from .inputs import section_neighbours

_LAST = threading.local()


def frame_sections(store: CruiseStore, dive: str, section: int, config: Config) -> list[int]:
    """The sections of the dive that start in the same acoustic frame as ``section`` (its batch)."""
    starts = np.floor(store.section_bounds(dive).s_start_m / config.acoustic_frame_m)
    return np.flatnonzero(starts == starts[section]).tolist()


def batch_halo(store: CruiseStore, dive: str, section: int, config: Config) -> list[int]:
    """The sections within the halo of any section of ``section``'s batch: what the batch's shared fused grid
    and thickness variogram are made from (empty for a batch of one section, as at the default 10 m). Found for
    every section of the dive at once, once per process (each 1 m fusion section asks twice, for its inputs and
    its grid)."""
    def every() -> tuple[tuple[int, ...], ...]:
        out = []
        for k in range(len(store.section_bounds(dive).s_start_m)):
            batch = frame_sections(store, dive, k, config)
            out.append(() if len(batch) < 2 else
                       tuple(sorted(set().union(*(section_neighbours(store, dive, j, config) for j in batch)))))
        return tuple(out)

    key = ("batch-halo", store.nav_part(dive), config.acoustic_frame_m, config.section_halo_m)
    return list(store.memo(key, every)[section])


def shared(key: tuple, compute: Callable[[], Any]) -> Any:
    """``compute()``, kept for the next call with the same ``key`` by this thread only, and only the last one:
    a batch's sections run one after another in one thread, and a batch's arrays are not kept once it is done
    (``CruiseStore.memo`` would keep hundreds of them)."""
    last = getattr(_LAST, "entries", {})
    if key not in last:
        last = _LAST.entries = {key: compute()}
    return last[key]
