"""crustflow export: valid COGs with exact transforms, a GeoPackage that reads back, CSVs with UTC times and a .prj."""
import csv
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from crustflow.products.summary import process_cruise
from crustflow.cli import app
from crustflow.stages.fusion import dive_results
from tests.conftest import SIM_CRUISE, fresh_store

DIVE = f"{SIM_CRUISE}-D01"
DIVE2 = f"{SIM_CRUISE}-D02"


@pytest.fixture(scope="module")
def exported(sim_cruise, sim_model, tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    store, _ = fresh_store(sim_cruise, root, "e")
    process_cruise(store, [DIVE, DIVE2], model=str(sim_model))
    out = root / "out"
    result = CliRunner().invoke(app, ["export", "--store", str(store.path), "--dive", DIVE, "--out", str(out)])
    assert result.exit_code == 0, result.output
    return store, out


def test_cogs_are_valid_with_exact_transforms_units_and_a_class_colour_table(exported):
    import rasterio
    from rio_cogeo.cogeo import cog_validate

    store, out = exported
    cells, _ = dive_results(store, DIVE)
    for name in ("class_0.1m", "cover_pct_0.5m", "thickness_mm_0.5m", "mass_kg_m2_0.5m", "thickness_sigma_mm_0.5m"):
        valid, errors, warnings = cog_validate(out / f"{name}.tif", quiet=True)
        assert valid and not errors and not warnings, (name, errors, warnings)
    with rasterio.open(out / "class_0.1m.tif") as raster:
        assert raster.crs.to_string() == store.dive_crs(DIVE)
        assert raster.transform.a == 0.1 and raster.transform.e == -0.1        # exactly the cell size
        assert raster.transform.c == int(cells.ix.values.min()) * 0.1           # west edge on the global grid
        assert raster.block_shapes == [(256, 256)] and raster.overviews(1)
        assert raster.compression.name == "deflate" and raster.nodata == 255
        assert raster.colormap(1)[0] == (214, 39, 40, 255)                      # crust red
        assert raster.tags(1)["CLASS_0"] == "crust" and "crust" in raster.descriptions[0]
        values = raster.read(1)
        codes = cells.class_code.values
        assert (values == 0).sum() == (codes == 0).sum() and (values != 255).sum() == (codes >= 0).sum()
        for k in np.flatnonzero(codes >= 0)[::97]:                              # pixel under a cell centre
            row, col = raster.index(float(cells.x.values[k]), float(cells.y.values[k]))
            assert values[row, col] == codes[k]
    names = [c.text for c in ET.parse(out / "class_0.1m.tif.aux.xml").iter("Category")]
    assert names == ["crust", "nodules", "sediment"]
    maps = store.open_maps(DIVE).load()
    with rasterio.open(out / "thickness_mm_0.5m.tif") as raster:
        assert raster.units == ("mm",) and raster.transform.a == 0.5 and raster.overviews(1)
        grid = raster.read(1)
        # north-up: the first row is the northernmost map row
        np.testing.assert_array_equal(grid, maps.thickness_mm.values.T[::-1].astype(np.float32))
        x, y = raster.xy(0, 0)
        assert (x, y) == (pytest.approx(float(maps.x.values[0])), pytest.approx(float(maps.y.values[-1])))
    with rasterio.open(out / "thickness_sigma_mm_0.5m.tif") as raster:
        sigma = raster.read(1)
        assert raster.units == ("mm",)
        np.testing.assert_array_equal(sigma, maps.thickness_sigma_mm.values.T[::-1].astype(np.float32))
    # the picking sigma is that of the thickness map's crust: a value exactly where the map has a thickness
    assert np.isfinite(sigma).any() and (sigma[np.isfinite(sigma)] > 0).all()
    np.testing.assert_array_equal(np.isfinite(sigma), np.isfinite(grid))


def test_geopackage_reads_back_with_every_layer_and_the_crs(exported):
    import pyogrio

    store, out = exported
    path = out / f"{DIVE}.gpkg"
    layers = dict(pyogrio.list_layers(path))
    assert set(layers) == {"pings", "windows", "track", "samples", "labels", "outline"}
    assert layers["pings"] == "Point" and layers["track"] == "LineString" and layers["outline"] == "MultiPolygon"
    info = pyogrio.read_info(path, layer="pings")
    assert pyogrio.read_info(path, layer="track")["crs"] == info["crs"] == store.dive_crs(DIVE)
    meta, _, geometry, fields = pyogrio.raw.read(path, layer="pings")
    pings = xr_pings(store)
    assert len(geometry) == pings.sizes["ping"]
    columns = dict(zip(meta["fields"], fields))
    for name in ("time_utc", "depth_m", "class", "thickness_mm", "quality_ratio", "buried_crust", "dropped",
                 "saturated", "empty"):
        assert name in columns, name
    np.testing.assert_allclose(columns["time_s"], pings.time.values)
    np.testing.assert_allclose(columns["depth_m"], -pings.hit_z.values)
    np.testing.assert_array_equal(columns["dropped"].astype(bool), pings.dropped.values)
    _, _, track, track_fields = pyogrio.raw.read(path, layer="track")
    assert len(track) == store.sections(DIVE).sizes["section"]
    samples = pyogrio.raw.read(path, layer="samples")
    assert len(samples[2]) == store.samples().sizes["sample"]


def xr_pings(store):
    import xarray as xr

    from crustflow.stages.acoustic import open_section_pings
    from crustflow.store import has_pings

    n = store.sections(DIVE).sizes["section"]
    return xr.concat([open_section_pings(store, DIVE, k).load() for k in range(n) if has_pings(store, DIVE, k)],
                     dim="ping")


def test_csvs_have_utc_times_units_positive_depth_and_a_prj(exported):
    import pyproj

    store, out = exported
    with open(out / "pings.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert list(rows[0])[:5] == ["time_utc", "x_m", "y_m", "depth_m", "class"]
    pings = xr_pings(store)
    assert len(rows) == pings.sizes["ping"]
    assert rows[0]["time_utc"].endswith("Z") and rows[0]["time_utc"].startswith("2017-07-20T")
    k = int(np.flatnonzero(np.isfinite(pings.hit_z.values))[0])          # pings without a hit have no depth
    assert rows[k]["depth_m"] and float(rows[k]["depth_m"]) == pytest.approx(-float(pings.hit_z.values[k]), abs=1e-3)
    assert float(rows[k]["depth_m"]) > 1000                                  # positive down, as in nav.csv
    cells_header = (out / "cells.csv").read_text().splitlines()[0]
    assert cells_header == "x_m,y_m,class,thickness_mm,cover_pct,mass_kg_m2,thickness_sigma_mm,thickness_measured"
    # what each thickness stands on: the reason a ping has none, and whether a cell's is measured or extrapolated
    assert {"no_thickness_reason", "footprint_source", "quality_relative", "bad_pose"} <= set(rows[0])
    reasons = np.array([int(r["no_thickness_reason"]) for r in rows])
    np.testing.assert_array_equal(reasons, pings.no_thickness_reason.values)
    with open(out / "cells.csv") as stream:
        cells = list(csv.DictReader(stream))
    measured = np.array([int(c["thickness_measured"]) for c in cells])
    thick = np.array([c["thickness_mm"] != "" and c["class"] == "crust" for c in cells])
    assert set(measured[~thick]) == {-1} and (measured[thick] == 1).any() and (measured[thick] == 0).any()
    assert (measured[thick] == 0).sum() > (measured[thick] == 1).sum()       # most crust cells hold no pick
    for name in ("pings", "cells", "windows"):
        assert pyproj.CRS.from_wkt((out / f"{name}.prj").read_text()).equals(pyproj.CRS(store.dive_crs(DIVE)))


def test_export_format_choice_is_validated_and_zstd_is_written(exported, tmp_path):
    from rio_cogeo.cogeo import cog_validate

    store, _ = exported
    bad = CliRunner().invoke(app, ["export", "--store", str(store.path), "--dive", DIVE, "--out", str(tmp_path),
                                   "--format", "cog,shp"])
    assert bad.exit_code == 2 and "cog, gpkg, csv" in bad.output
    ok = CliRunner().invoke(app, ["export", "--store", str(store.path), "--dive", DIVE, "--out", str(tmp_path),
                                  "--format", "cog", "--compress", "zstd"])
    assert ok.exit_code == 0, ok.output
    assert not (tmp_path / "pings.csv").exists() and not (tmp_path / f"{DIVE}.gpkg").exists()
    assert cog_validate(tmp_path / "cover_pct_0.5m.tif", quiet=True)[0]


def test_processed_store_opens_with_plain_zarr_and_xarray(exported):
    """Other programs see the whole store: every group listed, consolidated metadata, CF attributes, times
    decoded by xarray, class codes with flag attributes instead of strings."""
    import xarray as xr
    import zarr

    store, _ = exported
    root = zarr.open_group(str(store.path), mode="r")
    assert {"dives", "cruise", "models", "results"} <= {name for name, _ in root.groups()}
    for name in ("dives", "cruise", "models", "results"):
        assert zarr.open_group(str(store.path), path=name, mode="r").metadata.consolidated_metadata is not None, name
    assert set(root["dives"].group_keys()) == set(store.dives())
    assert {"meta", "nav", "points", "pings", "labels"} <= set(root[f"dives/{DIVE}"].group_keys())
    strings = [path for path, array in root.arrays() if array.dtype.kind in "SUO"]
    assert not strings
    for path in root["results"].members(max_depth=None):
        node = path[1]
        if isinstance(node, zarr.Array):
            assert node.dtype.kind not in "SUO", path[0]

    tree = xr.open_datatree(str(store.path), engine="zarr")
    pings = tree[f"results/{DIVE}/acoustic/s00000/pings"].to_dataset()
    assert pings.attrs["Conventions"] == "CF-1.10"
    # section results are packed (#18): one array per (dimensions, dtype), its rows named in "fields"
    seconds = pings.f8_ping.values[pings.f8_ping.attrs["fields"].index("time")]
    assert str(np.datetime64(int(seconds[0] * 1e9), "ns")).startswith("2017-07-20")
    pings = store.section_result(DIVE, "acoustic", 0, ["thickness_mm"], what="pings")
    assert np.issubdtype(pings.time.dtype, np.datetime64) and str(pings.time.values[0]).startswith("2017-07-20")
    assert pings.time.encoding["units"] == "seconds since 1970-01-01T00:00:00Z"
    assert set(xr.open_zarr(str(store.path), group=f"results/{DIVE}/visual/s00000").data_vars) >= {"f8_cell", "i1_cell"}
    cells = store.open_section_result(DIVE, "visual", 0)
    if "probability" in cells:                                     # a calibrated model's class axis: codes
        assert cells["class"].attrs["flag_meanings"] == "crust nodules sediment" and cells["class"].dtype.kind == "i"
    assert cells.class_code.attrs["flag_meanings"].split()[1:] == ["crust", "nodules", "sediment"]
    maps = xr.open_zarr(str(store.path), group=f"results/{DIVE}/maps")
    assert maps.thickness_mm.dims == ("y", "x") and bool((maps.y.diff("y") < 0).all())      # north up
    ours = store.open_maps(DIVE)
    np.testing.assert_array_equal(maps.thickness_mm.values, ours.thickness_mm.values.T[::-1])
    assert maps.thickness_mm.attrs["grid_mapping"] == "spatial_ref" and maps.thickness_mm.attrs["units"] == "mm"
    assert "UTM zone 54N" in maps.spatial_ref.attrs["crs_wkt"]
    assert maps.x.attrs["standard_name"] == "projection_x_coordinate"


def test_python_api_at_the_package_top(exported):
    import json

    import crustflow

    store, _ = exported
    tree = crustflow.open_results(store.path, DIVE)
    cells, windows = dive_results(store, DIVE)
    assert set(tree.children) == {"cells", "windows", "pings", "maps"}
    assert tree["cells"].to_dataset().sizes["cell"] == cells.sizes["cell"]
    assert tree["windows"].to_dataset().sizes["ping"] == windows.sizes["ping"] == tree["pings"].to_dataset().sizes["ping"]
    # dive_results' arrays are shared within the process, read-only; the API gives the caller its own copies
    name = next(iter(cells.data_vars))
    assert not cells[name].values.flags.writeable and tree["cells"].to_dataset()[name].values.flags.writeable
    facts = crustflow.summary(store.path, [DIVE, DIVE2])            # the processed dives, as summary.json
    stored = json.loads(store.summary_path.read_text())
    assert facts["area_m2"] == stored["area_m2"] and facts["mass_t"] == stored["mass_t"]
    assert callable(crustflow.ingest) and callable(crustflow.train) and callable(crustflow.process)


def test_a_failed_export_creates_no_folder_and_keeps_what_was_there(tmp_path):
    from crustflow.errors import IncompleteDataError
    from crustflow.products.export import export_dive
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore
    from tests.builders import build_cruise

    ingest(build_cruise(tmp_path / "in"), tmp_path / "s.zarr")
    store = CruiseStore(tmp_path / "s.zarr")
    with pytest.raises(IncompleteDataError, match="not processed yet"):
        export_dive(store, "D01", tmp_path / "new" / "D01", facts={})
    assert not (tmp_path / "new").exists()
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "notes.txt").write_text("mine")
    with pytest.raises(IncompleteDataError):
        export_dive(store, "D01", tmp_path / "old", facts={})
    assert [p.name for p in (tmp_path / "old").iterdir()] == ["notes.txt"]


def test_an_export_failing_after_its_folder_is_made_removes_that_folder_and_keeps_what_was_there(
        exported, tmp_path, monkeypatch):
    from crustflow.products import export

    store, _ = exported

    def broken_csv(data, out):
        assert out.is_dir()                        # the (staging) folder is made before the first writer runs
        raise OSError("disk full")

    monkeypatch.setattr(export, "export_csv", broken_csv)
    with pytest.raises(OSError, match="disk full"):
        export.export_dive(store, DIVE, tmp_path / "new" / DIVE)
    assert not (tmp_path / "new").exists()         # the parents it made go too
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "notes.txt").write_text("mine")
    with pytest.raises(OSError, match="disk full"):
        export.export_dive(store, DIVE, tmp_path / "old")
    assert [p.name for p in (tmp_path / "old").iterdir()] == ["notes.txt"]
    assert (tmp_path / "old" / "notes.txt").read_text() == "mine"


