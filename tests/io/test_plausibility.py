"""Issue #15: files that parse but cannot be right are quarantined (or rejected) with an error naming the field.
Each case edits one file of a one-minute decimated simulated dive."""
import json
import re
import shutil
import struct

import h5netcdf
import numpy as np
import pytest

from crustflow.config import Config
from crustflow.errors import InputError
from crustflow.stages.ingest import ingest
from crustflow.io.labels import parse_labels, read_labels
from crustflow.io.meta import read_cruise_toml, read_dive_toml
from crustflow.io.points import read_las, read_ply
from crustflow.io.samples import read_samples
from crustflow.store import CruiseStore
from crustflow.io.writers import write_las, write_nav_csv, write_ply
from tests.builders import age, settled_one_dive_cruise

DIVE = "PZ-D01"


@pytest.fixture(scope="module")
def sim_dive(tmp_path_factory):
    return settled_one_dive_cruise(tmp_path_factory.mktemp("plausible"), "PZ", seed=6)


@pytest.fixture
def cruise(sim_dive, tmp_path):
    folder = tmp_path / "PZ"
    shutil.copytree(sim_dive, folder)
    return folder


def _quarantined(cruise, tmp_path, name):
    age(cruise)
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.0)
    return report.quarantined.get(f"{DIVE}/{name}") or report.quarantined.get(name), report


def _with_constants(cruise, **constants):
    """The cruise's cruise.toml with a [constants] table of these."""
    toml = cruise / "cruise.toml"
    toml.write_text(toml.read_text() + "\n[constants]\n" + "".join(f"{k} = {v}\n" for k, v in constants.items()))


def _set_attr(path, name, value):
    with h5netcdf.File(path, "a") as nc:
        nc.attrs[name] = value


# --- ping files ----------------------------------------------------------------
@pytest.mark.parametrize("name, value, expected", [
    ("record_delay_s", 1000.0, r"record_delay_s.*expected 0 to 28.6 ms"),
    ("pulse_frequency_hz", 1.0, r"pulse_frequency_hz.*inside the processing band"),
])
def test_implausible_probe_attributes(cruise, tmp_path, name, value, expected):
    _set_attr(cruise / DIVE / "pings" / "pings_0000.nc", name, value)
    error, _ = _quarantined(cruise, tmp_path, "pings/pings_0000.nc")
    assert error is not None and re.search(expected, error), error


def test_the_record_delay_limit_follows_the_cruises_probe_range(cruise, tmp_path):
    _set_attr(cruise / DIVE / "pings" / "pings_0000.nc", "record_delay_s", 0.04)    # 40 ms: an echo 28-30 m away
    error, _ = _quarantined(cruise, tmp_path / "default", "pings/pings_0000.nc")
    assert "expected 0 to 28.6 ms (an echo within 20 m of the probe, max_probe_range_m)" in error
    _with_constants(cruise, max_probe_range_m=40.0)
    error, report = _quarantined(cruise, tmp_path / "far", "pings/pings_0000.nc")
    assert error is None and f"{DIVE}/pings/pings_0000.nc" in report.ingested


def test_pulse_of_zeros(cruise, tmp_path):
    path = cruise / DIVE / "pings" / "pings_0000.nc"
    with h5netcdf.File(path, "a") as nc:
        if "pulse" not in nc.variables:
            nc.dimensions["pulse_sample"] = 40
            nc.create_variable("pulse", ("pulse_sample",), data=np.zeros(40, "f4"))
        else:
            nc.variables["pulse"][...] = 0
    error, _ = _quarantined(cruise, tmp_path, "pings/pings_0000.nc")
    assert "variable 'pulse'" in error and "all zeros" in error


def test_ping_file_days_outside_the_navigation(cruise, tmp_path):
    path = cruise / DIVE / "pings" / "pings_0000.nc"
    with h5netcdf.File(path, "a") as nc:
        nc.variables["time"][...] = nc.variables["time"][...] + 3 * 86400
    error, _ = _quarantined(cruise, tmp_path, "pings/pings_0000.nc")
    assert "ping times" in error and "72.0 h outside" in error


