"""A block polygon in GeoJSON (one Polygon, in the cruise CRS): the area ``crustflow block`` estimates."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from .labels import _ring


def parse_polygon(doc, path: str | Path = "block.geojson") -> list[np.ndarray]:
    """The rings (outer first, then holes; each (n, 2)) of a Polygon geometry, Feature, or FeatureCollection
    holding exactly one Polygon feature."""
    if isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list) or len(features) != 1:
            raise InputError(path, "features", f"expected exactly one feature (the block), got "
                                               f"{len(features) if isinstance(features, list) else features!r}")
        doc = features[0]
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        doc = doc.get("geometry")
    if not isinstance(doc, dict) or doc.get("type") != "Polygon":
        kind = doc.get("type") if isinstance(doc, dict) else type(doc).__name__
        raise InputError(path, "geometry.type", f"expected a Polygon, got {kind!r}")
    rings = doc.get("coordinates")
    if not isinstance(rings, list) or not rings:
        raise InputError(path, "geometry.coordinates", "expected a list of rings")
    return [_ring(r, path, f"ring {i}") for i, r in enumerate(rings)]


def read_polygon(path: str | Path) -> list[np.ndarray]:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, "file", f"expected a GeoJSON polygon ({exc})") from None
    return parse_polygon(doc, path)


def polygon_geojson(rings: list[np.ndarray], name: str = "block") -> dict:
    """A FeatureCollection of one Polygon (what :func:`read_polygon` reads)."""
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": name},
         "geometry": {"type": "Polygon", "coordinates": [np.asarray(r).tolist() for r in rings]}}]}