def test_the_geopackage_pings_layer_has_every_per_ping_field_with_its_codes_described(exported):
    import pyogrio

    store, out = exported
    path = out / f"{DIVE}.gpkg"
    meta, _, _, fields = pyogrio.raw.read(path, layer="pings")
    columns = dict(zip(meta["fields"], fields))
    pings = xr_pings(store)
    for name in ("column_mm", "footprint_source", "quality_relative", "no_thickness_reason", "stack_length_m",
                 "cos_incidence", "pose_clipped", "bad_pose"):
        assert name in columns, name
    np.testing.assert_array_equal(columns["no_thickness_reason"], pings.no_thickness_reason.values)
    np.testing.assert_array_equal(columns["footprint_source"], pings.footprint_source.values)
    np.testing.assert_array_equal(columns["bad_pose"].astype(bool), pings.bad_pose.values)
    description = pyogrio.read_info(path, layer="pings")["layer_metadata"] or {}
    text = " ".join(str(v) for v in description.values())
    assert "no_thickness_reason: 0 measured, 1 not crust" in text and "footprint_source: 0 none, 1 echo" in text


def test_the_class_code_meanings_come_from_the_class_table(monkeypatch):
    import xarray as xr

    from crustflow import classes
    from crustflow.products.export import _code_meanings

    assert _code_meanings(xr.Dataset()) == "class_code: -1 unknown, 0 crust, 1 nodules, 2 sediment"
    monkeypatch.setattr(classes, "CLASS_NAMES", (*classes.CLASS_NAMES, "basalt"))
    assert _code_meanings(xr.Dataset()) == "class_code: -1 unknown, 0 crust, 1 nodules, 2 sediment, 3 basalt"


