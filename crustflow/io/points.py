"""Point-cloud tiles: binary PLY (double, or float where that loses no more than 1 mm) and LAS/LAZ, point
formats 0-10 (docs/formats.md, "Point-cloud tiles")."""
from __future__ import annotations

import struct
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
MAX_LAZ_RATIO = 50         # LAZ compresses points about 5-10 times
LAS_HEADER_BYTES, LAS_VLR_HEADER_BYTES, LAS_EVLR_HEADER_BYTES = 375, 54, 60     # LAS 1.4 R15, tables 3, 5, 6
MAX_COORDINATE_M = 4.1e7    # no projected CRS in metres reaches farther than the Earth's circumference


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
            raise InputError(path, f"point {i}, field {name!r}", f"expected a finite number, got {float(values[i])}")
    return tile


def read_ply(path: str | Path) -> PointTile:
    """Binary little-endian PLY with ``vertex`` x, y, z (double, or float within 1 mm), red, green, blue (uchar),
    optional time (double)."""
    from plyfile import PlyData, PlyParseError

    path = Path(path)
    try:
        with open(path, "rb") as stream:
            ply = PlyData.read(stream)
            body_end = stream.tell()                  # binary elements leave the stream at their end
            trailing = stream.seek(0, 2) - body_end
    except (PlyParseError, ValueError, EOFError, IndexError, OSError, TypeError, KeyError, MemoryError) as exc:
        raise InputError(path, "file", f"expected a complete binary PLY ({type(exc).__name__}: {exc})") from None
    if trailing > 0 and "vertex" in ply and not ply.text:
        # the header's count is short of the body: points would be dropped without a word
        record = ply["vertex"].data.dtype.itemsize
        raise InputError(path, "element 'vertex' count",
                         f"expected a body of {ply['vertex'].count} vertices as the header says, got {trailing:,} more "
                         f"bytes (about {trailing // max(record, 1):,} more vertices)")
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
    _check_las_layout(path)
    try:
        with laspy.open(path) as reader:
            _check_las_header(path, reader.header)       # before the points are allocated from its count
            las = reader.read()
    except InputError:
        raise
    except (LaspyException, ValueError, EOFError, OSError, MemoryError, TypeError, struct.error, KeyError,
            IndexError, OverflowError) as exc:        # laspy on damaged bytes (struct.error: a fuzz find, #15)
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


def _check_las_layout(path: Path) -> None:
    """The header's record counts must fit the file before laspy reads them: a damaged VLR count makes laspy
    read records past the end for ever (a fuzz find, #15). Offsets of the LAS 1.0-1.4 public header block."""
    size = path.stat().st_size
    with open(path, "rb") as stream:
        head = stream.read(LAS_HEADER_BYTES)
    if len(head) < 227 or head[:4] != b"LASF":
        return                                      # laspy names what is wrong with it
    header_size, point_offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    if not header_size <= point_offset <= size or header_size + n_vlrs * LAS_VLR_HEADER_BYTES > point_offset:
        raise InputError(path, "header", f"expected {n_vlrs:,} variable length records and the points to start "
                         f"within the file's {size:,} bytes, got a header of {header_size} bytes and the points "
                         f"at byte {point_offset:,}")
    if head[25] >= 4 and header_size >= 375 and len(head) >= 247:
        evlr_start, n_evlrs = struct.unpack_from("<QI", head, 235)
        if n_evlrs and evlr_start + n_evlrs * LAS_EVLR_HEADER_BYTES > size:
            raise InputError(path, "header", f"expected {n_evlrs:,} extended variable length records within "
                             f"the file's {size:,} bytes, from byte {evlr_start:,}")


def _check_las_header(path: Path, header) -> None:
    """Scales must be positive and offsets inside any projected CRS, or every coordinate is wrong; the point
    count must fit the file (a LAZ may be compressed, but not beyond ``MAX_LAZ_RATIO``)."""
    size = path.stat().st_size
    need = int(header.point_count) * header.point_format.size
    if need > size * (MAX_LAZ_RATIO if header.are_points_compressed else 1):
        raise InputError(path, "header point count", f"expected points that fit the file's {size:,} bytes, "
                         f"got a count of {int(header.point_count):,}")
    for axis, scale, offset in zip("xyz", header.scales, header.offsets):
        if not (np.isfinite(scale) and scale > 0):
            raise InputError(path, f"header {axis} scale", f"expected a positive scale, got {float(scale)}")
        if not (np.isfinite(offset) and abs(offset) <= MAX_COORDINATE_M):
            raise InputError(path, f"header {axis} offset", f"expected an offset within ±{MAX_COORDINATE_M:g} m "
                             f"(the bounds of a projected CRS), got {float(offset)}")


def read_tile(path: str | Path) -> PointTile:
    suffix = Path(path).suffix.lower()
    if suffix == ".ply":
        return read_ply(path)
    if suffix in (".las", ".laz"):
        return read_las(path)
    raise InputError(path, "file name", f"expected .ply, .las or .laz, got {suffix!r}")
