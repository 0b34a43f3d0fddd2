"""Issue #15: no traceback reaches the user. Every reader, given random bytes, truncations, byte flips or
(for the structured formats) values of the wrong type, returns a result or raises a crustflow error."""
import json
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crustflow.errors import CrustflowError
from crustflow.io.labels import parse_labels, read_labels
from crustflow.io.meta import read_cruise_toml, read_dive_toml
from crustflow.io.nav import read_nav
from crustflow.io.pings import read_pings
from crustflow.io.points import read_las, read_ply
from crustflow.io.samples import read_samples
from crustflow.io.writers import (write_cruise_toml, write_dive_toml, write_labels, write_las, write_nav_csv,
                                  write_pings_nc, write_ply, write_samples_csv)
from tests.builders import CRS, X0, Y0, make_nav, make_pings, make_tile, square

pytestmark = pytest.mark.timeout(180)     # a reader that hangs on damaged bytes fails here, not at the suite's 600 s
FUZZ = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                         HealthCheck.too_slow])


def _valid_files(root):
    from crustflow.io.labels import Labels

    nav = make_nav(20)
    files = {}
    write_nav_csv(root / "nav.csv", nav)
    write_samples_csv(root / "samples.csv", ["S1", "S2"], [X0, X0 + 1], [Y0, Y0], [1450, 1451], [60.0, 70.0])
    write_dive_toml(root / "dive.toml", "D01", "C01", crs=CRS)
    write_cruise_toml(root / "cruise.toml", "C01", CRS, {"section_length_m": 8.0})
    write_labels(root / "labels.geojson", Labels([[square(X0, Y0, 2)]], np.array([0], np.int8)))
    tile = make_tile(nav, nav.time[0], nav.time[-1], 200)
    write_ply(root / "tile.ply", tile)
    write_las(root / "tile.las", tile)
    write_pings_nc(root / "pings.nc", make_pings(nav.time[0], n=4), compression=None)
    for name in ("nav.csv", "samples.csv", "dive.toml", "cruise.toml", "labels.geojson", "tile.ply", "tile.las", "pings.nc"):
        files[name] = (root / name).read_bytes()
    return files


READERS = {
    "nav.csv": lambda p: read_nav(p, CRS),
    "samples.csv": lambda p: read_samples(p, CRS),
    "dive.toml": lambda p: read_dive_toml(p),
    "cruise.toml": lambda p: read_cruise_toml(p, folder_name="C01"),
    "labels.geojson": read_labels,
    "tile.ply": read_ply,
    "tile.las": read_las,
    "pings.nc": read_pings,
}


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    return _valid_files(tmp_path_factory.mktemp("fuzz"))


def _mutate(data: bytes, draw) -> bytes:
    how = draw(st.sampled_from(["truncate", "flip", "random", "splice"]))
    if how == "truncate":
        return data[:draw(st.integers(0, max(0, len(data) - 1)))]
    if how == "flip":
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(out) - 1))
            out[i] = draw(st.integers(0, 255))
        return bytes(out)
    if how == "random":
        return draw(st.binary(max_size=2048))
    i = draw(st.integers(0, len(data)))
    return data[:i] + draw(st.binary(min_size=1, max_size=64)) + data[i:]


def _check(reader, path):
    try:
        reader(path)
    except CrustflowError:
        pass


@pytest.mark.parametrize("name", list(READERS))
@FUZZ
@given(data=st.data())
def test_reader_survives_damaged_bytes(valid, tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(_mutate(valid[name], data.draw))
    _check(READERS[name], path)


JSON_VALUES = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                           max_leaves=12)


def _swap(doc, draw):
    """Replace one value somewhere in a JSON-like document by a value of any type."""
    if isinstance(doc, dict) and doc and draw(st.booleans()):
        key = draw(st.sampled_from(sorted(doc)))
        return {**doc, key: _swap(doc[key], draw)}
    if isinstance(doc, list) and doc and draw(st.booleans()):
        i = draw(st.integers(0, len(doc) - 1))
        return doc[:i] + [_swap(doc[i], draw)] + doc[i + 1:]
    return draw(JSON_VALUES)


@FUZZ
@given(data=st.data())
def test_labels_with_values_of_the_wrong_type(valid, data):
    doc = _swap(json.loads(valid["labels.geojson"]), data.draw)
    try:
        parse_labels(doc, "labels.geojson")
    except CrustflowError:
        pass


def _toml_value(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not np.isfinite(value):
        return "nan" if np.isnan(value) else ("inf" if value > 0 else "-inf")
    return json.dumps(value)


def _toml(doc: dict) -> str:
    return "\n".join(f"[{name}]\n" + "\n".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in table.items())
                     if isinstance(table, dict) else f"{json.dumps(name)} = {_toml_value(table)}"
                     for name, table in doc.items()) + "\n"


TOML_VALUES = st.recursive(st.booleans() | st.integers(-10**6, 10**6) | st.floats() | st.text(max_size=8),
                           lambda inner: st.lists(inner, max_size=3), max_leaves=6)


@pytest.mark.parametrize("name", ["dive.toml", "cruise.toml"])
@FUZZ
@given(data=st.data())
def test_toml_with_values_of_the_wrong_type(valid, tmp_path, name, data):
    doc = tomllib.loads(valid[name].decode())
    table = data.draw(st.sampled_from(sorted(doc)))
    key = data.draw(st.sampled_from(sorted(doc[table])))
    doc[table][key] = data.draw(TOML_VALUES)
    path = tmp_path / name
    path.write_text(_toml(doc))
    _check(READERS[name], path)


@pytest.mark.parametrize("name", ["nav.csv", "samples.csv"])
@FUZZ
@given(data=st.data())
def test_csv_with_cells_of_the_wrong_type(valid, tmp_path, name, data):
    lines = valid[name].decode().splitlines()
    row = data.draw(st.integers(0, len(lines) - 1))
    cells = lines[row].split(",")
    col = data.draw(st.integers(0, len(cells) - 1))
    cells[col] = data.draw(st.text(alphabet=st.characters(blacklist_categories=["Cs"]), max_size=12))
    lines[row] = ",".join(cells)
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    _check(READERS[name], path)
