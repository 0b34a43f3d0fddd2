"""The packed layout of a section's result: a group's variables stacked by (dimensions, dtype) into a few arrays.

A section's result is a small Dataset of some twenty 1-D variables. Written one zarr array per variable, each
section and stage paid for ~20 arrays' metadata, codecs and files, through xarray's encoder (41-87 ms CPU per
group, issue #18). Packed, the same group holds one array per (dimensions, dtype), with a leading axis of its
fields::

    results/<dive>/visual/s00012/
      zarr.json        attributes: the Dataset's own attributes + "crustflow_packed" (below)
      f8_cell/         float64 (f8_cell_field, cell): slope_deg, z_std_m, ..., x, y, along_track_m
      i8_cell/         int64   (i8_cell_field, cell): n_points, ix, iy
      i1_cell/, b1_cell/  ...

Each array's attribute ``fields`` names its rows; the group's attribute ``crustflow_packed`` lists every variable
in the Dataset's order: ``[name, array, row, is_coordinate, attrs]``. :func:`unpack` gives back the Dataset that
was packed: the same names, dimensions, dtypes, attributes and coordinates. Floats keep their NaN; datetimes are
stored as CF numbers (``xarray``'s own encoder) and decoded again on request, as ``xarray.open_zarr`` does.

The field axis of each array has its own name (``<array>_field``), so that plain ``xarray.open_zarr`` of the
group opens it too (showing the packed arrays).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable

import lazy_loader
import numpy as np

xr = lazy_loader.load("xarray")

FORMAT = "crustflow-packed/1"
ATTR = "crustflow_packed"


def array_name(dims: tuple[str, ...], dtype: np.dtype) -> str:
    """``<kind><itemsize>_<dims>``, e.g. ``f8_cell``, ``b1_row_frame_ping``, ``f8_scalar``."""
    return f"{dtype.kind}{dtype.itemsize}_{'_'.join(dims) or 'scalar'}"


def jsonable(value: Any) -> Any:
    """An attribute value as JSON holds it (numpy scalars and arrays as Python numbers and lists), as xarray's
    zarr backend writes attributes."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


def _encoded(name: str, var):
    """A variable as it is stored: datetimes and timedeltas as CF numbers with their units (xarray's encoder)."""
    if var.dtype.kind in "mM":
        var = xr.conventions.encode_cf_variable(var, name=name)
        var.attrs.pop("_FillValue", None)          # NaN: as xarray, a float's missing values stay NaN (NaT decoded)
    return var


def pack(ds) -> tuple[dict[str, tuple[np.ndarray, list[str], list[str]]], dict[str, Any]]:
    """``ds`` as packed arrays: {array name: (values (fields, *shape), dimension names, field names)}, and the
    group's attributes (the Dataset's, JSON-ready, with the ``crustflow_packed`` table)."""
    rows: dict[tuple, list[tuple[str, np.ndarray]]] = {}
    table = []
    names: dict[tuple, str] = {}
    for name, var in ds.variables.items():
        var = _encoded(str(name), var)
        values = np.asarray(var.values)
        key = (var.dims, values.dtype.str)
        if key not in names:
            base = array_name(var.dims, values.dtype)
            names[key] = base if base not in names.values() else f"{base}_{len(names)}"
        members = rows.setdefault(key, [])
        table.append([str(name), names[key], len(members), name in ds.coords, jsonable(dict(var.attrs))])
        members.append((str(name), values))
    arrays = {}
    for key, members in rows.items():
        dims = [str(d) for d in key[0]]
        stacked = np.stack([values for _, values in members]) if members else np.empty(0)
        arrays[names[key]] = (stacked, [f"{names[key]}_field", *dims], [n for n, _ in members])
    attrs = jsonable(dict(ds.attrs))
    attrs[ATTR] = {"format": FORMAT, "variables": table}
    return arrays, attrs


def is_packed(attrs: dict[str, Any]) -> bool:
    return ATTR in attrs


def needed_arrays(attrs: dict[str, Any], names: Iterable[str] | None) -> set[str]:
    """The packed arrays that hold ``names`` (all when None) and the coordinates along their dimensions."""
    table = attrs[ATTR]["variables"]
    if names is None:
        return {row[1] for row in table}
    wanted = set(names)
    missing = wanted - {row[0] for row in table}
    if missing:
        raise KeyError(f"no variable(s) {sorted(missing)} in this result; it has {[row[0] for row in table]}")
    return {row[1] for row in table if row[0] in wanted or row[3]}


