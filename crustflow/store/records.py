"""Stage records: ``records/<dive>/<stage>/s<k>.json``, written last and atomically by each stage of a
section (see ``crustflow.pipeline``)."""
from __future__ import annotations

import contextlib
import json
import threading
from typing import Any, Iterator

from . import layout
from .atomic import atomic_write_text
from .cruise import CruiseStore


_SNAPSHOT = threading.local()


@contextlib.contextmanager
def records_snapshot() -> Iterator[None]:
    """Inside it, each record this thread reads is read from its file once (:func:`read_record`): for deciding
    from the records (a wave's work, whether sections are stale, the summary), which reads each section's
    record once for itself and again for each neighbour that names its key: ~30 times per section at 1 m
    sections (#18). A record another thread or process writes meanwhile is seen as it was when first read: the
    decision is the one taken a moment earlier, on one consistent view (read file by file, it could mix an old
    and a new state of one record). The process lock's holder decides between waves, when no section runs. A
    record this thread writes is read again. Re-entrant."""
    if getattr(_SNAPSHOT, "records", None) is not None:
        yield
        return
    _SNAPSHOT.records = {}
    try:
        yield
    finally:
        _SNAPSHOT.records = None


def read_record(store: CruiseStore, dive: str, stage: str, section: int) -> dict[str, Any] | None:
    """A section stage's record, or None without a readable one (from this thread's :func:`records_snapshot`
    when one is open)."""
    seen = getattr(_SNAPSHOT, "records", None)
    item = (store.path, dive, stage, section)
    if seen is not None and item in seen:
        return seen[item]
    path = layout.record(store.path, dive, stage, section)
    try:
        with open(path, "rb") as stream:
            record = json.loads(stream.read())
    except FileNotFoundError:
        record = None
    except (OSError, ValueError):          # unreadable, not UTF-8 or not JSON: as if never written
        record = None
    if seen is not None:
        seen[item] = record
    return record


def write_record(store: CruiseStore, dive: str, stage: str, section: int, record: dict[str, Any]) -> None:
    atomic_write_text(layout.record(store.path, dive, stage, section), json.dumps(record, indent=1, sort_keys=True))
    seen = getattr(_SNAPSHOT, "records", None)
    if seen is not None:
        seen.pop((store.path, dive, stage, section), None)


def read_product_record(store: CruiseStore, what: str, dive: str | None = None) -> dict[str, Any] | None:
    """The record a dive's maps or the summary was last written under (``layout.product_record``)."""
    try:
        return json.loads(layout.product_record(store.path, what, dive).read_text())
    except (OSError, json.JSONDecodeError):
        return None


def write_product_record(store: CruiseStore, what: str, dive: str | None, record: dict[str, Any]) -> None:
    atomic_write_text(layout.product_record(store.path, what, dive), json.dumps(record, sort_keys=True))


def is_done(record: dict[str, Any] | None) -> bool:
    return bool(record) and record["status"] == "done"


def section_states(store: CruiseStore, dive: str) -> list[dict[str, Any]]:
    """Per section: the status of each stage (pending, done or failed with its error)."""
    rows = []
    for k in range(store.n_sections(dive)):
        row: dict[str, Any] = {"section": k}
        for stage in layout.STAGES:
            rec = read_record(store, dive, stage, k)
            row[stage] = "pending" if rec is None else rec["status"]
            if rec and rec["status"] == "failed":
                row.setdefault("errors", {})[stage] = rec["error"]
        rows.append(row)
    return rows


def has_pings(store: CruiseStore, dive: str, section: int) -> bool:
    """Whether the acoustic stage of a section is done and wrote pings."""
    rec = read_record(store, dive, "acoustic", section)
    return is_done(rec) and rec["summary"]["pings"] > 0


def processed_dives(store: CruiseStore) -> list[str]:
    """Dives whose every section has its fusion stage done."""
    def done(dive: str) -> bool:
        return all(is_done(read_record(store, dive, "fusion", k)) for k in range(store.n_sections(dive)))

    return [d for d in store.usable_dives() if done(d)]
