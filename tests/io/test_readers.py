"""Every bad case of formats.md 'Bad input' gets a file wrong in exactly that way and an error naming it."""
import re

import h5netcdf
import numpy as np
import pytest

from crustflow.config import Config
from crustflow.errors import InputError
from crustflow.io.labels import read_labels
from crustflow.io.meta import read_cruise_toml, read_dive_toml
from crustflow.io.nav import read_nav
from crustflow.io.pings import read_pings
from crustflow.io.points import read_las, read_ply, read_tile
from crustflow.io.samples import read_samples
from crustflow.io.writers import write_dive_toml, write_las, write_nav_csv, write_pings_nc, write_ply
from tests.builders import CRS, make_nav, make_pings, make_tile


def raises_naming(path, *patterns):
    """pytest.raises for an InputError whose message names the file and matches every pattern."""
    class _Ctx:
        def __enter__(self):
            self.ctx = pytest.raises(InputError)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *exc):
            handled = self.ctx.__exit__(*exc)
            message = str(self.info.value)
            assert str(path) in message, message
            for pattern in patterns:
                assert re.search(pattern, message), f"{pattern!r} not in {message!r}"
            return handled
    return _Ctx()


# --- nav.csv ---------------------------------------------------------------
@pytest.fixture
def nav_file(tmp_path):
    path = tmp_path / "nav.csv"
    write_nav_csv(path, make_nav(30))
    return path


def _edit_line(path, line_no, old, new):
    lines = path.read_text().splitlines()
    lines[line_no - 1] = lines[line_no - 1].replace(old, new, 1)
    path.write_text("\n".join(lines) + "\n")


def test_nav_reads_back(nav_file):
    nav = read_nav(nav_file, CRS)
    ref = make_nav(30)
    assert len(nav) == 300 and np.allclose(nav.x, ref.x, atol=1e-4) and np.allclose(nav.time, ref.time)


def test_nav_missing_column(tmp_path):
    path = tmp_path / "nav.csv"
    path.write_text("time,x,y,depth,altitude,roll,pitch\n1,2,3,4,5,6,7\n")
    with raises_naming(path, "column 'heading'", "expected this column"):
        read_nav(path, CRS)


def test_nav_text_in_a_number_column(nav_file):
    _edit_line(nav_file, 5, "1450.000", "deep")
    with raises_naming(nav_file, r"row 5, column 'depth'", "expected a number", "deep"):
        read_nav(nav_file, CRS)


def test_nav_non_increasing_times(nav_file):
    lines = nav_file.read_text().splitlines()
    lines[7], lines[8] = lines[8], lines[7]
    nav_file.write_text("\n".join(lines) + "\n")
    with raises_naming(nav_file, r"row 9, column 'time'", "strictly increasing"):
        read_nav(nav_file, CRS)


def test_nav_nan_in_required_field(nav_file):
    _edit_line(nav_file, 12, "90.000", "nan")
    with raises_naming(nav_file, r"row 12, column 'heading'", "finite value"):
        read_nav(nav_file, CRS)


