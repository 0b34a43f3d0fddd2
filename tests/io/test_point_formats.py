"""LAS point formats 0-10 (colour and GPS time where the format has them) and PLY with float or double coordinates."""
import numpy as np
import pytest

from crustflow.stages.ingest import ingest
from crustflow.io.points import NO_COLOUR_MESSAGE, read_las, read_ply
from crustflow.store import CruiseStore
from crustflow.io.writers import write_las, write_ply
from tests.builders import age, build_cruise, make_nav, make_tile
from tests.io.test_readers import raises_naming

COLOUR = {2, 3, 5, 7, 8, 10}
GPS_TIME = {1, 3, 4, 5, 6, 7, 8, 9, 10}


@pytest.mark.parametrize("point_format", range(11))
def test_each_las_point_format(tmp_path, point_format):
    tile = make_tile(make_nav(60), 1.5e9, 1.5e9 + 50, 500, seed=point_format)
    path = tmp_path / f"f{point_format}.las"
    write_las(path, tile, point_format=point_format)
    read = read_las(path)
    np.testing.assert_allclose(read.x, tile.x, atol=1e-4)
    np.testing.assert_allclose(read.z, tile.z, atol=1e-4)
    assert read.has_colour == (point_format in COLOUR)
    if read.has_colour:
        np.testing.assert_array_equal(read.red, tile.red)         # 16-bit colour back to 8 bits
        np.testing.assert_array_equal(read.blue, tile.blue)
    else:
        assert read.red is None and read.green is None and read.blue is None
    if point_format in GPS_TIME:
        np.testing.assert_allclose(read.time, tile.time, atol=1e-6)
    else:
        assert read.time is None


def test_las_week_seconds_give_no_time(tmp_path):
    tile = make_tile(make_nav(60), 1.5e9, 1.5e9 + 50, 300)
    tile.time = None                                   # written as GPS week time (global encoding bit 0 clear)
    write_las(tmp_path / "w.las", tile, point_format=6)
    assert read_las(tmp_path / "w.las").time is None


def test_ply_float32_kept_within_1_mm_and_rejected_beyond(tmp_path):
    from plyfile import PlyData, PlyElement

    def write(path, x0):
        rng = np.random.default_rng(0)
        vertex = np.empty(200, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
        vertex["x"] = x0 + rng.uniform(0, 10, 200)
        vertex["y"] = rng.uniform(0, 10, 200)
        vertex["z"] = -1450 + rng.uniform(0, 1, 200)
        for c in ("red", "green", "blue"):
            vertex[c] = rng.integers(0, 256, 200)
        PlyData([PlyElement.describe(vertex, "vertex")], byte_order="<").write(str(path))
        return vertex

    vertex = write(tmp_path / "local.ply", 3000.0)               # float spacing 0.24 mm at 3 km
    tile = read_ply(tmp_path / "local.ply")
    assert tile.x.dtype == np.float64
    np.testing.assert_array_equal(tile.x, vertex["x"].astype(np.float64))
    write(tmp_path / "utm.ply", 500000.0)                         # 31 mm at a UTM easting: rejected
    with raises_naming(tmp_path / "utm.ply", "vertex property 'x'", "only good to 15.6 mm"):
        read_ply(tmp_path / "utm.ply")
    write(tmp_path / "inside.ply", 32750.0)                       # below 32,768 m: float good to 1 mm
    assert len(read_ply(tmp_path / "inside.ply")) == 200
    write(tmp_path / "edge.ply", 32770.0)                         # just beyond: good to 2 mm only
    with raises_naming(tmp_path / "edge.ply", "vertex property 'x'", "only good to 2.0 mm"):
        read_ply(tmp_path / "edge.ply")


def test_colourless_tile_is_ingested_flagged_and_its_cells_lose_colour_features(tmp_path):
    from crustflow.stages.visual import section_cells
    from crustflow.visual.features import BATHYMETRIC, IMAGE

    folder = build_cruise(tmp_path, points_per_tile=60000)
    nav = make_nav(300)
    write_las(folder / "D01" / "points" / "tile_002.las", make_tile(nav, 1.5e9 + 200, 1.5e9 + 299, 60000, seed=3),
              point_format=6)
    age(folder)
    report = ingest(folder, tmp_path / "s.zarr", settle_s=0)[0]
    assert report.warnings == {"D01/points/tile_002.las": NO_COLOUR_MESSAGE}
    assert "classifier needs them" in NO_COLOUR_MESSAGE
    store = CruiseStore(tmp_path / "s.zarr")
    entry = store.manifest()["dives"]["D01"]["files"]["points/tile_002.las"]
    assert entry["colour"] is False and entry["time_source"] == "file"
    cells = section_cells(store, "D01", 2)                 # 20-30 m along track: only that tile's points
    valid = cells.valid.values
    assert valid.sum() > 10 and cells.attrs["colour_unavailable_cells"] == cells.sizes["cell"]
    assert "unclassified" in cells.attrs["colour_note"]
    assert all(np.isnan(cells[name].values).all() for name in IMAGE)
    assert np.isfinite(cells[BATHYMETRIC[0]].values[valid]).all()
    first = section_cells(store, "D01", 0)                               # coloured tiles: untouched
    assert "colour_unavailable_cells" not in first.attrs and np.isfinite(first[IMAGE[0]].values[first.valid.values]).all()
