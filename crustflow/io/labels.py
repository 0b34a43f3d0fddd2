"""``labels.geojson``: expert-drawn polygons of crust, nodules and sediment."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..classes import CLASS_CODES, CLASS_NAMES, UNLABELLED
from ..errors import InputError
from .files import MAX_JSON_BYTES, read_bounded_text


@dataclass
class Labels:
    """Polygons as lists of rings (each an (n, 2) array, first ring the outer one) with a class code."""

    polygons: list[list[np.ndarray]]
    classes: np.ndarray  # (polygon,) int8 codes of CLASS_CODES
    repairs: list[str] = field(default_factory=list)   # what the reader repaired (unclosed rings), said in the manifest

    def to_geojson(self) -> dict:
        return {"type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {"class": CLASS_NAMES[int(c)]},
             "geometry": {"type": "Polygon", "coordinates": [ring.tolist() for ring in rings]}}
            for rings, c in zip(self.polygons, self.classes)]}

    def vertices(self) -> np.ndarray:
        """Every ring's positions, (n, 2)."""
        return np.vstack([ring for rings in self.polygons for ring in rings]) if self.polygons else np.empty((0, 2))

    def in_lonlat_range(self) -> bool:
        """Whether every position could be WGS84 degrees (``|x| <= 180``, ``|y| <= 90``), as RFC 7946 writes GeoJSON."""
        xy = self.vertices()
        return len(xy) > 0 and bool(np.all(np.abs(xy[:, 0]) <= 180.0) and np.all(np.abs(xy[:, 1]) <= 90.0))

    def projected_from_lonlat(self, crs) -> "Labels":
        """The polygons read as WGS84 longitude/latitude, projected to ``crs``."""
        from .meta import project_lonlat

        return Labels([[np.column_stack(project_lonlat(ring[:, 0], ring[:, 1], crs)) for ring in rings]
                       for rings in self.polygons], self.classes, list(self.repairs))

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


def _ring(coords, path: Path, where: str, repairs: list[str] | None = None) -> np.ndarray:
    """A closed ring of finite positions that does not cross itself; an unclosed ring is closed (and said in
    ``repairs``, when given). Also the block polygon's reader (``crustflow.io.polygon``)."""
    repairs = [] if repairs is None else repairs
    try:
        ring = np.asarray(coords, dtype=float)
    except (TypeError, ValueError, RecursionError):
        raise InputError(path, where, "expected a ring of [x, y] positions") from None
    if ring.ndim != 2 or ring.shape[1] < 2 or not np.isfinite(ring).all():
        raise InputError(path, where, "expected a ring of finite [x, y] positions")
    ring = ring[:, :2]
    if len(ring) and not np.array_equal(ring[0], ring[-1]):
        ring = np.vstack([ring, ring[:1]])
        repairs.append(f"{where}: unclosed ring closed")
    if len(ring) < 4:
        raise InputError(path, where, "expected a closed ring of at least 4 positions (3 corners)")
    crossing = first_self_crossing(ring)
    if crossing is not None:
        raise InputError(path, where, f"expected a ring that does not cross itself; edges {crossing[0]} and "
                         f"{crossing[1]} cross (rejected, not repaired: which side is inside is unknown)")
    return ring


def first_self_crossing(ring: np.ndarray, block: int = 512) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges of a closed ring that intersect, or None.

    Orientation tests on every pair of edges, in blocks so that memory stays O(block x edges).
    """
    a, b = ring[:-1], ring[1:]
    n = len(a)
    if n < 4:
        return None

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    j = np.arange(n)
    for start in range(0, n, block):
        i = np.arange(start, min(start + block, n))[:, None]
        pa, pb, qa, qb = a[i], b[i], a[None, :], b[None, :]
        d1, d2 = orient(pa, pb, qa), orient(pa, pb, qb)
        d3, d4 = orient(qa, qb, pa), orient(qa, qb, pb)
        cross = (d1 * d2 < 0) & (d3 * d4 < 0)
        adjacent = (np.abs(i - j) <= 1) | (np.abs(i - j) == n - 1)
        hit = np.argwhere(cross & ~adjacent & (j > i))
        if len(hit):
            return int(hit[0, 0] + start), int(hit[0, 1])
    return None


def read_labels(path: str | Path) -> Labels:
    path = Path(path)
    try:
        doc = json.loads(read_bounded_text(path, MAX_JSON_BYTES))
    except json.JSONDecodeError as exc:
        raise InputError(path, "file", f"expected GeoJSON ({exc})") from None
    except RecursionError:
        raise InputError(path, "file", "expected GeoJSON nested to a reasonable depth") from None
    return parse_labels(doc, path)


def parse_labels(doc, path: str | Path = "labels.geojson") -> Labels:
    """Validate a GeoJSON document (already parsed); ``path`` names it in errors."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise InputError(path, "type", "expected a GeoJSON FeatureCollection with a 'features' list")
    polygons, classes, repairs = [], [], []
    for k, feature in enumerate(doc["features"]):
        where = f"feature {k}"
        if not isinstance(feature, dict):
            raise InputError(path, where, "expected a Feature object")
        properties = feature.get("properties")
        if not isinstance(properties, dict):
            raise InputError(path, f"{where}, properties", f"expected an object with 'class', got {_short(properties)}")
        name = properties.get("class")
        if not isinstance(name, str) or name not in CLASS_CODES:
            raise InputError(path, f"{where}, properties.class", f"expected one of {sorted(CLASS_CODES)}, got {_short(name)}")
        geometry = feature.get("geometry")
        if not isinstance(geometry, dict):
            raise InputError(path, f"{where}, geometry", f"expected a GeoJSON geometry object, got {_short(geometry)}")
        kind, coords = geometry.get("type"), geometry.get("coordinates")
        if kind == "Polygon":
            parts = [coords]
        elif kind == "MultiPolygon":
            parts = coords
        else:
            raise InputError(path, f"{where}, geometry.type", f"expected Polygon or MultiPolygon, got {_short(kind)}")
        if not isinstance(parts, list) or not parts:
            raise InputError(path, f"{where}, geometry.coordinates", "expected a list of polygons")
        for p, rings in enumerate(parts):
            if not isinstance(rings, list) or not rings:
                raise InputError(path, f"{where}, polygon {p}", "expected a list of rings")
            polygons.append([_ring(r, path, f"{where}, polygon {p}, ring {i}", repairs) for i, r in enumerate(rings)])
            classes.append(CLASS_CODES[name])
    return Labels(polygons, np.asarray(classes, dtype=np.int8), repairs)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
