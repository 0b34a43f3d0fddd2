"""GeoPackage layers written with pyogrio from plain arrays: geometries as WKB, the CRS embedded.

The geometries are few kinds (points, line strings, polygons), so they are encoded here as
ISO WKB (little-endian) rather than pulling in shapely and geopandas for them.
"""
from __future__ import annotations

import struct
from pathlib import Path
from typing import Iterable

import numpy as np

_POINT, _LINESTRING, _POLYGON, _MULTIPOLYGON = 1, 2, 3, 6


def points_wkb(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """One WKB point per (x, y); NaN coordinates give an empty geometry (None)."""
    header = struct.pack("<BI", 1, _POINT)
    out = np.empty(len(x), dtype=object)
    for i, (a, b) in enumerate(zip(np.asarray(x, float), np.asarray(y, float))):
        out[i] = header + struct.pack("<dd", a, b) if np.isfinite(a) and np.isfinite(b) else None
    return out


def _ring(coords: np.ndarray) -> bytes:
    coords = np.ascontiguousarray(coords, dtype="<f8")
    return struct.pack("<I", len(coords)) + coords.tobytes()


def linestring_wkb(coords: np.ndarray) -> bytes:
    """(n, 2) coordinates as a WKB line string."""
    return struct.pack("<BI", 1, _LINESTRING) + _ring(coords)


def polygon_wkb(rings: list[np.ndarray]) -> bytes:
    """A polygon from its rings (the first the outer one), each (n, 2) and closed."""
    return struct.pack("<BII", 1, _POLYGON, len(rings)) + b"".join(_ring(r) for r in rings)


def multipolygon_wkb(polygons: Iterable[list[np.ndarray]]) -> bytes:
    polygons = list(polygons)
    return struct.pack("<BII", 1, _MULTIPOLYGON, len(polygons)) + b"".join(polygon_wkb(p) for p in polygons)


def write_layer(path: str | Path, layer: str, geometry: np.ndarray, geometry_type: str, fields: dict[str, np.ndarray],
                crs: str, *, description: str = "") -> None:
    """Add (or replace) one layer of a GeoPackage; ``fields`` maps column name to a 1-D array."""
    from pyogrio.raw import write

    path = Path(path)
    names = list(fields)
    data = [np.asarray(fields[n]) for n in names]
    write(str(path), np.asarray(geometry, dtype=object), data, names, layer=layer, driver="GPKG",
          geometry_type=geometry_type, crs=crs, append=False, promote_to_multi=False,
          layer_options={"DESCRIPTION": description} if description else None)
