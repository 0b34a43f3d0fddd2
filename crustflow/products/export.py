"""``crustflow export``: a dive's results for GIS and spreadsheets, in the dive CRS.

* ``cog``: Cloud-Optimized GeoTIFFs, the class per 0.1 m cell (colour table, category names) and
  the 0.5 m maps of cover, thickness, mass per unit area and the thickness's picking sigma (band units and
  descriptions), with
  affine transforms built from the grid's integer origin and cell size;
* ``gpkg``: one GeoPackage per dive, layers ``pings``, ``windows``, ``track``, ``samples``,
  ``labels`` and ``outline``;
* ``csv``: ``pings.csv``, ``cells.csv``, ``windows.csv`` with ISO-8601 UTC times, units in the
  column names, depth positive down, and a ``.prj`` sidecar with the CRS.
"""
from __future__ import annotations

import csv
import fcntl
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..classes import CLASS_COLOURS, CLASS_NAMES, code_name, flag_attrs
from ..errors import CrustflowError
from ..stages.acoustic import open_section_pings
from ..stages.fusion import dive_results
from ..store import CruiseStore, atomic_output, atomic_write_text, has_pings
from .cog import grid_transform, write_cog
from .gpkg import linestring_wkb, multipolygon_wkb, points_wkb, polygon_wkb, write_layer
FORMATS = ("cog", "gpkg", "csv")
CLASS_NODATA = 255                     # the class raster's "no valid cell"
# the 0.5 m maps written as GeoTIFFs, with their band units
MAP_UNITS = {"cover_pct": "%", "thickness_mm": "mm", "mass_kg_m2": "kg m-2", "thickness_sigma_mm": "mm"}
# per-ping variables as exported: store name -> (column name with its unit, how to convert)
PING_COLUMNS = {"hit_x": "x_m", "hit_y": "y_m", "thickness_mm": "thickness_mm", "ping_thickness_mm": "ping_thickness_mm",
                "quality": "quality_ratio", "seafloor_twt_s": "seafloor_twt_s", "cover_pct": "cover_pct",
                "mass_kg_m2": "mass_kg_m2"}
FLAGS = ("buried_crust", "dropped", "saturated", "empty")
# the GeoPackage's further per-ping fields: measurements, and codes whose meanings its layer description gives
GPKG_PING_VALUES = ("column_mm", "quality_relative", "stack_length_m", "cos_incidence")
GPKG_PING_CODES = ("footprint_source", "no_thickness_reason")
GPKG_PING_FLAGS = ("pose_clipped", "bad_pose")
SIDECAR = "completeness.json"          # an export folder's verdict: what its files stand on
# the staging folder of an export into DIR: DIR/.crustflow-export-<random> when DIR exists, else beside it,
# DIR.parent/.<DIR name>.crustflow-export-<random>
STAGE_TAG = ".crustflow-export-"


def parse_formats(text: str) -> tuple[str, ...]:
    """``"cog,gpkg"`` -> ("cog", "gpkg"); an unknown name is an error naming the choices."""
    names = tuple(dict.fromkeys(n.strip().lower() for n in text.split(",") if n.strip()))
    unknown = [n for n in names if n not in FORMATS]
    if unknown or not names:
        raise CrustflowError(f"--format: expected a comma-separated list of {', '.join(FORMATS)}, got {text!r}")
    return names


def iso_utc(time_s: np.ndarray) -> np.ndarray:
    """Seconds since the epoch as ISO-8601 UTC text to the millisecond (``2017-07-20T00:00:01.250Z``)."""
    moment = np.round(np.asarray(time_s, float) * 1e3).astype("datetime64[ms]")
    return np.char.add(np.datetime_as_string(moment, unit="ms"), "Z")


def _atomic_csv(path: Path, header: list[str], columns: list, formats: list[str]) -> Path:
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for row in zip(*columns):
            writer.writerow(["" if isinstance(v, float) and not np.isfinite(v) else (f % v if f else v)
                             for v, f in zip(row, formats)])
    return path