def unpack(attrs: dict[str, Any], arrays: dict[str, np.ndarray], dims: dict[str, list[str]],
           names: Iterable[str] | None = None, *, decode_times: bool = False):
    """The Dataset a packed group holds (only ``names`` and the coordinates along their dimensions, when given),
    from the group's attributes, its arrays and each array's dimension names. With ``decode_times``, CF time
    variables become datetimes, as ``xarray.open_zarr`` gives them by default."""
    table = attrs[ATTR]["variables"]
    wanted = None if names is None else set(names)
    used_dims = None
    if wanted is not None:
        used_dims = {d for row in table if row[0] in wanted for d in dims[row[1]][1:]}
    data_vars, coords = {}, {}
    for name, array, row, is_coord, var_attrs in table:
        if array not in arrays:
            continue                                            # not read: holds none of ``names``
        var_dims = dims[array][1:]
        if wanted is not None and name not in wanted and not (is_coord and set(var_dims) <= used_dims):
            continue
        var = xr.Variable(var_dims, arrays[array][row], dict(var_attrs))
        if decode_times and "since" in str(var_attrs.get("units", "")):
            var = xr.conventions.decode_cf_variable(name, var, mask_and_scale=False, decode_times=True)
        (coords if is_coord else data_vars)[name] = var
    own = {k: v for k, v in attrs.items() if k != ATTR}
    return xr.Dataset(data_vars, coords=coords, attrs=own)


def concatenate(parts: list[tuple[dict[str, Any], dict[str, np.ndarray], dict[str, list[str]]]], dim: str,
                combine_attrs: str = "drop_conflicts"):
    """Packed groups of the same table joined along ``dim`` (the arrays that have it; the others must be the
    same in every part), as one packed group; None when they cannot be joined so. The Dataset attributes are
    combined as ``xarray.concat``'s ``combine_attrs`` ("drop_conflicts" or "override": the first part's)."""
    attrs0, arrays0, dims0 = parts[0]
    if any(p[0][ATTR] != attrs0[ATTR] or p[2] != dims0 for p in parts[1:]):
        return None
    table = attrs0[ATTR]["variables"]
    if any(array in dims0 and not is_coord and dim not in dims0[array] for _, array, _, is_coord, _ in table):
        return None                           # xarray.concat would give such a data variable the dimension
    joined = {}
    for name, values in arrays0.items():
        if dim in dims0[name]:
            joined[name] = np.concatenate([p[1][name] for p in parts], axis=dims0[name].index(dim))
        elif all(np.array_equal(p[1][name], values, equal_nan=values.dtype.kind == "f") for p in parts[1:]):
            joined[name] = values
        else:
            return None
    if combine_attrs == "override":
        attrs = dict(attrs0)
    elif combine_attrs == "drop_conflicts":       # the attributes that no two parts give different values
        attrs = {}
        for p in parts:
            for k, v in p[0].items():
                attrs.setdefault(k, v)
        conflicts = {k for p in parts for k, v in p[0].items() if attrs[k] != v}
        attrs = {k: v for k, v in attrs.items() if k not in conflicts}
    else:
        raise ValueError(f"combine_attrs {combine_attrs!r}: 'drop_conflicts' or 'override'")
    attrs[ATTR] = attrs0[ATTR]
    return attrs, joined, dims0


# --- on disk ------------------------------------------------------------------------------------------------
# Each packed array is one chunk, encoded here as zarr v3 specifies it for the codecs "bytes" (little endian)
# then "zstd": zarr's own array machinery costs ~1.7 ms per array and call (its event loop and IO threads), which
# was most of a group's write and read (#18). Tests read every array back through zarr and xarray.
ZSTD_LEVEL = 3
CODECS = [{"name": "bytes", "configuration": {"endian": "little"}},
          {"name": "zstd", "configuration": {"level": ZSTD_LEVEL, "checksum": False}}]
SEPARATOR = "."          # chunk key "c.0.0": one file beside the array's zarr.json, no folder per axis
DTYPES = {np.dtype(t).name for t in ("f8", "f4", "i8", "i4", "i2", "i1", "u8", "u4", "u2", "u1", "bool")}


def _fill(dtype: np.dtype):
    return "NaN" if dtype.kind == "f" else (False if dtype.kind == "b" else 0)