def test_nav_truncated_inside_a_row_drops_that_row_with_a_warning(nav_file):
    text = nav_file.read_text()
    nav_file.write_text(text[: len(text) // 2].rsplit(",", 3)[0])  # cut in the middle of a row
    nav = read_nav(nav_file, CRS)
    assert len(nav) == 149
    assert nav.warnings == [f"{nav_file}: row 151: the last row has no line end, so the file may have been cut inside "
                            f"it: the row is not used (a complete file ends with a line end)"]
    lines = text.splitlines()                                      # a short row with its line end: the file is bad
    lines[40] = lines[40].rsplit(",", 2)[0]
    nav_file.write_text("\n".join(lines) + "\n")
    with raises_naming(nav_file, r"row 41", "expected 8 fields", "truncated"):
        read_nav(nav_file, CRS)


def test_nav_cut_inside_its_last_field_drops_the_last_row(nav_file):
    text = nav_file.read_text()
    nav_file.write_text(text.rstrip("\n")[:-4])                   # ...,90.000 cut to ...,90.
    nav = read_nav(nav_file, CRS)
    assert len(nav) == 299 and nav.time[-1] == make_nav(30).time[-2]
    assert "row 301: the last row has no line end" in nav.warnings[0]
    nav_file.write_text(text)                                      # complete, with its final line end: every row
    assert len(read_nav(nav_file, CRS)) == 300 and read_nav(nav_file, CRS).warnings == []


def test_nav_lat_lon_is_projected(tmp_path):
    import pyproj

    path = tmp_path / "nav.csv"
    to_ll = pyproj.Transformer.from_crs(CRS, "EPSG:4326", always_xy=True)
    lon, lat = to_ll.transform(500100.0, 3500200.0)
    path.write_text(f"time,lat,lon,depth,altitude,roll,pitch,heading\n1.0,{lat:.9f},{lon:.9f},1450,1.5,0,0,90\n"
                    f"2.0,{lat:.9f},{lon:.9f},1450,1.5,0,0,90\n")
    nav = read_nav(path, CRS)
    assert nav.x[0] == pytest.approx(500100.0, abs=0.01) and nav.y[0] == pytest.approx(3500200.0, abs=0.01)


def test_nav_gap_longer_than_one_second(tmp_path):
    path = tmp_path / "nav.csv"
    path.write_text("time,x,y,depth,altitude,roll,pitch,heading\n1,0,0,1,1,0,0,0\n2,0,0,1,1,0,0,0\n5,0,0,1,1,0,0,0\n")
    with raises_naming(path, r"row 4, column 'time'", "at least every 1 s"):
        read_nav(path, CRS)


def test_nav_gap_limit_is_the_configured_rate(tmp_path):
    path = tmp_path / "nav.csv"
    path.write_text("time,x,y,depth,altitude,roll,pitch,heading\n1,0,0,1,1,0,0,0\n2,0,0,1,1,0,0,0\n5,0,0,1,1,0,0,0\n")
    with raises_naming(path, r"row 4, column 'time'", r"at least every 2 s \(nav_min_rate_hz\), got a gap of 3.000 s"):
        read_nav(path, CRS, Config(nav_min_rate_hz=0.5))
    assert len(read_nav(path, CRS, Config(nav_min_rate_hz=0.25))) == 3


# --- dive.toml / cruise.toml -------------------------------------------------
def test_dive_toml_reads(tmp_path):
    path = tmp_path / "dive.toml"
    write_dive_toml(path, "BSA038", "YK17-23C", crs=CRS, water_m_s=1510.0)
    meta = read_dive_toml(path, folder_name="BSA038")
    assert meta.id == "BSA038" and meta.lever_arm_m == (0.4, 0.0, 0.35) and meta.water_m_s == 1510.0


@pytest.mark.parametrize("bad_id", ["../etc", "a/b", "..", "dive one", ""])
def test_dive_id_with_path_tricks(tmp_path, bad_id):
    path = tmp_path / "dive.toml"
    path.write_text(f'[dive]\nid = "{bad_id}"\ncruise = "C"\nkind = "auv"\ncrs = "{CRS}"\n')
    with raises_naming(path, r"\[dive\]\.id", "letters, digits"):
        read_dive_toml(path)


def test_dive_crs_geographic(tmp_path):
    path = tmp_path / "dive.toml"
    path.write_text('[dive]\nid = "D"\ncruise = "C"\nkind = "auv"\ncrs = "EPSG:4326"\n')
    with raises_naming(path, r"\[dive\]\.crs", "projected CRS"):
        read_dive_toml(path)


def test_dive_crs_unknown(tmp_path):
    path = tmp_path / "dive.toml"
    path.write_text('[dive]\nid = "D"\ncruise = "C"\nkind = "auv"\ncrs = "EPSG:999999"\n')
    with raises_naming(path, r"\[dive\]\.crs", "expected a CRS"):
        read_dive_toml(path)


def test_dive_folder_name_must_match(tmp_path):
    path = tmp_path / "dive.toml"
    write_dive_toml(path, "D1", "C", crs=CRS)
    with raises_naming(path, r"\[dive\]\.id", "folder name 'D2'"):
        read_dive_toml(path, folder_name="D2")


def test_dive_toml_wrong_kind_and_lever_arm(tmp_path):
    path = tmp_path / "dive.toml"
    path.write_text(f'[dive]\nid = "D"\ncruise = "C"\nkind = "glider"\ncrs = "{CRS}"\n')
    with raises_naming(path, r"\[dive\]\.kind", "'auv' or 'rov'"):
        read_dive_toml(path)
    path.write_text(f'[dive]\nid = "D"\ncruise = "C"\nkind = "auv"\ncrs = "{CRS}"\n[probe]\nlever_arm_m = [1, 2]\n')
    with raises_naming(path, r"\[probe\]\.lever_arm_m", "3 numbers"):
        read_dive_toml(path)


def test_cruise_toml_unknown_constant(tmp_path):
    path = tmp_path / "cruise.toml"
    path.write_text('[cruise]\nid = "C"\n[constants]\ncell_size = 0.2\n')
    with raises_naming(path, r"\[constants\]", "cell_size"):
        read_cruise_toml(path, folder_name="C")


def test_cruise_toml_geographic_crs(tmp_path):
    path = tmp_path / "cruise.toml"
    path.write_text('[cruise]\nid = "C"\ncrs = "EPSG:4326"\n')
    with raises_naming(path, r"\[cruise\]\.crs", "projected"):
        read_cruise_toml(path, folder_name="C")


# --- point tiles -------------------------------------------------------------
@pytest.fixture
def tile():
    return make_tile(make_nav(30), 1.5e9, 1.5e9 + 20, 500)


def test_ply_roundtrip(tmp_path, tile):
    path = tmp_path / "t.ply"
    write_ply(path, tile)
    back = read_tile(path)
    assert np.array_equal(back.x, tile.x) and np.array_equal(back.red, tile.red) and np.array_equal(back.time, tile.time)


def test_ply_without_time(tmp_path, tile):
    tile.time = None
    path = tmp_path / "t.ply"
    write_ply(path, tile)
    assert read_ply(path).time is None


def test_ply_truncated(tmp_path, tile):
    path = tmp_path / "t.ply"
    write_ply(path, tile)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 100])
    with raises_naming(path, "file", "complete binary PLY"):
        read_ply(path)