def _prj(path: Path, crs: str) -> Path:
    """The ESRI-style ``.prj`` sidecar that GIS tools read beside a table."""
    import pyproj

    prj = path.with_suffix(".prj")
    atomic_write_text(prj, pyproj.CRS.from_user_input(crs).to_wkt(pyproj.enums.WktVersion.WKT1_ESRI) + "\n")
    return prj


def _class_name(codes: np.ndarray, invalid: str) -> list[str]:
    return [code_name(c, invalid=invalid) for c in codes]


def _load(store: CruiseStore, dive: str) -> dict[str, Any]:
    crs = store.dive_crs(dive)
    if not crs:
        raise CrustflowError(f"{store.path}: dive {dive!r} has no CRS in dive.toml or cruise.toml")
    cells, windows = dive_results(store, dive)
    pings = [open_section_pings(store, dive, k).load() for k in range(store.n_sections(dive)) if has_pings(store, dive, k)]
    return {"crs": crs, "config": store.config(), "cells": cells, "windows": windows,
            "pings": xr.concat(pings, dim="ping", combine_attrs="drop_conflicts") if pings else None,
            "maps": store.open_maps(dive).load()}


# --- CSV ----------------------------------------------------------------------------------------------
def _ping_table(ds: xr.Dataset, with_flags: bool) -> tuple[list[str], list, list[str]]:
    header, columns, formats = ["time_utc", "x_m", "y_m", "depth_m", "class"], [], []
    columns += [iso_utc(ds.time.values), ds.hit_x.values, ds.hit_y.values, -ds.hit_z.values,
                _class_name(ds.footprint_class.values, "unknown")]
    formats += ["", "%.3f", "%.3f", "%.3f", ""]
    for name in ("ping_thickness_mm", "thickness_mm", "quality", "cover_pct", "mass_kg_m2"):
        if name in ds:
            header.append(PING_COLUMNS[name])
            columns.append(ds[name].values)
            formats.append("%.4f" if name == "quality" else "%.2f" if name != "mass_kg_m2" else "%.3f")
    for flag in FLAGS if with_flags else ():
        if flag in ds:
            header.append(flag)
            columns.append(ds[flag].values.astype(int))
            formats.append("")
    # what a ping's thickness stands on, or why it has none (the GeoPackage's per-ping fields; codes in README)
    for name in (*GPKG_PING_VALUES, *GPKG_PING_CODES, *GPKG_PING_FLAGS) if with_flags else ():
        if name in ds:
            header.append(name)
            columns.append(ds[name].values.astype(np.float64 if name in GPKG_PING_VALUES else int))
            formats.append("%.4f" if name in GPKG_PING_VALUES else "")
    return header, columns, formats


def _thickness_measured(cells: xr.Dataset, windows: xr.Dataset, cell_size_m: float) -> np.ndarray:
    """Per cell: 1 where a pick fusion used lies in it (its thickness is measured), 0 where its thickness is
    extrapolated from picks within d_th, -1 where it has none (not crust, or no pick near)."""
    from ..grid import cell_index

    used = (windows.ping_weight.values > 0) & np.isfinite(windows.ping_thickness_mm.values)
    pi, pj = cell_index(windows.hit_x.values[used], windows.hit_y.values[used], cell_size_m)
    picked = set(zip(pi.tolist(), pj.tolist()))
    mine = np.fromiter(((i, j) in picked for i, j in zip(cells.ix.values.tolist(), cells.iy.values.tolist())), bool,
                       count=cells.sizes["cell"])
    thickness = cells.thickness_mm.values         # NaN where no pick is near; 0 with fusion_weights = "thesis"
    has = (cells.class_code.values == 0) & np.isfinite(thickness) & (thickness > 0)
    return np.where(has, mine.astype(int), -1)


