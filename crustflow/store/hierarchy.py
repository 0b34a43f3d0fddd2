"""The store as a zarr hierarchy that other programs can walk: group metadata on every intermediate group
(``dives/``, ``dives/<dive>/``, ``dives/<dive>/<kind>/``, ``cruise/``, ``models/``, ``results/``) and
consolidated metadata under each top-level group, rewritten after each ingest and each process run.

The root group is not consolidated on purpose: every worker opens the root to check the layout, and a
root ``zarr.json`` holding the metadata of every array of the cruise would grow with the cruise.
``zarr.open_group(store)`` walks the root's four children and reads each one's consolidated metadata;
``xarray.open_datatree(store, engine="zarr")`` does the same.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Iterable

from ..errors import StoreError
from . import layout
from .atomic import atomic_write_text
from .packed import group_json

TOP_GROUPS = {
    "cruise": "cruise-wide ship files as immutable parts (samples.csv)",
    "dives": "one group per dive; under it one group per kind of ship file (meta, nav, points, pings, labels), "
             "each holding one immutable part per file",
    layout.MODELS: "trained seafloor classifiers: plain arrays and JSON attributes, no pickle",
    layout.RESULTS: "processing results: per dive and stage, one group per section; the dives' maps",
}


def require_group(root: Path, group: str, description: str | None = None) -> None:
    """Group metadata for ``group`` and every group above it (below the root) where it is missing: the
    ``zarr.json`` that ``zarr.open_group(mode="a")`` writes, written here (zarr's call through its event loop
    took ~2 ms per new section group, #18), and like zarr's without an fsync: a write under the group writes it
    again if a power cut lost it."""
    parts = group.strip("/").split("/")
    for depth in range(1, len(parts) + 1):
        path = root / "/".join(parts[:depth]) / "zarr.json"
        if not path.exists():
            attributes = {"description": description} if description and depth == len(parts) else {}
            atomic_write_text(path, group_json(attributes), durable=False)      # as zarr writes it: no fsync


def describe(root: Path, groups: Iterable[str] = ()) -> None:
    """Group metadata on the four top-level groups and on the parents of ``groups`` (parts)."""
    for name, description in TOP_GROUPS.items():          # all four, even while empty: the layout is fixed
        require_group(root, name, description)
    for group in groups:
        parent = group.rsplit("/", 1)[0]
        require_group(root, parent)


def consolidate(root: Path, groups: Iterable[str] = ()) -> list[str]:
    """Describe the hierarchy (see :func:`describe`), then write consolidated metadata under each top-level
    group; returns the groups consolidated.

    The metadata is what ``zarr.consolidate_metadata`` writes (tested against it), gathered here by reading each
    node's ``zarr.json``: zarr's walk through its event loop took 1.18 s CPU for the 2,900 nodes of the 1 m demo
    store, against 0.33 s here (#18)."""
    root = Path(root)
    describe(root, groups)
    done = []
    for name in TOP_GROUPS:
        path = root / name / "zarr.json"
        if path.exists():
            meta = json.loads(path.read_text())
            meta["consolidated_metadata"] = {"kind": "inline", "must_understand": False, "metadata": members(root / name)}
            atomic_write_text(path, json.dumps(meta))
            done.append(name)
    return done


def members(group: Path) -> dict[str, dict]:
    """The metadata of every node below a group, by its path relative to the group, as zarr reads it: each
    sub-group's with an empty inline ``consolidated_metadata``, and an array's ``bytes`` codec without an
    endianness for one-byte data types. Folders without ``zarr.json`` (records, scratch) are not nodes."""
    out: dict[str, dict] = {}

    def walk(folder: Path, prefix: str) -> None:
        with os.scandir(folder) as entries:
            names = sorted(e.name for e in entries if e.is_dir())
        for name in names:
            path = folder / name / "zarr.json"
            try:
                meta = json.loads(path.read_text())
            except FileNotFoundError:
                continue
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise StoreError(f"{path}: not readable zarr metadata ({exc}); expected the JSON of a zarr v3 "
                                 f"node (a damaged or foreign file inside the store)") from exc
            out[prefix + name] = meta
            if meta.get("node_type") == "group":
                meta["consolidated_metadata"] = {"kind": "inline", "must_understand": False, "metadata": {}}
                walk(folder / name, f"{prefix}{name}/")
            else:
                _one_byte_codecs(meta)

    walk(group, "")
    return out


def _one_byte_codecs(meta: dict) -> None:
    """zarr drops the ``bytes`` codec's endianness for one-byte data types when it reads an array's metadata."""
    if meta.get("data_type") in ("bool", "int8", "uint8"):
        meta["codecs"] = [{"name": "bytes"} if c.get("name") == "bytes" else c for c in meta.get("codecs", [])]


def state_key(root: Path) -> str:
    """A hash of what the consolidated metadata is made from: the manifest, every stage record, every product
    record and every model's metadata (each is written last and atomically, after the groups it stands for)."""
    root = Path(root)
    files = [root / layout.MANIFEST, *sorted(layout.records(root).glob("*/*/*.json")),
             *sorted((root / layout.RESULTS).glob("*.record.json")), *sorted((root / layout.RESULTS).glob("*/*.record.json")),
             *sorted(layout.models(root).glob("*/zarr.json"))]
    digest = hashlib.sha256()
    for path in files:
        if path.name == layout.product_record(root, "hierarchy").name:
            continue
        try:
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
        except FileNotFoundError:        # removed since listed: not part of the state
            continue
    return digest.hexdigest()[:20]


def consolidate_if_changed(root: Path, groups: Iterable[str] = ()) -> list[str]:
    """:func:`consolidate`, unless nothing it is made from changed since it last ran (``state_key``, kept in the
    product record ``hierarchy``): a rerun on a finished cruise rewrites no metadata (#18). A run killed
    before it consolidated left the old key, so the next run consolidates."""
    root = Path(root)
    marker = layout.product_record(root, "hierarchy")
    key = state_key(root)
    try:
        if json.loads(marker.read_text()).get("key") == key:
            return []
    except (OSError, ValueError, AttributeError):
        pass
    done = consolidate(root, groups)
    atomic_write_text(marker, json.dumps({"status": "done", "key": key}))
    return done