# --- tiles -------------------------------------------------------------------
def _tile(cruise):
    return cruise / DIVE / "points" / "tile_0000.ply"


def test_tile_far_from_the_track(cruise, tmp_path):
    tile = read_ply(_tile(cruise))
    tile.x += 10_000
    write_ply(_tile(cruise), tile)
    error, _ = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert "within 25 m of the dive's track" in error and "10,0" in error


def test_the_track_distance_limit_is_the_cruises_max_track_distance_m(cruise, tmp_path):
    tile = read_ply(_tile(cruise))
    tile.x += 40.0
    write_ply(_tile(cruise), tile)
    error, _ = _quarantined(cruise, tmp_path / "default", "points/tile_0000.ply")
    assert "within 25 m of the dive's track (max_track_distance_m), got one 4" in error
    _with_constants(cruise, max_track_distance_m=60.0)
    error, report = _quarantined(cruise, tmp_path / "wide", "points/tile_0000.ply")
    assert error is None and f"{DIVE}/points/tile_0000.ply" in report.ingested


@pytest.mark.parametrize("with_time", [True, False])
def test_tile_with_its_z_sign_flipped(cruise, tmp_path, with_time):
    tile = read_ply(_tile(cruise))
    tile.z = -tile.z
    if not with_time:                    # timed from the nearest fix: checked against that fix's seafloor
        tile.time = None
    write_ply(_tile(cruise), tile)
    error, _ = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert error is not None and "tile_0000.ply: field 'z'" in error, error
    assert re.search(r"z = -\(depth \+ altitude\) = -14\d\d\.\d m .*got a median z of 14\d\d\.\d m, \+29\d\d\.\d m off", error)
    assert "sign of z is flipped" in error


def test_tile_z_in_feet_or_off_by_tens_of_metres(cruise, tmp_path):
    tile = read_ply(_tile(cruise))
    z = tile.z.copy()
    tile.z = z * 3.28084
    write_ply(_tile(cruise), tile)
    error, _ = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert "field 'z'" in error and "another unit or vertical datum" in error
    tile.z = z + 30.0                    # e.g. heights over the ellipsoid for heights over sea level
    write_ply(_tile(cruise), tile)
    error, _ = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert "field 'z'" in error and "+30.0 m off" in error
    tile.z = z + 3.0                     # within what instruments, slope and drift explain: ingested
    write_ply(_tile(cruise), tile)
    error, report = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert error is None and f"{DIVE}/points/tile_0000.ply" in report.ingested + report.replaced


def test_tile_times_two_days_off(cruise, tmp_path):
    tile = read_ply(_tile(cruise))
    tile.time += 2 * 86400
    write_ply(_tile(cruise), tile)
    error, _ = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert "point times" in error and "48.0 h outside" in error


def test_ply_header_count_half_its_body(cruise, tmp_path):
    data = _tile(cruise).read_bytes()
    tile = read_ply(_tile(cruise))
    n = len(tile)
    _tile(cruise).write_bytes(data.replace(f"element vertex {n}\n".encode(), f"element vertex {n // 2}\n".encode(), 1))
    with pytest.raises(InputError, match=rf"element 'vertex' count.*{n // 2} vertices as the header says"):
        read_ply(_tile(cruise))
    error, _ = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert "as the header says" in error


@pytest.mark.parametrize("offset, value, expected", [
    (131, 0.0, "header x scale: expected a positive scale, got 0.0"),
    (131, -1e-4, "header x scale: expected a positive scale"),
    (155, 1e12, "header x offset: expected an offset within"),
])
def test_las_scale_and_offset(cruise, tmp_path, offset, value, expected):
    path = tmp_path / "tile.las"
    write_las(path, read_ply(_tile(cruise)))
    data = bytearray(path.read_bytes())
    data[offset:offset + 8] = struct.pack("<d", value)
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=expected):
        read_las(path)