def export_csv(data: dict[str, Any], out: Path) -> list[Path]:
    """pings.csv, cells.csv and windows.csv, each with a ``.prj``. Depth is positive down, as in nav.csv."""
    written = []
    if data["pings"] is not None:
        written.append(_atomic_csv(out / "pings.csv", *_ping_table(data["pings"], with_flags=True)))
    cells = data["cells"]
    header = ["x_m", "y_m", "class", "thickness_mm", "cover_pct", "mass_kg_m2"]
    columns = [cells.x.values, cells.y.values, _class_name(cells.class_code.values, "invalid"),
               cells.thickness_mm.values, cells.cover_pct.values, cells.mass_kg_m2.values]
    formats = ["%.2f", "%.2f", "", "%.2f", "%.2f", "%.3f"]
    if "thickness_sigma_mm" in cells:
        header, formats = [*header, "thickness_sigma_mm"], [*formats, "%.2f"]
        columns.append(cells.thickness_sigma_mm.values)
    if "ping_weight" in data["windows"]:
        header, formats = [*header, "thickness_measured"], [*formats, ""]
        columns.append(_thickness_measured(cells, data["windows"], data["config"].cell_size_m))
    written.append(_atomic_csv(out / "cells.csv", header, columns, formats))
    written.append(_atomic_csv(out / "windows.csv", *_ping_table(data["windows"], with_flags=False)))
    return written + [_prj(p, data["crs"]) for p in list(written)]


# --- COG ----------------------------------------------------------------------------------------------
def class_grid(cells: xr.Dataset) -> tuple[np.ndarray, int, int]:
    """The class per 0.1 m cell, north-up (rows north to south), CLASS_NODATA where no valid cell, with the
    grid indices (i0, j_top) of its west and north edges."""
    ix, iy = cells.ix.values.astype(np.int64), cells.iy.values.astype(np.int64)
    codes = cells.class_code.values
    i0, j0, j1 = int(ix.min()), int(iy.min()), int(iy.max())
    grid = np.full((j1 - j0 + 1, int(ix.max()) - i0 + 1), CLASS_NODATA, np.uint8)
    ok = codes >= 0
    grid[j1 - iy[ok], ix[ok] - i0] = codes[ok]
    return grid, i0, j1 + 1


def _rgba(colour: str) -> tuple[int, int, int, int]:
    colour = colour.lstrip("#")
    return tuple(int(colour[k:k + 2], 16) for k in (0, 2, 4)) + (255,)


def export_cog(data: dict[str, Any], out: Path, compress: str) -> list[Path]:
    config, crs, written = data["config"], data["crs"], []
    if data["cells"].sizes["cell"]:
        grid, i0, j_top = class_grid(data["cells"])
        colours = {code: _rgba(CLASS_COLOURS[code]) for code in range(len(CLASS_NAMES))}
        written += write_cog(out / f"class_{config.cell_size_m:g}m.tif", grid,
                             transform=grid_transform(i0, j_top, config.cell_size_m), crs=crs, nodata=CLASS_NODATA,
                             description="seafloor class per cell: 0 crust, 1 nodules, 2 sediment; 255 no valid cell",
                             units="class code",
                             tags={**{f"CLASS_{k}": v for k, v in enumerate(CLASS_NAMES)}, **data.get("tags", {})},
                             colormap={**colours, CLASS_NODATA: (0, 0, 0, 0)}, categories=list(CLASS_NAMES),
                             compress=compress, resampling="nearest")
    maps, size = data["maps"], config.map_cell_size_m
    if maps.sizes["x"] == 0:
        return written
    i0 = int(round(float(maps.x.values[0]) / size - 0.5))          # map x, y are cell centres, (i + 0.5) * size
    j_top = int(round(float(maps.y.values[-1]) / size - 0.5)) + 1
    for name, units in MAP_UNITS.items():
        if name not in maps:            # maps written before the picking sigma map existed (crustflow < s4)
            continue
        values = maps[name].values.T[::-1].astype(np.float32)      # (x, y) -> rows from north to south
        written += write_cog(out / f"{name}_{size:g}m.tif", values, transform=grid_transform(i0, j_top, size),
                             crs=crs, nodata=float("nan"), units=units, tags=data.get("tags"),
                             description=maps[name].attrs.get("long_name", name) + f" on the {size:g} m grid",
                             compress=compress)
    return written