def _files(folder):
    """Every file under ``folder`` with its bytes, by path relative to ``folder``."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _old_export(folder, names=("pings.csv", "cells.csv", "windows.csv", "completeness.json", "notes.txt")):
    """An earlier export's folder: each file holds its own name, so a file written again is seen."""
    folder.mkdir(parents=True)
    for name in names:
        (folder / name).write_text(f"old {name}")
    return _files(folder)


def _gpkg_failing_for(monkeypatch, failing_dive):
    from crustflow.products import export

    gpkg = export.export_gpkg

    def export_gpkg(store, dive, data, out):
        if dive == failing_dive:
            raise OSError("disk full")
        return gpkg(store, dive, data, out)

    monkeypatch.setattr(export, "export_gpkg", export_gpkg)


def _export_two(store, out):
    return CliRunner().invoke(app, ["export", "--store", str(store.path), "--dive", DIVE, "--dive", DIVE2,
                                    "--out", str(out), "--format", "csv,gpkg"])


def test_a_two_dive_export_whose_second_dive_fails_leaves_no_folder(exported, tmp_path, monkeypatch):
    store, _ = exported
    _gpkg_failing_for(monkeypatch, DIVE2)
    result = _export_two(store, tmp_path / "new" / "out")
    assert result.exit_code != 0 and "disk full" in result.output
    assert list(tmp_path.iterdir()) == []          # not the first dive's folder, nor the parent, nor a staging folder


