"""Point-cloud tiles: binary PLY (double, or float where that loses no more than 1 mm) and LAS/LAZ, point
formats 0-10 (docs/formats.md, "Point-cloud tiles")."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

# GPS epoch (1980-01-06) to Unix epoch, less the 18 leap seconds; adjusted
# standard GPS time is GPS seconds minus 1e9 (formats.md).
GPS_ADJUSTED_TO_UNIX_S = 1e9 + 315964800.0 - 18.0
LAS_POINT_FORMATS = range(0, 11)
# 32-bit float coordinates are accepted while their rounding error (half the float spacing at the tile's
# largest absolute coordinate) stays within this
FLOAT32_MAX_ERROR_M = 1e-3
NO_COLOUR_MESSAGE = ("has no colour: the colour features f5-f13 are unavailable for its points, and the classifier "
                     "needs them, so its cells cannot be classified")


@dataclass
class PointTile:
    """One tile of points; ``time`` is ``None`` where the file has none, the colours ``None`` where it has
    no colour (LAS point formats 0, 1, 4, 6, 9)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    red: np.ndarray | None
    green: np.ndarray | None
    blue: np.ndarray | None
    time: np.ndarray | None

    def __len__(self) -> int:
        return len(self.x)

    @property
    def has_colour(self) -> bool:
        return self.red is not None


def _check_values(path: Path, tile: PointTile) -> PointTile:
    if len(tile) == 0:
        raise InputError(path, "points", "expected at least one point, got an empty tile")
    for name in ("x", "y", "z") + (("time",) if tile.time is not None else ()):
        values = getattr(tile, name)
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(path, f"point {i}, field {name!r}", f"expected a finite number, got {values[i]}")
    return tile


def read_ply(path: str | Path) -> PointTile:
    """Binary little-endian PLY with ``vertex`` x, y, z (double, or float within 1 mm), red, green, blue (uchar),
    optional time (double)."""
    from plyfile import PlyData, PlyParseError

    path = Path(path)
    try:
        with open(path, "rb") as stream:
            ply = PlyData.read(stream)
    except (PlyParseError, ValueError, EOFError, IndexError, OSError) as exc:
        raise InputError(path, "file", f"expected a complete binary PLY ({type(exc).__name__}: {exc})") from None
    if ply.text or ply.byte_order != "<":
        raise InputError(path, "format", "expected binary_little_endian PLY")
    if "vertex" not in ply:
        raise InputError(path, "element 'vertex'", "expected this element")
    vertex = ply["vertex"].data
    names = vertex.dtype.names or ()
    wanted = {"x": "f8", "y": "f8", "z": "f8", "red": "u1", "green": "u1", "blue": "u1"}
    for name, kind in wanted.items():
        if name not in names:
            raise InputError(path, f"vertex property {name!r}", f"expected this property; file has {list(names)}")
        if kind == "f8" and vertex.dtype[name] == np.dtype("f4"):
            _check_float32(path, name, vertex[name])
        elif vertex.dtype[name] != np.dtype(kind):
            raise InputError(path, f"vertex property {name!r}",
                             f"expected {'double (or float)' if kind == 'f8' else 'uchar'}, got {vertex.dtype[name]}")
    time = None
    if "time" in names:
        if vertex.dtype["time"] != np.dtype("f8"):
            raise InputError(path, "vertex property 'time'", f"expected double, got {vertex.dtype['time']}")
        time = np.ascontiguousarray(vertex["time"], dtype=float)
    xyz = (np.ascontiguousarray(vertex[n], dtype=np.float64) for n in ("x", "y", "z"))
    tile = PointTile(*xyz, *(np.ascontiguousarray(vertex[n]) for n in ("red", "green", "blue")), time=time)
    return _check_values(path, tile)


def _check_float32(path: Path, name: str, values: np.ndarray) -> None:
    """A 32-bit float coordinate is kept when its rounding error, half the float spacing at the largest
    absolute value in the tile, is at most FLOAT32_MAX_ERROR_M (|value| below 32,768 m)."""
    finite = values[np.isfinite(values)]
    largest = np.float32(np.abs(finite).max(initial=0.0))
    error_m = float(np.spacing(largest)) / 2
    if error_m > FLOAT32_MAX_ERROR_M:
        raise InputError(path, f"vertex property {name!r}",
                         f"expected double, or float only where it keeps {FLOAT32_MAX_ERROR_M * 1e3:g} mm: at "
                         f"|{name}| = {float(largest):.1f} m a float is only good to {error_m * 1e3:.1f} mm (write "
                         "double, or coordinates in a local projected CRS)")


def read_las(path: str | Path) -> PointTile:
    """LAS/LAZ, point formats 0-10: colour where the format has it (16-bit colour scaled to 8 bits), adjusted
    standard GPS time to Unix time where the format has GPS time (week seconds cannot be placed: no time)."""
    import laspy
    from laspy.errors import LaspyException

    path = Path(path)
    try:
        las = laspy.read(path)
    except (LaspyException, ValueError, EOFError, OSError) as exc:
        raise InputError(path, "file", f"expected a complete LAS/LAZ file ({type(exc).__name__}: {exc})") from None
    fmt = las.header.point_format.id
    if fmt not in LAS_POINT_FORMATS:
        raise InputError(path, "header point format", f"expected a point format 0-10, got {fmt}")
    dimensions = set(las.point_format.dimension_names)
    if len(las.points) != las.header.point_count:
        raise InputError(path, "points", f"expected {las.header.point_count} points (header), got {len(las.points)}")
    colour: list[np.ndarray | None] = [None, None, None]
    if "red" in dimensions:
        colour = _las_colour(las)
    adjusted = bool(int(las.header.global_encoding.value) & 1)
    time = None
    if "gps_time" in dimensions and adjusted:
        time = np.asarray(las.gps_time, dtype=float) + GPS_ADJUSTED_TO_UNIX_S
    tile = PointTile(np.asarray(las.x, float), np.asarray(las.y, float), np.asarray(las.z, float), *colour, time=time)
    return _check_values(path, tile)


def _las_colour(las) -> list[np.ndarray]:
    colour = [np.asarray(las[c], dtype=np.uint16) for c in ("red", "green", "blue")]
    if max(int(c.max(initial=0)) for c in colour) > 255:
        # 16-bit colour: 65535 maps to 255 (docs/formats.md)
        return [np.round(c / 257.0).astype(np.uint8) for c in colour]
    return [c.astype(np.uint8) for c in colour]


def read_tile(path: str | Path) -> PointTile:
    suffix = Path(path).suffix.lower()
    if suffix == ".ply":
        return read_ply(path)
    if suffix in (".las", ".laz"):
        return read_las(path)
    raise InputError(path, "file name", f"expected .ply, .las or .laz, got {suffix!r}")