# --- navigation, metadata ---------------------------------------------------
def test_one_nav_fix_10km_off(cruise, tmp_path):
    from crustflow.io.nav import read_nav

    path = cruise / DIVE / "nav.csv"
    nav = read_nav(path, "EPSG:32654")
    nav.x = nav.x.copy()
    nav.x[300] += 10_000
    write_nav_csv(path, nav)
    error, report = _quarantined(cruise, tmp_path, "nav.csv")
    assert "row 302, columns 'x', 'y'" in error and "at most 5 m/s" in error
    assert "np.float64" not in error


def _dive_toml(cruise):
    return cruise / DIVE / "dive.toml"


def test_lever_arm_in_millimetres(cruise, tmp_path):
    text = _dive_toml(cruise).read_text()
    start = text.index("lever_arm_m")
    end = text.index("\n", start)
    _dive_toml(cruise).write_text(text[:start] + "lever_arm_m = [400, 0, 350]" + text[end:])
    with pytest.raises(InputError, match=r"\[probe\]\.lever_arm_m.*within ±5 m.*not millimetres"):
        read_dive_toml(_dive_toml(cruise))
    with pytest.raises(InputError, match=r"\[probe\]\.lever_arm_m.*within ±0.3 m.*max_lever_arm_m"):
        read_dive_toml(_dive_toml(cruise), config=Config(max_lever_arm_m=0.3))
    assert read_dive_toml(_dive_toml(cruise), config=Config(max_lever_arm_m=500.0)).lever_arm_m == (400.0, 0.0, 350.0)


def test_dive_crs_differs_from_the_cruise(cruise, tmp_path):
    text = _dive_toml(cruise).read_text()
    crs = text.split('crs = "')[1].split('"')[0]
    _dive_toml(cruise).write_text(text.replace(crs, "EPSG:32655"))
    error, report = _quarantined(cruise, tmp_path, "dive.toml")
    assert "[dive].crs" in error and f"the cruise's CRS '{crs}'" in error
    assert report.ingested == ["samples.csv"]


def test_unknown_keys_and_tables_with_a_suggestion(cruise, tmp_path):
    text = _dive_toml(cruise).read_text()
    _dive_toml(cruise).write_text(text.replace("water_m_s", "water_ms"))
    with pytest.raises(InputError, match=r"\[sound\]\.water_ms: unknown key; did you mean 'water_m_s'\?"):
        read_dive_toml(_dive_toml(cruise))
    _dive_toml(cruise).write_text(text + "\n[probes]\nx = 1\n")
    with pytest.raises(InputError, match=r"\[probes\]: unknown table; did you mean 'probe'\?"):
        read_dive_toml(_dive_toml(cruise))
    toml = cruise / "cruise.toml"
    toml.write_text(toml.read_text() + "\n[constantz]\ndensity_kg_m3 = 1950\n")
    with pytest.raises(InputError, match=r"\[constantz\]: unknown table; did you mean 'constants'\?"):
        read_cruise_toml(toml, folder_name="PZ")
    toml.write_text(toml.read_text().replace("[constantz]", "[constants]").replace("density_kg_m3", "density_kg"))
    with pytest.raises(InputError, match=r"\[constants\]\.density_kg: unknown constant; did you mean 'density_kg_m3'\?"):
        read_cruise_toml(toml, folder_name="PZ")


# --- labels -------------------------------------------------------------------
def _labels(cruise):
    return cruise / DIVE / "labels.geojson"