def test_a_two_dive_export_whose_second_dive_fails_keeps_every_old_file_of_both_dives(exported, tmp_path,
                                                                                      monkeypatch):
    store, _ = exported
    old = {dive: _old_export(tmp_path / "out" / dive) for dive in (DIVE, DIVE2)}
    _gpkg_failing_for(monkeypatch, DIVE2)
    assert _export_two(store, tmp_path / "out").exit_code != 0
    assert {dive: _files(tmp_path / "out" / dive) for dive in (DIVE, DIVE2)} == old
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_re_export_whose_last_writer_fails_keeps_the_old_files_and_verdict(exported, tmp_path, monkeypatch):
    from crustflow.products import export

    store, _ = exported
    old = _old_export(tmp_path / "out")
    _gpkg_failing_for(monkeypatch, DIVE)            # csv and cog are written before the GeoPackage
    with pytest.raises(OSError, match="disk full"):
        export.export_dive(store, DIVE, tmp_path / "out")
    assert _files(tmp_path / "out") == old
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_re_export_replaces_its_files_and_keeps_the_others(exported, tmp_path):
    import json

    from crustflow.products import export

    store, _ = exported
    _old_export(tmp_path / "out", names=("pings.csv", "completeness.json", "notes.txt", "class_0.1m.tif"))
    written = export.export_dive(store, DIVE, tmp_path / "out", formats=("csv",))
    after = _files(tmp_path / "out")
    assert after["notes.txt"] == b"old notes.txt"             # the user's file
    assert after["class_0.1m.tif"] == b"old class_0.1m.tif"   # a format not asked for this time
    assert after["pings.csv"].startswith(b"time_utc,") and json.loads(after["completeness.json"])["dive"] == DIVE
    assert sorted(written["files"]) == sorted(str(tmp_path / "out" / name) for name in after
                                              if name not in ("notes.txt", "class_0.1m.tif"))


