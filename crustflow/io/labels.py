"""``labels.geojson``: expert-drawn polygons of crust, nodules and sediment."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..classes import CLASS_CODES, CLASS_NAMES, UNLABELLED
from ..errors import InputError


@dataclass
class Labels:
    """Polygons as lists of rings (each an (n, 2) array, first ring the outer one) with a class code."""

    polygons: list[list[np.ndarray]]
    classes: np.ndarray  # (polygon,) int8 codes of CLASS_CODES

    def to_geojson(self) -> dict:
        return {"type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {"class": CLASS_NAMES[int(c)]},
             "geometry": {"type": "Polygon", "coordinates": [ring.tolist() for ring in rings]}}
            for rings, c in zip(self.polygons, self.classes)]}

    def label_points(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Class code of the polygon holding each point, UNLABELLED where none (later polygons win)."""
        from matplotlib.path import Path as MplPath

        out = np.full(len(x), UNLABELLED, dtype=np.int8)
        xy = np.column_stack([x, y])
        for rings, code in zip(self.polygons, self.classes):
            inside = MplPath(rings[0]).contains_points(xy)
            for hole in rings[1:]:
                inside &= ~MplPath(hole).contains_points(xy)
            out[inside] = code
        return out


def _ring(coords, path: Path, where: str) -> np.ndarray:
    try:
        ring = np.asarray(coords, dtype=float)
    except (TypeError, ValueError):
        raise InputError(path, where, "expected a ring of [x, y] positions") from None
    if ring.ndim != 2 or ring.shape[1] < 2 or len(ring) < 4 or not np.isfinite(ring).all():
        raise InputError(path, where, "expected a closed ring of at least 4 finite [x, y] positions")
    return ring[:, :2]


def read_labels(path: str | Path) -> Labels:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, "file", f"expected GeoJSON ({exc})") from None
    return parse_labels(doc, path)


def parse_labels(doc, path: str | Path = "labels.geojson") -> Labels:
    """Validate a GeoJSON document (already parsed); ``path`` names it in errors."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise InputError(path, "type", "expected a GeoJSON FeatureCollection with a 'features' list")
    polygons, classes = [], []
    for k, feature in enumerate(doc["features"]):
        where = f"feature {k}"
        if not isinstance(feature, dict):
            raise InputError(path, where, "expected a Feature object")
        name = (feature.get("properties") or {}).get("class")
        if name not in CLASS_CODES:
            raise InputError(path, f"{where}, properties.class", f"expected one of {sorted(CLASS_CODES)}, got {name!r}")
        geometry = feature.get("geometry") or {}
        kind, coords = geometry.get("type"), geometry.get("coordinates")
        if kind == "Polygon":
            parts = [coords]
        elif kind == "MultiPolygon":
            parts = coords
        else:
            raise InputError(path, f"{where}, geometry.type", f"expected Polygon or MultiPolygon, got {kind!r}")
        if not isinstance(parts, list) or not parts:
            raise InputError(path, f"{where}, geometry.coordinates", "expected a list of polygons")
        for p, rings in enumerate(parts):
            if not isinstance(rings, list) or not rings:
                raise InputError(path, f"{where}, polygon {p}", "expected a list of rings")
            polygons.append([_ring(r, path, f"{where}, polygon {p}, ring {i}") for i, r in enumerate(rings)])
            classes.append(CLASS_CODES[name])
    return Labels(polygons, np.asarray(classes, dtype=np.int8))