def test_ply_zero_points(tmp_path, tile):
    path = tmp_path / "t.ply"
    for name in ("x", "y", "z", "red", "green", "blue", "time"):
        setattr(tile, name, getattr(tile, name)[:0])
    write_ply(path, tile)
    with raises_naming(path, "points", "at least one point"):
        read_ply(path)


def test_ply_wrong_property_type(tmp_path, tile):
    from plyfile import PlyData, PlyElement

    path = tmp_path / "t.ply"
    vertex = np.empty(10, dtype=[("x", "i4"), ("y", "f8"), ("z", "f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    PlyData([PlyElement.describe(vertex, "vertex")], byte_order="<").write(str(path))
    with raises_naming(path, "vertex property 'x'", "expected double"):
        read_ply(path)


def test_ply_missing_colour(tmp_path):
    from plyfile import PlyData, PlyElement

    path = tmp_path / "t.ply"
    vertex = np.zeros(10, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    PlyData([PlyElement.describe(vertex, "vertex")], byte_order="<").write(str(path))
    with raises_naming(path, "vertex property 'red'", "expected this property"):
        read_ply(path)


def test_ply_nan_coordinate(tmp_path, tile):
    tile.z[7] = np.nan
    path = tmp_path / "t.ply"
    write_ply(path, tile)
    with raises_naming(path, "point 7, field 'z'", "finite"):
        read_ply(path)


def test_las_16bit_colour_and_gps_time(tmp_path, tile):
    path = tmp_path / "t.las"
    write_las(path, tile, colour_16bit=True)
    back = read_las(path)
    assert np.array_equal(back.red, tile.red) and np.array_equal(back.blue, tile.blue)
    assert np.allclose(back.time, tile.time, atol=1e-6)
    assert np.allclose(back.x, tile.x, atol=1e-4)


def test_las_8bit_colour_is_kept(tmp_path, tile):
    tile.red[:] = np.minimum(tile.red, 200)
    path = tmp_path / "t.laz"
    write_las(path, tile, colour_16bit=False)
    assert np.array_equal(read_las(path).red, tile.red)


def test_las_week_time_is_no_time(tmp_path, tile):
    tile.time = None
    path = tmp_path / "t.las"
    write_las(path, tile)
    assert read_las(path).time is None


def test_las_point_format_without_colour_is_read_without_colour(tmp_path, tile):
    import laspy

    path = tmp_path / "t.las"
    las = laspy.LasData(laspy.LasHeader(point_format=1, version="1.4"))
    las.x, las.y, las.z = tile.x, tile.y, tile.z
    las.write(str(path))
    read = read_las(path)          # every point format 0-10 is read (tests/io/test_point_formats.py)
    assert not read.has_colour and read.time is None and len(read) == len(tile)


def test_las_truncated(tmp_path, tile):
    path = tmp_path / "t.las"
    write_las(path, tile)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with raises_naming(path, "(file|points)", "expected"):
        read_las(path)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("offset, fmt, value, where", [(100, "<I", 0xFFFFFFFF, "variable length records"),
                                                        (96, "<I", 10**9, "points at byte 1,000,000,000"),
                                                        (243, "<I", 10**6, "extended variable length records")])
def test_las_record_counts_beyond_the_file_are_an_error_not_a_hang(tmp_path, tile, offset, fmt, value, where):
    import struct

    path = tmp_path / "t.las"
    write_las(path, tile)
    data = bytearray(path.read_bytes())
    struct.pack_into(fmt, data, offset, value)          # one damaged count: laspy alone read records for ever
    path.write_bytes(bytes(data))
    with raises_naming(path, "header", where):
        read_las(path)


# --- ping files --------------------------------------------------------------
@pytest.fixture
def ping_file(tmp_path):
    path = tmp_path / "p.nc"
    write_pings_nc(path, make_pings(1.5e9))
    return path


def test_pings_roundtrip(ping_file):
    pings = read_pings(ping_file)
    ref = make_pings(1.5e9)
    assert np.array_equal(pings.amplitude, ref.amplitude) and pings.sample_rate_hz == 2e6 and pings.pulse is None


def test_pings_wrong_sample_rate(tmp_path):
    path = tmp_path / "p.nc"
    write_pings_nc(path, make_pings(1.5e9, rate_hz=1e6))
    with raises_naming(path, "attribute 'sample_rate_hz'", "expected 2e.06 Hz"):
        read_pings(path)


def test_pings_truncated(ping_file):
    data = ping_file.read_bytes()
    ping_file.write_bytes(data[: len(data) // 2])
    with raises_naming(ping_file, "file", "complete NetCDF4"):
        read_pings(ping_file)


def test_pings_empty_and_netcdf3_files_are_named_as_such(tmp_path):
    import scipy.io

    empty = tmp_path / "empty.nc"
    empty.write_bytes(b"")
    with raises_naming(empty, "file: expected a NetCDF4/HDF5 file, got an empty file \\(0 bytes\\)"):
        read_pings(empty)
    classic = tmp_path / "classic.nc"
    with scipy.io.netcdf_file(classic, "w") as nc:                # NetCDF3 classic, as older tools write
        nc.createDimension("ping", 2)
        nc.createVariable("time", "d", ("ping",))[:] = [1.0, 2.0]
    with raises_naming(classic, "file: expected NetCDF4/HDF5, got NetCDF3 classic format"):
        read_pings(classic)
    with pytest.raises(InputError) as info:
        read_pings(classic)
    assert "signature" not in str(info.value) and "complete" not in str(info.value)


def test_pings_non_increasing_time(tmp_path):
    pings = make_pings(1.5e9)
    pings.time[5] = pings.time[4]
    path = tmp_path / "p.nc"
    write_pings_nc(path, pings)
    with raises_naming(path, "ping 5, variable 'time'", "strictly increasing"):
        read_pings(path)


def test_pings_nan_gimbal_is_kept_for_the_ping_check(tmp_path):
    # a bad gimbal value is a fault of its ping (crustflow.acoustic.pose flags it), not of the file (#14)
    pings = make_pings(1.5e9)
    pings.gimbal_pitch[3] = np.nan
    path = tmp_path / "p.nc"
    write_pings_nc(path, pings)
    back = read_pings(path)
    assert len(back) == len(pings) and np.isnan(back.gimbal_pitch[3]) and np.isfinite(np.delete(back.gimbal_pitch, 3)).all()


def test_pings_wrong_dtype(tmp_path):
    path = tmp_path / "p.nc"
    with h5netcdf.File(path, "w") as nc:
        nc.dimensions = {"ping": 2, "sample": 8192}
        nc.create_variable("time", ("ping",), data=np.array([1.0, 2.0]))
        nc.create_variable("amplitude", ("ping", "sample"), data=np.zeros((2, 8192), "f4"))
        nc.create_variable("gimbal_roll", ("ping",), data=np.zeros(2, "f4"))
        nc.create_variable("gimbal_pitch", ("ping",), data=np.zeros(2, "f4"))
        nc.attrs["sample_rate_hz"] = 2e6
        nc.attrs["pulse_frequency_hz"] = 2e5
    with raises_naming(path, "variable 'amplitude'", "expected dtype int16"):
        read_pings(path)


def test_pings_missing_variable_and_record_length(tmp_path):
    path = tmp_path / "p.nc"
    with h5netcdf.File(path, "w") as nc:
        nc.dimensions = {"ping": 2, "sample": 100}
        nc.create_variable("time", ("ping",), data=np.array([1.0, 2.0]))
    with raises_naming(path, "variable 'amplitude'", "expected this variable"):
        read_pings(path)


def test_pings_gimbal_out_of_range_is_kept_for_the_ping_check(tmp_path):
    pings = make_pings(1.5e9)
    pings.gimbal_roll[2] = 20.0
    path = tmp_path / "p.nc"
    write_pings_nc(path, pings)
    back = read_pings(path)
    assert len(back) == len(pings) and back.gimbal_roll[2] == 20.0


def _ping_units(path, **units):
    with h5netcdf.File(path, "a") as nc:
        for name, value in units.items():
            nc.variables[name].attrs["units"] = value


def test_pings_gimbal_angles_in_radians_are_converted_to_degrees(tmp_path):
    pings = make_pings(1.5e9)
    pings.gimbal_roll[:] = np.linspace(-10, 10, len(pings))
    pings.gimbal_pitch[:] = np.linspace(20, -20, len(pings))
    path = tmp_path / "p.nc"
    radians = type(pings)(**{**pings.__dict__, "gimbal_roll": np.radians(pings.gimbal_roll).astype("f4"),
                             "gimbal_pitch": np.radians(pings.gimbal_pitch).astype("f4")})
    write_pings_nc(path, radians)
    _ping_units(path, gimbal_roll="radians", gimbal_pitch="rad", time="seconds since 1970-01-01 00:00:00 UTC",
                amplitude="counts")
    back = read_pings(path)
    np.testing.assert_allclose(back.gimbal_roll, pings.gimbal_roll, atol=1e-4)
    np.testing.assert_allclose(back.gimbal_pitch, pings.gimbal_pitch, atol=1e-4)
    assert back.gimbal_roll.dtype == np.float32
    _ping_units(path, gimbal_roll="degrees", gimbal_pitch="degree")         # the contract's unit: as recorded
    assert np.array_equal(read_pings(path).gimbal_roll, radians.gimbal_roll)


@pytest.mark.parametrize("name, units, expected", [
    ("gimbal_roll", "grad", r"variable 'gimbal_roll': expected units of degrees .*got units = 'grad'"),
    ("gimbal_pitch", "arcminutes", r"variable 'gimbal_pitch': expected units of degrees"),
    ("time", "days since 1970-01-01", r"variable 'time': expected units of seconds since 1970-01-01T00:00:00Z, "
                                      r"got units = 'days since 1970-01-01'"),
    ("time", "seconds since 2017-01-01", r"variable 'time': expected units of seconds since 1970"),
    ("amplitude", "volts", r"variable 'amplitude': expected units of ADC counts"),
])
def test_pings_in_units_other_than_the_contracts_are_rejected(ping_file, name, units, expected):
    _ping_units(ping_file, **{name: units})
    with raises_naming(ping_file, expected):
        read_pings(ping_file)


def test_pings_packed_amplitude_is_rejected_and_packed_angles_are_unpacked(ping_file):
    with h5netcdf.File(ping_file, "a") as nc:
        nc.variables["amplitude"].attrs["scale_factor"] = 4.0
    with raises_naming(ping_file, "variable 'amplitude'", "expected raw ADC counts without CF packing, got scale_factor = 4"):
        read_pings(ping_file)
    pings = make_pings(1.5e9)
    path = ping_file.with_name("packed.nc")
    roll = np.arange(len(pings), dtype="i2") * 50 - 300           # int16 hundredths of a degree, CF-packed
    _write_nc(path, pings, gimbal_roll=roll)
    with h5netcdf.File(path, "a") as nc:
        nc.variables["gimbal_roll"].attrs["scale_factor"] = 0.01
        nc.variables["gimbal_roll"].attrs["add_offset"] = 1.0
    back = read_pings(path)
    np.testing.assert_allclose(back.gimbal_roll, roll * 0.01 + 1.0, atol=1e-5)
    assert back.gimbal_roll.dtype == np.float32


def _write_nc(path, pings, **data):
    """A ping file of these pings with some variables' stored values (and so types) replaced by ``data``."""
    with h5netcdf.File(path, "w") as nc:
        nc.dimensions = {"ping": len(pings), "sample": 8192}
        for name in ("time", "amplitude", "gimbal_roll", "gimbal_pitch"):
            dims = ("ping", "sample") if name == "amplitude" else ("ping",)
            nc.create_variable(name, dims, data=data.get(name, getattr(pings, name)))
        nc.attrs["sample_rate_hz"] = 2e6
        nc.attrs["pulse_frequency_hz"] = 2e5


def test_pings_big_endian_types_are_accepted(tmp_path):
    pings = make_pings(1.5e9)
    path = tmp_path / "p.nc"
    _write_nc(path, pings, time=pings.time.astype(">f8"), amplitude=pings.amplitude.astype(">i2"),
              gimbal_roll=pings.gimbal_roll.astype(">f4"), gimbal_pitch=pings.gimbal_pitch.astype(">f4"))
    with h5netcdf.File(path, "r") as nc:
        assert nc.variables["amplitude"].dtype == np.dtype(">i2")
    back = read_pings(path)
    assert np.array_equal(back.amplitude, pings.amplitude) and back.amplitude.dtype == np.dtype("=i2")
    assert np.array_equal(back.time, pings.time) and back.time.dtype.isnative


# --- labels and samples ---------------------------------------------------------
def test_labels_unknown_class(tmp_path):
    path = tmp_path / "labels.geojson"
    path.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"class": "rock"},'
                    '"geometry": {"type": "Polygon", "coordinates": [[[0,0],[1,0],[1,1],[0,0]]]}}]}')
    with raises_naming(path, "feature 0, properties.class", "crust", "rock"):
        read_labels(path)


def test_labels_bad_geometry(tmp_path):
    path = tmp_path / "labels.geojson"
    path.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"class": "crust"},'
                    '"geometry": {"type": "Point", "coordinates": [0, 0]}}]}')
    with raises_naming(path, "feature 0, geometry.type", "Polygon or MultiPolygon"):
        read_labels(path)


def test_labels_label_points(tmp_path):
    path = tmp_path / "labels.geojson"
    path.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"class": "sediment"},'
                    '"geometry": {"type": "MultiPolygon", "coordinates": [[[[0,0],[2,0],[2,2],[0,2],[0,0]]]]}}]}')
    labels = read_labels(path)
    assert labels.label_points(np.array([1.0, 3.0]), np.array([1.0, 1.0])).tolist() == [2, -2]


