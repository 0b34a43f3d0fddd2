"""What a process keeps of what it has read from stores, for the next sections: the memo of immutable things, and
the point tiles and ping files it decoded last (issue #18). All are per process and bounded; every key names
immutable content (an input part's name hashes its file, a result is named with the key of its record), so
nothing kept can be stale, and ``clear`` is for tests and measurements only."""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Callable

import numpy as np

# What this process has read of immutable things, keyed by the store and a name that fixes the content: opened
# parts, the pings' time axes, the section table of a nav part, a section's loaded results. A dask worker runs many
# sections of the same dive, so each of these is read once per worker instead of once per section and stage.
MEMO_ENTRIES = 512
_MEMO: OrderedDict = OrderedDict()

# The point tiles this process decoded last, whole: a section reads its points with a margin of
# ``section_margin_s`` on each side, so short sections read the same tiles again and again. A full-rate tile of a
# minute is ~32 MiB (x, y, z, time and colour of ~965,000 points): 128 MiB holds four, enough for two section
# threads on neighbouring sections. On a full-rate 10-minute dive on two threads, with 1 m or 10 m sections, no
# tile was decoded more often at 128 MiB than at 256 MiB (64 MiB decoded 2.6x as many arrays at 1 m), and the
# process's peak was ~160 MiB lower (benchmarks/RESULTS.md).
TILES_KEPT_BYTES = 128 << 20
# The ping files likewise: an acoustic frame spans two or three of them (one chunk each), and the next frame
# starts in the file where the last one ended. A few files' worth: ~20 MB each at full rate.
PINGS_KEPT_BYTES = 64 << 20
_DECODED: dict[str, OrderedDict] = {"points": OrderedDict(), "pings": OrderedDict()}
_TILES, _PINGS = _DECODED["points"], _DECODED["pings"]
_LOCK = threading.Lock()


def clear() -> None:
    """Forget what this process has read."""
    _MEMO.clear()
    for cache in _DECODED.values():
        cache.clear()


def memo(key: tuple, compute: Callable[[], Any]) -> Any:
    """``compute()``, once per process for ``key`` (which must name immutable content); the oldest of
    ``MEMO_ENTRIES`` values are forgotten."""
    try:
        _MEMO.move_to_end(key)
        return _MEMO[key]
    except KeyError:
        pass
    value = _MEMO[key] = compute()
    while len(_MEMO) > MEMO_ENTRIES:
        _MEMO.popitem(last=False)
    return value


def decoded(kind: str, key: tuple, names: list[str], read: Callable[[list[str]], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Arrays ``names`` of the ``kind`` ("points" or "pings") part ``key``, decoded (by ``read(missing names)``)
    once per process while it is among the last ones read (``TILES_KEPT_BYTES``, ``PINGS_KEPT_BYTES``; the last
    one is always kept). Two threads that miss the same part at once both decode it (the same arrays; one
    set is kept). The arrays are shared with every later reader: nobody may change them in place."""
    cache = _DECODED[kind]
    with _LOCK:
        arrays = cache.setdefault(key, {})
        cache.move_to_end(key)
    missing = [n for n in names if n not in arrays]
    if missing:
        arrays.update(read(missing))
    limit = TILES_KEPT_BYTES if kind == "points" else PINGS_KEPT_BYTES
    with _LOCK:
        while len(cache) > 1 and decoded_bytes(kind) > limit:
            cache.popitem(last=False)
    return arrays


def decoded_bytes(kind: str) -> int:
    """The bytes of the decoded parts of ``kind`` kept."""
    return sum(a.nbytes for t in list(_DECODED[kind].values()) for a in list(t.values()))
