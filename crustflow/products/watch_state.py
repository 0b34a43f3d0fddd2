"""What the watcher leaves in a store for ``crustflow status`` and for its own restarts: the heartbeat
(pid, host, last tick) and the state of each complete dive (processed, waiting for a model, failed with
its next retry). Both are small JSON files written atomically (paths in ``crustflow.store.layout``)."""
from __future__ import annotations

import hashlib
import json
import os
import socket
import time
from pathlib import Path
from typing import Any

from ..store import CruiseStore, atomic_write_text, layout

PROCESSED = "processed"
WAITING_FOR_MODEL = "waiting for a model"
FAILED = "failed"
INTERRUPTED = "interrupted"
PROCESSING = "processing"

# a heartbeat from another host is trusted this many intervals (plus the slack) after it was written
STALE_INTERVALS = 3
STALE_SLACK_S = 120.0


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None      # never written yet; atomic writes never leave half a file


def read_watch_state(store: CruiseStore) -> dict[str, Any]:
    """``{"dives": {dive: state}, "training": state or None}`` (empty before the first watcher)."""
    return {"dives": {}, "training": None, **(_read_json(layout.watch_dives(store.path)) or {})}


def write_watch_state(store: CruiseStore, state: dict[str, Any]) -> None:
    atomic_write_text(layout.watch_dives(store.path), json.dumps(state, indent=1, sort_keys=True))


def inputs_key(store: CruiseStore, dive: str) -> str:
    """A key of what the dive is made of: its files' parts (content and dependencies) and the config."""
    manifest = store.manifest()
    files = manifest["dives"][dive]["files"]
    doc = {"files": {name: entry.get("part") for name, entry in sorted(files.items())},
           "config": (manifest.get("cruise") or {}).get("config_hash")}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def model_key(model_path: str | None) -> str | None:
    """A key of a model on disk: its folder and when it was written (a retrained model is a new key)."""
    if model_path is None:
        return None
    try:
        return f"{Path(model_path).resolve()}@{(Path(model_path) / 'zarr.json').stat().st_mtime_ns}"
    except FileNotFoundError:
        return None


def backoff_s(attempts: int, every_s: float, max_s: float) -> float:
    """Delay before retrying a dive that failed ``attempts`` times in a row with the same inputs and model:
    two intervals, then four, eight, ... up to ``max_s``."""
    return float(min(every_s * 2 ** max(attempts, 1), max(max_s, every_s)))


def write_heartbeat(store: CruiseStore, *, pid: int, started: float, every_s: float, incoming: str, state: str,
                    tick: int, last_tick: dict[str, Any] | None = None, now: float | None = None) -> None:
    beat = {"pid": pid, "host": socket.gethostname(), "started": started, "time": time.time() if now is None else now,
            "every_s": every_s, "incoming": incoming, "state": state, "tick": tick, "last_tick": last_tick}
    atomic_write_text(layout.watch_heartbeat(store.path), json.dumps(beat, indent=1))


def read_heartbeat(store: CruiseStore) -> dict[str, Any] | None:
    return _read_json(layout.watch_heartbeat(store.path))


def _pid_running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:      # someone else's process of that pid: running
        return True
    return True


def watcher_status(store: CruiseStore, now: float | None = None) -> dict[str, Any] | None:
    """The heartbeat with ``alive`` and ``age_s`` added, or None when no watcher ever ran on the store.

    Alive means: not stopped, and on this host its pid runs; on another host, a beat younger than
    ``STALE_INTERVALS`` intervals plus ``STALE_SLACK_S`` (a processing run beats at least every 30 s).
    """
    beat = read_heartbeat(store)
    if beat is None:
        return None
    age_s = (time.time() if now is None else now) - beat["time"]
    if beat["state"] == "stopped":
        alive = False
    elif beat["host"] == socket.gethostname():
        alive = _pid_running(beat["pid"])
    else:
        alive = age_s < STALE_INTERVALS * beat["every_s"] + STALE_SLACK_S
    return {**beat, "alive": alive, "age_s": age_s}