# --- GeoPackage ---------------------------------------------------------------------------------------
def _ping_fields(ds: xr.Dataset) -> dict[str, np.ndarray]:
    fields = {"time_utc": np.round(ds.time.values * 1e3).astype("datetime64[ms]"), "time_s": ds.time.values,
              "depth_m": -ds.hit_z.values, "class_code": ds.footprint_class.values.astype(np.int16),
              "class": np.asarray(_class_name(ds.footprint_class.values, "unknown"), dtype=object)}
    for name, column in PING_COLUMNS.items():
        if name in ds and name not in ("hit_x", "hit_y"):
            fields[column] = ds[name].values.astype(np.float64)
    for flag in FLAGS:
        if flag in ds:
            fields[flag] = ds[flag].values.astype(bool)
    fields.update({name: ds[name].values.astype(np.float64) for name in GPKG_PING_VALUES if name in ds})
    fields.update({name: ds[name].values.astype(np.int16) for name in GPKG_PING_CODES if name in ds})
    fields.update({name: ds[name].values.astype(bool) for name in GPKG_PING_FLAGS if name in ds})
    return fields


def _code_meanings(ds: xr.Dataset) -> str:
    """What the coded per-ping fields' integers mean (their CF flag attributes), for a layer's description."""
    classes = flag_attrs("unknown")          # a footprint without a class is unknown, not an invalid cell
    said = [f"class_code: {_flag_text(classes['flag_values'], classes['flag_meanings'])}"]
    for name in GPKG_PING_CODES:
        if name in ds and "flag_values" in ds[name].attrs:
            said.append(f"{name}: {_flag_text(ds[name].attrs['flag_values'], ds[name].attrs['flag_meanings'])}")
    return "; ".join(said)


def _flag_text(values, meanings: str) -> str:
    """CF flag attributes as ``0 measured, 1 not crust``; meanings are split on ``"; "`` when they hold spaces."""
    names = meanings.split("; ") if "; " in meanings else meanings.split()
    return ", ".join(f"{v} {m}" for v, m in zip(values, names))


def _outline(data: dict[str, Any]) -> bytes | None:
    """The surveyed area: the union of the valid 0.1 m cells, as polygons (with holes) in the dive CRS."""
    from rasterio.features import shapes

    if not data["cells"].sizes["cell"]:
        return None
    grid, i0, j_top = class_grid(data["cells"])
    mask = grid != CLASS_NODATA
    transform = grid_transform(i0, j_top, data["config"].cell_size_m)
    polygons = [[np.asarray(ring) for ring in geometry["coordinates"]]
                for geometry, _ in shapes(mask.astype(np.uint8), mask=mask, transform=transform)]
    return multipolygon_wkb(polygons)


def export_gpkg(store: CruiseStore, dive: str, data: dict[str, Any], out: Path) -> list[Path]:
    """``<dive>.gpkg``: pings, windows, track (one line per section), samples, labels, outline."""
    path = out / f"{dive}.gpkg"
    with atomic_output(path) as tmp:
        tmp.unlink()                                   # the GeoPackage driver creates the file itself
        _gpkg_layers(store, dive, data, tmp)
    return [path]