def _zstd():
    import numcodecs

    return numcodecs.Zstd(level=ZSTD_LEVEL)


def array_files(values: np.ndarray, dims: list[str], attributes: dict[str, Any]) -> dict[str, bytes]:
    """The files of one zarr v3 array of one chunk: {``zarr.json``, ``c/0/..``: bytes}."""
    if values.dtype.name not in DTYPES:
        raise TypeError(f"packed results hold numbers and booleans, not {values.dtype}")
    chunks = [max(1, n) for n in values.shape]
    meta = {"shape": list(values.shape), "data_type": values.dtype.name,
            "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": chunks}},
            "chunk_key_encoding": {"name": "default", "configuration": {"separator": SEPARATOR}},
            "fill_value": _fill(values.dtype), "codecs": CODECS, "attributes": attributes,
            "dimension_names": dims, "zarr_format": 3, "node_type": "array", "storage_transformers": []}
    files = {"zarr.json": json.dumps(meta).encode()}       # one line: json's C encoder (indent= is pure Python)
    if values.size:
        raw = np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("<")).tobytes()
        files[SEPARATOR.join(["c"] + ["0"] * values.ndim)] = _zstd().encode(raw)
    return files


def group_json(attributes: dict[str, Any]) -> str:
    """A zarr v3 group's ``zarr.json`` (one line: json's C encoder; ``indent=`` is pure Python)."""
    return json.dumps({"attributes": attributes, "zarr_format": 3, "consolidated_metadata": None,
                       "node_type": "group"})


def encode_files(ds) -> dict[str, bytes]:
    """The files of ``ds`` as a packed zarr v3 group: {path inside the group: bytes}."""
    arrays, attrs = pack(ds)
    files = {"zarr.json": group_json(attrs).encode()}
    for name, (values, dims, fields) in arrays.items():
        files.update({f"{name}/{key}": data for key, data in array_files(values, dims, {"fields": fields}).items()})
    return files


def read_array(path: Path, *, writable: bool = False) -> tuple[np.ndarray, list[str]]:
    """(values, dimension names) of a zarr v3 array, decoded here when it is one chunk of "bytes" + "zstd" (as
    :func:`array_files` writes it, and ingest its inputs), else by zarr; read-only unless ``writable``."""
    meta = json.loads((path / "zarr.json").read_text())
    dims = list(meta.get("dimension_names") or [])
    shape = tuple(meta["shape"])
    chunks = tuple(meta["chunk_grid"]["configuration"]["chunk_shape"])
    simple = (meta["chunk_grid"]["name"] == "regular" and meta["codecs"] == CODECS and meta["data_type"] in DTYPES
              and all(c >= n for c, n in zip(chunks, shape)) and meta["chunk_key_encoding"]["name"] == "default"
              and meta["chunk_key_encoding"]["configuration"].get("separator", "/") in (".", "/"))
    if not simple:
        import zarr

        return zarr.open_array(str(path), mode="r", zarr_format=3)[...], dims
    dtype = np.dtype(meta["data_type"])
    try:
        separator = meta["chunk_key_encoding"]["configuration"].get("separator", "/")
        raw = (path / separator.join(["c"] + ["0"] * len(shape))).read_bytes()
    except FileNotFoundError:           # a chunk never written holds the fill value
        fill = np.nan if meta["fill_value"] == "NaN" else meta["fill_value"]
        return np.full(shape, fill, dtype), dims
    if writable:
        values = np.empty(chunks, dtype.newbyteorder("<"))
        _zstd().decode(raw, out=values)
    else:
        values = np.frombuffer(_zstd().decode(raw), dtype=dtype.newbyteorder("<")).reshape(chunks)
    return values[tuple(slice(0, n) for n in shape)].astype(dtype, copy=False), dims


def read_raw(path: Path, names: Iterable[str] | None = None):
    """(attributes, {array: values}, {array: dimension names}) of the packed group at ``path`` (only the arrays
    holding ``names`` when given); None when the group is not packed (written by crustflow before #18's layout)."""
    attrs = json.loads((path / "zarr.json").read_text()).get("attributes", {})
    if not is_packed(attrs):
        return None
    arrays, dims = {}, {}
    for name in sorted(needed_arrays(attrs, names)):
        arrays[name], dims[name] = read_array(path / name)
    return attrs, arrays, dims