def test_self_intersecting_ring_is_rejected_and_unclosed_is_repaired(cruise, tmp_path):
    doc = json.loads(_labels(cruise).read_text())
    ring = doc["features"][0]["geometry"]["coordinates"][0]
    x0, y0 = ring[0]
    doc["features"][0]["geometry"]["coordinates"][0] = [[x0, y0], [x0 + 2, y0 + 2], [x0 + 2, y0], [x0, y0 + 2], [x0, y0]]
    _labels(cruise).write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"feature 0, polygon 0, ring 0.*cross.*rejected, not repaired"):
        read_labels(_labels(cruise))
    doc["features"][0]["geometry"]["coordinates"][0] = [[x0, y0], [x0 + 2, y0], [x0 + 2, y0 + 2], [x0, y0 + 2]]
    _labels(cruise).write_text(json.dumps(doc))
    labels = read_labels(_labels(cruise))
    assert labels.repairs == ["feature 0, polygon 0, ring 0: unclosed ring closed"]
    assert np.array_equal(labels.polygons[0][0][-1], [x0, y0])
    age(cruise)
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.0)
    entry = CruiseStore(tmp_path / "store.zarr").manifest()["dives"][DIVE]["files"]["labels.geojson"]
    assert entry["repaired"] == labels.repairs


def _to_lonlat(cruise, swap=False):
    """The dive's labels written as RFC 7946 GeoJSON: WGS84 [longitude, latitude] (or [latitude, longitude])."""
    import pyproj

    to_ll = pyproj.Transformer.from_crs("EPSG:32654", "EPSG:4326", always_xy=True)
    doc = json.loads(_labels(cruise).read_text())
    for feature in doc["features"]:
        geometry = feature["geometry"]
        polygons = [geometry["coordinates"]] if geometry["type"] == "Polygon" else geometry["coordinates"]
        for rings in polygons:
            for ring in rings:
                for position in ring:
                    lon, lat = to_ll.transform(*position[:2])
                    position[:2] = [lat, lon] if swap else [lon, lat]
    _labels(cruise).write_text(json.dumps(doc))


def test_labels_in_wgs84_lon_lat_are_projected_to_the_dive_crs_with_a_warning(cruise, tmp_path):
    original = read_labels(_labels(cruise))
    _to_lonlat(cruise)
    error, report = _quarantined(cruise, tmp_path, "labels.geojson")
    assert error is None
    assert "WGS84 longitude/latitude degrees (as RFC 7946 writes GeoJSON)" in report.warnings[f"{DIVE}/labels.geojson"]
    store = CruiseStore(tmp_path / "store.zarr")
    assert store.manifest()["dives"][DIVE]["files"]["labels.geojson"]["projected_from"] == "EPSG:4326"
    stored = parse_labels(store.labels_geojson(DIVE))
    for rings, want in zip(stored.polygons, original.polygons):
        np.testing.assert_allclose(rings[0], want[0], atol=0.01)           # back in metres, to the centimetre


def _shifted_labels(cruise, doc: dict, dx: float = 0.0, dy: float = 0.0) -> None:
    """The cruise's labels written as ``doc`` moved by (dx, dy) metres."""
    for feature in doc["features"]:
        for ring in feature["geometry"]["coordinates"]:
            for position in ring:
                position[0] += dx
                position[1] += dy
    _labels(cruise).write_text(json.dumps(doc))


def test_labels_away_from_the_track_are_quarantined(sim_dive, cruise, tmp_path):
    _to_lonlat(cruise, swap=True)                                           # [latitude, longitude]: lands far away
    error, _ = _quarantined(cruise, tmp_path, "labels.geojson")
    assert "labels.geojson: coordinates: expected polygons in the dive CRS EPSG:32654 over the dive's track" in error
    assert "WGS84 degrees in [latitude, longitude] order? GeoJSON positions are [longitude, latitude]" in error
    _shifted_labels(cruise, json.loads((sim_dive / DIVE / "labels.geojson").read_text()), dx=10_000.0)  # 10 km east
    error, _ = _quarantined(cruise, tmp_path, "labels.geojson")
    assert "got none within 25 m of it" in error and "labels of another dive, or in another CRS?" in error