def _gpkg_layers(store: CruiseStore, dive: str, data: dict[str, Any], tmp: Path) -> None:
    crs = data["crs"]
    for name, ds in (("pings", data["pings"]), ("windows", data["windows"])):
        if ds is not None and ds.sizes["ping"]:
            write_layer(tmp, name, points_wkb(ds.hit_x.values, ds.hit_y.values), "Point", _ping_fields(ds), crs,
                        description=f"{name} of dive {dive}: seafloor hit point of each ping; {_code_meanings(ds)}")
    track, sections = store.nav_track(dive), store.sections(dive).load()
    lines, times, along = [], track.time.values, track.along_track_m.values
    for k in range(sections.sizes["section"]):
        inside = (times >= float(sections.t_start[k])) & (times <= float(sections.t_end[k]))
        lines.append(linestring_wkb(np.column_stack([track.x.values[inside], track.y.values[inside]])))
    write_layer(tmp, "track", np.asarray(lines, dtype=object), "LineString",
                {"section_id": np.asarray(sections.section_id.values.astype(str), dtype=object),
                 "t_start_utc": np.round(sections.t_start.values * 1e3).astype("datetime64[ms]"),
                 "t_end_utc": np.round(sections.t_end.values * 1e3).astype("datetime64[ms]"),
                 "s_start_m": sections.s_start_m.values, "s_end_m": sections.s_end_m.values}, crs,
                description=f"logged navigation track of dive {dive}, one line per section (length {along[-1]:.1f} m)")
    samples = store.samples()
    if samples is not None and samples.sizes["sample"]:
        write_layer(tmp, "samples", points_wkb(samples.x.values, samples.y.values), "Point",
                    {"sample_id": np.asarray(samples.sample_id.values.astype(str), dtype=object),
                     "depth_m": samples.depth.values, "thickness_mm": samples.thickness_mm.values,
                     "weight_kg": samples.weight_kg.values}, crs, description="physical samples of the cruise")
    labels = store.labels_geojson(dive)
    if labels and labels["features"]:
        write_layer(tmp, "labels", np.asarray([polygon_wkb([np.asarray(r) for r in f["geometry"]["coordinates"]])
                                               for f in labels["features"]], dtype=object), "Polygon",
                    {"class": np.asarray([f["properties"]["class"] for f in labels["features"]], dtype=object)}, crs,
                    description="expert-labelled polygons (training data)")
    outline = _outline(data)
    if outline is not None:
        write_layer(tmp, "outline", np.asarray([outline], dtype=object), "MultiPolygon",
                    {"dive": np.asarray([dive], dtype=object),
                     "area_m2": np.asarray([float((data["cells"].class_code.values >= 0).sum()) * data["config"].cell_size_m ** 2])},
                    crs, description="surveyed area: the union of the 0.1 m cells with points")