def test_samples_duplicate_id(tmp_path):
    path = tmp_path / "samples.csv"
    path.write_text("sample_id,x,y,depth,thickness_mm\nS1,1,2,1400,60\nS1,1,2,1400,61\n")
    with raises_naming(path, r"row 3, column 'sample_id'", "unique"):
        read_samples(path, None)


def test_samples_missing_thickness(tmp_path):
    path = tmp_path / "samples.csv"
    path.write_text("sample_id,x,y,depth\nS1,1,2,1400\n")
    with raises_naming(path, "column 'thickness_mm'", "expected this column"):
        read_samples(path, None)


def test_samples_bad_date(tmp_path):
    path = tmp_path / "samples.csv"
    path.write_text("sample_id,x,y,depth,thickness_mm,collected\nS1,1,2,1400,60,2017-13-45\n")
    with raises_naming(path, r"row 2, column 'collected'", "ISO date"):
        read_samples(path, None)


def test_samples_without_a_final_line_end_drop_their_last_row(tmp_path):
    path = tmp_path / "samples.csv"
    path.write_text("sample_id,x,y,depth,thickness_mm\nS1,1,2,1400,60\nS2,1,2,1400,6")     # 65 cut to 6
    samples = read_samples(path, None)
    assert samples.sample_id == ["S1"] and "row 3: the last row has no line end" in samples.warnings[0]
    path.write_text("sample_id,x,y,depth,thickness_mm\nS1,1,2,1400,6")
    with raises_naming(path, "file", "at least one data row"):
        read_samples(path, None)


def test_samples_lat_lon_need_a_crs(tmp_path):
    path = tmp_path / "samples.csv"
    path.write_text("sample_id,lat,lon,depth,thickness_mm\nS1,31.6,141.0,1400,60\n")
    with raises_naming(path, "'lat', 'lon'", "projected CRS"):
        read_samples(path, None)
    samples = read_samples(path, __import__("pyproj").CRS(CRS))
    assert 400000 < samples.x[0] < 600000