def test_train_on_labels_beside_the_swath_names_the_dive_the_labels_and_the_likely_reason(sim_dive, cruise, tmp_path):
    from crustflow.errors import CrustflowError
    from crustflow.stages.training import train_model

    doc = json.loads(_labels(cruise).read_text())
    _shifted_labels(cruise, doc, dy=15.0)                                   # 15 m north: near the track, over no cell
    error, _ = _quarantined(cruise, tmp_path, "labels.geojson")
    assert error is None
    with pytest.raises(CrustflowError) as info:
        train_model(CruiseStore(tmp_path / "store.zarr"), DIVE, name="m", scheduler="threads")
    message = str(info.value)
    assert f"dive '{DIVE}' has 0 labelled valid cells from its labels.geojson ({len(doc['features'])} polygons)" in message
    assert re.search(r"no cell centre lies in its polygons, which come within 1\d\.\d m of the cells", message), message
    assert "polygons beside the swath, or shifted?" in message


def test_simulated_labels_pass_the_ring_checks(sim_dive):
    labels = read_labels(sim_dive / DIVE / "labels.geojson")
    assert len(labels.classes) > 0 and labels.repairs == []


@pytest.mark.parametrize("feature, where", [
    ({"type": "Feature", "properties": ["crust"], "geometry": None}, "feature 0, properties"),
    ({"type": "Feature", "properties": {"class": "crust"}, "geometry": "POLYGON ((0 0, 1 0, 1 1, 0 0))"}, "feature 0, geometry"),
    ({"type": "Feature", "properties": {"class": ["crust"]}, "geometry": None}, "feature 0, properties.class"),
])
def test_labels_of_the_wrong_structure_then_samples_still_ingested(cruise, tmp_path, feature, where):
    _labels(cruise).write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    error, report = _quarantined(cruise, tmp_path, "labels.geojson")
    assert where in error
    assert "samples.csv" in report.ingested


def test_deeply_nested_labels(cruise, tmp_path):
    _labels(cruise).write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="nested"):
        read_labels(_labels(cruise))


# --- tables -------------------------------------------------------------------
def test_csv_cell_longer_than_the_csv_module_takes(cruise, tmp_path):
    path = cruise / "samples.csv"
    lines = path.read_text().splitlines()
    lines[1] = "x" * 200_000 + lines[1][lines[1].index(","):]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"samples.csv: row 2"):
        read_samples(path, "EPSG:32654")


def test_a_file_quarantined_under_one_limit_is_judged_again_in_the_same_store_when_the_limit_changes(cruise, tmp_path):
    tile = read_ply(_tile(cruise))
    tile.x += 40.0
    write_ply(_tile(cruise), tile)
    error, _ = _quarantined(cruise, tmp_path, "points/tile_0000.ply")
    assert "max_track_distance_m" in error
    _with_constants(cruise, max_track_distance_m=60.0)
    error, report = _quarantined(cruise, tmp_path, "points/tile_0000.ply")          # the same store
    assert error is None and f"{DIVE}/points/tile_0000.ply" in report.ingested
    entry = CruiseStore(tmp_path / "store.zarr").manifest()["dives"][DIVE]["files"]["points/tile_0000.ply"]
    assert entry["checked"]["judged_by"]["max_track_distance_m"] == 60.0


def test_the_files_of_a_store_ingested_under_older_rules_are_judged_again_and_keep_their_parts(cruise, tmp_path):
    from crustflow.store import atomic_write_text, layout

    age(cruise)
    ingest(cruise, tmp_path / "store.zarr", settle_s=0.0)
    path = tmp_path / "store.zarr" / layout.MANIFEST
    manifest = json.loads(path.read_text())
    files = manifest["dives"][DIVE]["files"]
    for entry in files.values():                 # as a store ingested before the entries recorded their judges
        entry.get("checked", {}).pop("judged_by", None)
        if entry.get("checked") == {}:
            del entry["checked"]
    atomic_write_text(path, json.dumps(manifest))
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.0)
    assert sorted(report.rechecked) == sorted(f"{DIVE}/{name}" for name in files)
    after = CruiseStore(tmp_path / "store.zarr").manifest()["dives"][DIVE]["files"]
    assert {n: e["part"] for n, e in after.items()} == {n: e["part"] for n, e in files.items()}
    assert all(e["checked"]["judged_by"]["rules"] >= 1 for e in after.values())
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.0)
    assert report.rechecked == [] and report.ingested == [] and report.unchanged >= len(files)