def export_dive(store: CruiseStore, dive: str, out: str | Path, *, formats: tuple[str, ...] = FORMATS,
                compress: str = "deflate", facts: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write a dive's exports in ``formats`` (any of ``cog``, ``gpkg``, ``csv``) into ``out``, all or nothing
    (see :func:`export_dives`); what they stand on comes from the store's summary ``facts``
    (``crustflow.products.summary.current_summary``: found here when not given)."""
    return export_dives(store, [dive], out, formats=formats, compress=compress, facts=facts)[0]


def export_dives(store: CruiseStore, dives: list[str], out: str | Path, *, formats: tuple[str, ...] = FORMATS,
                 compress: str = "deflate", facts: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Write the exports of ``dives`` into ``out`` (one dive) or ``out/<dive>`` (several), all or nothing: every
    file goes to a staging folder (inside ``out`` when it exists, else beside it) first and is moved into place
    only once all are written
    (:func:`_commit`). A failure before that leaves the folders as they were and removes the folders it made;
    files of ``out`` that this export does not write stay. Returns, per dive, its CRS, verdict and final files."""
    from .summary import current_summary

    out = Path(out)
    folders = {dive: out if len(dives) == 1 else out / dive for dive in dives}
    _check_folders([out, *folders.values()])
    facts = facts if facts is not None else current_summary(store)     # once for every dive
    home, prefix = _stage_home(out.resolve())
    new_parent = _first_missing(home)
    stage, claim = None, None
    try:
        home.mkdir(parents=True, exist_ok=True)
        _remove_stale_stages(home, prefix, out)
        stage = Path(tempfile.mkdtemp(dir=home, prefix=prefix))
        claim = _claim(stage)
        exported = [_stage_dive(store, dive, facts, stage / folders[dive].relative_to(out), folders[dive],
                                formats, compress) for dive in dives]
        _commit(stage, out, list(folders.values()))
    except BaseException:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        if new_parent is not None:      # the parents this export made go too
            shutil.rmtree(new_parent, ignore_errors=True)
        raise
    finally:
        if claim is not None:
            os.close(claim)
    return exported


def _stage_dive(store: CruiseStore, dive: str, facts: dict[str, Any], staged: Path, folder: Path,
                formats: tuple[str, ...], compress: str) -> dict[str, Any]:
    """Write ``dive``'s files into its staging folder ``staged``, its completeness.json last; they are named as
    they will be once moved to ``folder``."""
    from .completeness import dumps_strict
    from .summary import dive_state

    data = _load(store, dive)
    # what the exported values stand on travels with them: a sidecar, and a tag of every GeoTIFF
    state = dive_state(facts, dive)
    data["tags"] = {"CRUSTFLOW_COMPLETE": "yes" if state["complete"] else "no (see completeness.json)"}
    staged.mkdir(exist_ok=True)
    written: list[Path] = []
    if "csv" in formats:
        written += export_csv(data, staged)
    if "cog" in formats:
        written += export_cog(data, staged, compress)
    if "gpkg" in formats:
        written += export_gpkg(store, dive, data, staged)
    atomic_write_text(staged / SIDECAR, dumps_strict(state, indent=1))
    return {"dive": dive, "crs": data["crs"], "formats": list(formats),
            "files": [str(folder / p.relative_to(staged)) for p in (*written, staged / SIDECAR)],
            "complete": state["complete"], "missing": state["missing"]}


def _commit(stage: Path, out: Path, folders: list[Path]) -> None:
    """Move the staged export into place. A new ``out`` is the staging folder renamed. Into a folder that was
    there, its old completeness.json goes first and the staged completeness.json comes last, the data files
    between replace their namesakes one by one, its other files stay: a kill during the moves leaves folders
    without a verdict (not exported), never an old verdict beside new files. A dive folder that was not there
    is renamed into place last, its verdict inside."""
    if not out.exists():
        os.chmod(stage, 0o755)          # readable by the other users, unlike mkdtemp's 0700
        os.replace(stage, out)
        return
    existing = [folder for folder in folders if folder.exists()]
    for folder in existing:
        (folder / SIDECAR).unlink(missing_ok=True)
    for folder in existing:
        for staged in sorted((stage / folder.relative_to(out)).iterdir()):
            if staged.name != SIDECAR:
                os.replace(staged, folder / staged.name)
    for folder in folders:
        staged = stage / folder.relative_to(out)
        if folder in existing:
            os.replace(staged / SIDECAR, folder / SIDECAR)
        else:
            os.replace(staged, folder)
    shutil.rmtree(stage)


def _check_folders(folders: list[Path]) -> None:
    """Every output folder is a folder or not there yet (found before anything is written)."""
    for folder in folders:
        if folder.exists() and not folder.is_dir():
            raise CrustflowError(f"{folder}: exists and is not a folder (the export's output folder)")


def _claim(stage: Path) -> int:
    """Lock ``stage`` for this export (the open folder, to close when done); the operating system releases the
    lock of a killed export, so its staging folder is then seen as stale."""
    fd = os.open(stage, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _stage_home(place: Path) -> tuple[Path, str]:
    """Where an export into the folder ``place`` stages its files, and their prefix: inside the folder when it
    exists (on its file system, also when it is a mount point, and writable where the files go), else beside it
    (in the parent, which makes the folder anyway)."""
    return (place, STAGE_TAG) if place.is_dir() else (place.parent, f".{place.name}{STAGE_TAG}")


def _remove_stale_stages(home: Path, prefix: str, out: Path) -> None:
    """Remove the staging folders of an export into ``out`` left in ``home`` by killed exports; one still locked is
    a running export's (checked between another export's making its staging folder and locking it, the two may
    also run side by side: the lock is a guard against the usual case, not a guarantee)."""
    for stage in [p for p in home.iterdir() if p.name.startswith(prefix) and p.is_dir()]:
        try:
            claim = _claim(stage)
        except BlockingIOError:
            raise CrustflowError(f"{out}: another crustflow export into it is running (its staging folder "
                                 f"{stage}); wait for it to finish") from None
        try:
            shutil.rmtree(stage)
        finally:
            os.close(claim)


def _first_missing(folder: Path) -> Path | None:
    """The outermost of ``folder`` and its parents that does not exist yet (None when ``folder`` exists)."""
    missing = None
    for path in (folder, *folder.parents):
        if path.exists():
            return missing
        missing = path
    return missing
