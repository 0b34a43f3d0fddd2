"""The store as a zarr hierarchy that other programs can walk: group metadata on every intermediate group
(``dives/``, ``dives/<dive>/``, ``dives/<dive>/<kind>/``, ``cruise/``, ``models/``, ``results/``) and
consolidated metadata under each top-level group, rewritten after each ingest and each process run.

The root group is not consolidated on purpose: every worker opens the root to check the layout, and a
root ``zarr.json`` holding the metadata of every array of the cruise would grow with the cruise.
``zarr.open_group(store)`` walks the root's four children and reads each one's consolidated metadata;
``xarray.open_datatree(store, engine="zarr")`` does the same.
"""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Iterable

import zarr

from . import layout

TOP_GROUPS = {
    "cruise": "cruise-wide ship files as immutable parts (samples.csv)",
    "dives": "one group per dive; under it one group per kind of ship file (meta, nav, points, pings, labels), "
             "each holding one immutable part per file",
    layout.MODELS: "trained seafloor classifiers: plain arrays and JSON attributes, no pickle",
    layout.RESULTS: "processing results: per dive and stage, one group per section; the dives' maps",
}


def require_group(root: Path, group: str, description: str | None = None) -> None:
    """Group metadata for ``group`` and every group above it (below the root) where it is missing."""
    parts = group.strip("/").split("/")
    for depth in range(1, len(parts) + 1):
        prefix = "/".join(parts[:depth])
        if not (root / prefix / "zarr.json").exists():
            node = zarr.open_group(str(root / prefix), mode="a", zarr_format=3)
            if description and depth == len(parts):
                node.attrs["description"] = description


def describe(root: Path, groups: Iterable[str] = ()) -> None:
    """Group metadata on the four top-level groups and on the parents of ``groups`` (parts)."""
    for name, description in TOP_GROUPS.items():          # all four, even while empty: the layout is fixed
        require_group(root, name, description)
    for group in groups:
        parent = group.rsplit("/", 1)[0]
        require_group(root, parent)


def consolidate(root: Path, groups: Iterable[str] = ()) -> list[str]:
    """Describe the hierarchy (see :func:`describe`), then write consolidated metadata under each top-level
    group; returns the groups consolidated."""
    root = Path(root)
    describe(root, groups)
    done = []
    for name in TOP_GROUPS:
        if (root / name / "zarr.json").exists():
            with warnings.catch_warnings():
                # we write consolidated metadata knowingly (issue 17: readers other than crustflow), and the
                # records beside the result groups are crustflow's own files, not zarr nodes
                warnings.filterwarnings("ignore", message="Consolidated metadata is currently not part",
                                        category=UserWarning)
                warnings.filterwarnings("ignore", message="Object at .* is not recognized as a component",
                                        category=UserWarning)
                zarr.consolidate_metadata(str(root), path=name, zarr_format=3)
            done.append(name)
    return done