def test_a_two_dive_re_export_fills_the_folder_that_was_there_and_adds_the_new_one(exported, tmp_path):
    from crustflow.products import export

    store, _ = exported
    _old_export(tmp_path / "out" / DIVE, names=("pings.csv", "completeness.json", "notes.txt"))
    written = export.export_dives(store, [DIVE, DIVE2], tmp_path / "out", formats=("csv",))
    assert [w["dive"] for w in written] == [DIVE, DIVE2]
    for w in written:
        folder = tmp_path / "out" / w["dive"]
        assert sorted(w["files"]) == sorted(str(p) for p in folder.iterdir() if p.name != "notes.txt")
    assert (tmp_path / "out" / DIVE / "notes.txt").read_text() == "old notes.txt"
    assert (tmp_path / "out" / DIVE / "pings.csv").read_text().startswith("time_utc,")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_killed_exports_staging_folder_is_removed_by_the_next_and_never_output(exported, tmp_path):
    store, _ = exported
    stale = tmp_path / ".out.crustflow-export-killed"
    stale.mkdir()
    (stale / "pings.csv").write_text("half")
    result = CliRunner().invoke(app, ["export", "--store", str(store.path), "--dive", DIVE, "--out",
                                      str(tmp_path / "out"), "--format", "csv", "--json"])
    assert result.exit_code == 0, result.output
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert "crustflow-export" not in result.output
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o755      # the renamed staging folder, readable by all


def test_a_running_exports_staging_folder_is_left_alone(exported, tmp_path):
    import os

    from crustflow.errors import CrustflowError
    from crustflow.products import export

    store, _ = exported
    running = tmp_path / ".out.crustflow-export-running"
    running.mkdir()
    claim = export._claim(running)                  # as the export writing into it holds it
    try:
        with pytest.raises(CrustflowError, match="another crustflow export into it is running"):
            export.export_dive(store, DIVE, tmp_path / "out", formats=("csv",))
    finally:
        os.close(claim)
    assert [p.name for p in tmp_path.iterdir()] == [running.name]


def test_a_re_export_stopped_during_its_final_moves_leaves_no_old_verdict_beside_new_files(exported, tmp_path,
                                                                                         monkeypatch):
    import os

    from crustflow.products import export

    store, _ = exported
    _old_export(tmp_path / "out")
    moves, replace = [], os.replace

    def replace_then_stop(source, target):
        if Path(target).parent == tmp_path / "out":    # a final move, not a writer's own rename
            if moves:                                   # as a kill after the first file is in place
                raise KeyboardInterrupt
            moves.append(Path(target))
        replace(source, target)

    monkeypatch.setattr(export.os, "replace", replace_then_stop)
    with pytest.raises(KeyboardInterrupt):
        export.export_dive(store, DIVE, tmp_path / "out", formats=("csv",))
    after = _files(tmp_path / "out")
    assert "completeness.json" not in after         # not exported, and it says so
    assert after[moves[0].name] != f"old {moves[0].name}".encode() and after["notes.txt"] == b"old notes.txt"


def test_a_re_export_stages_inside_the_folder_it_writes_into(exported, tmp_path, monkeypatch):
    """Not beside it: the folder may be a mount point, or its parent not writable (a shared /data)."""
    import tempfile

    from crustflow.products import export

    store, _ = exported
    _old_export(tmp_path / "out")
    made, mkdtemp = [], tempfile.mkdtemp

    def recording_mkdtemp(*args, **kwargs):
        made.append(Path(kwargs["dir"]))
        return mkdtemp(*args, **kwargs)

    monkeypatch.setattr(export.tempfile, "mkdtemp", recording_mkdtemp)
    export.export_dive(store, DIVE, tmp_path / "out", formats=("csv",))
    assert made == [(tmp_path / "out").resolve()]
    assert not [p for p in (tmp_path / "out").iterdir() if "crustflow-export" in p.name]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
