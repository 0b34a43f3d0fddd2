"""The packed layout of section results (#18): the Dataset a stage wrote is the Dataset it reads back, the
same as through the previous layout (one zarr array per variable, written by xarray), which is still read."""
import json

import numpy as np
import pytest
import xarray as xr
import zarr

from crustflow.store import CruiseStore, layout
from crustflow.store import packed

DIVE = "T01-D01"


def _result(n: int, seed: int = 0, *, times_decoded: bool = False) -> xr.Dataset:
    """A section result with every dtype the stages write: float64 with NaN, float32, int64, int8 flags, bool,
    a 2-D variable with its own dimensions, an index coordinate, non-index coordinates and a time axis."""
    rng = np.random.default_rng(seed)
    thickness = rng.normal(60, 10, n)
    thickness[::3] = np.nan
    time = 1.5e9 + np.arange(n) * 0.05 + seed
    ds = xr.Dataset(
        {"thickness_mm": ("ping", thickness, {"units": "mm", "long_name": "crust thickness"}),
         "quality": ("ping", rng.random(n).astype(np.float32)),
         "n_points": ("ping", rng.integers(0, 1 << 40, n)),
         "footprint_class": ("ping", rng.integers(-1, 3, n).astype(np.int8),
                             {"flag_values": [-1, 0, 1, 2], "flag_meanings": "unknown crust nodules sediment"}),
         "dropped": ("ping", rng.random(n) > 0.5),
         "probability": (("ping", "class"), rng.random((n, 3)))},
        coords={"time": ("ping", time), "x": ("ping", rng.normal(0, 5, n), {"units": "m"}),
                "class": ("class", np.array([0, 1, 2], np.int8), {"flag_meanings": "crust nodules sediment"})},
        attrs={"dive": DIVE, "picker": "stacked", "v_res_m": np.float64(0.0014), "min_points": np.int64(50),
               "config_hash": "abc", "config": {"cell_size_m": 0.1, "section_halo_m": 3.0}, "shape": (2, 3)})
    if times_decoded:        # as the fusion stage's windows carry the pings' time (read with decoded times)
        ds = xr.decode_cf(ds.assign_coords(time=ds.time.assign_attrs(units="seconds since 1970-01-01T00:00:00Z")))
    return ds


def assert_same(a: xr.Dataset, b: xr.Dataset) -> None:
    """Equal names, coordinates, dimensions, dtypes, attributes and values (NaN equal to NaN)."""
    assert set(a.variables) == set(b.variables) and set(a.coords) == set(b.coords)
    assert a.attrs == b.attrs
    for name in a.variables:
        va, vb = a[name].variable, b[name].variable
        assert (va.dims, va.dtype, va.attrs) == (vb.dims, vb.dtype, vb.attrs), name
        assert np.array_equal(va.values, vb.values, equal_nan=va.dtype.kind in "fcmM"), name


@pytest.fixture
def store(tmp_path):
    return CruiseStore.create(tmp_path / "s.zarr")


def _both(store, ds, stage="acoustic", section=3, what="pings"):
    """``ds`` written in the packed layout (dive DIVE) and in the previous one (dive OLD, xarray's writer)."""
    if what is None:
        store.write_section_result(ds, DIVE, stage, section)
    else:
        store.write_section_results(DIVE, stage, section, {what: ds})
    store.write_result(ds, layout.result("OLD", stage, section, what))


@pytest.mark.parametrize("n", [40, 1, 0])
@pytest.mark.parametrize("times_decoded", [False, True])
def test_a_packed_result_reads_back_as_the_previous_layout_did(store, n, times_decoded):
    ds = _result(n, times_decoded=times_decoded)
    _both(store, ds)
    assert_same(store.open_section_result(DIVE, "acoustic", 3, "pings"),
                store.open_section_result("OLD", "acoustic", 3, "pings"))
    assert store.open_section_result(DIVE, "acoustic", 3, "pings").time.dtype == np.float64     # decode_times=False
    for names in (["thickness_mm", "footprint_class"], ["probability"], ["quality"]):
        new = store.section_result(DIVE, "acoustic", 3, names, what="pings")
        assert_same(new, store.section_result("OLD", "acoustic", 3, names, what="pings"))
        assert np.issubdtype(new.time.dtype, np.datetime64)                # times decoded, as xarray does
    got = store.open_section_result(DIVE, "acoustic", 3, "pings")
    assert got.attrs["config_values"] == json.dumps(ds.attrs["config"]) and got.attrs["v_res_m"] == 0.0014
    assert np.isnan(got.thickness_mm.values[::3]).all() and got.n_points.values.tolist() == ds.n_points.values.tolist()


def test_a_group_holds_one_array_per_dimensions_and_dtype_and_plain_xarray_opens_it(store):
    _both(store, _result(25))
    group = zarr.open_group(str(store.path / layout.result(DIVE, "acoustic", 3, "pings")), mode="r")
    assert sorted(group.array_keys()) == ["b1_ping", "f4_ping", "f8_ping", "f8_ping_class", "i1_class", "i1_ping",
                                          "i8_ping"]
    assert group["f8_ping"].attrs["fields"] == ["thickness_mm", "time", "x"]
    assert group["f8_ping"].metadata.dimension_names == ("f8_ping_field", "ping")
    for name in group.array_keys():                      # the arrays we encode are what zarr reads
        ours, dims = packed.read_array(store.path / layout.result(DIVE, "acoustic", 3, "pings") / name)
        assert np.array_equal(group[name][...], ours, equal_nan=ours.dtype.kind == "f"), name
        assert group[name].dtype == ours.dtype and tuple(dims) == group[name].metadata.dimension_names
    plain = xr.open_zarr(str(store.path), group=layout.result(DIVE, "acoustic", 3, "pings"), consolidated=False)
    np.testing.assert_array_equal(plain.f8_ping.values[0], _result(25).thickness_mm.values)
    with pytest.raises(KeyError, match="no variable"):
        store.section_result(DIVE, "acoustic", 3, ["nope"], what="pings")


def test_results_of_sections_are_joined_as_xarray_joins_them(store):
    for k in range(3):
        _both(store, _result(10 + k, seed=k), section=k)
    joined = store.section_results(DIVE, "acoustic", [0, 1, 2], "ping", "pings")
    assert joined.sizes["ping"] == 33 and joined.sizes["class"] == 3
    assert_same(joined, xr.concat([store.open_section_result("OLD", "acoustic", k, "pings") for k in range(3)],
                                  dim="ping", combine_attrs="drop_conflicts"))
    assert_same(joined, store.section_results("OLD", "acoustic", [0, 1, 2], "ping", "pings"))
    names, keys = ["thickness_mm", "quality"], {"0": "k0", "1": "k1", "2": "k2"}
    halo = store.section_results(DIVE, "acoustic", [0, 1, 2], "ping", "pings", names, keys=keys,
                                 decode_times=True, combine_attrs="override")      # as the fusion stage reads it
    assert_same(halo, xr.concat([store.section_result("OLD", "acoustic", k, names, what="pings") for k in range(3)],
                                dim="ping"))
    assert np.issubdtype(halo.time.dtype, np.datetime64) and set(halo.data_vars) == set(names)
    # one section in the previous layout among packed ones (a store processed again in part): joined by xarray
    store.write_result(_result(11, seed=1), layout.result(DIVE, "acoustic", 1, "pings"))
    assert_same(store.section_results(DIVE, "acoustic", [0, 1, 2], "ping", "pings"), joined)


def test_a_failed_write_leaves_the_previous_group_and_nothing_else(store, monkeypatch):
    store.write_section_result(_result(12), DIVE, "visual", 0)
    before = store.open_section_result(DIVE, "visual", 0)
    calls, write_bytes = [], type(store.path).write_bytes

    def failing(self, data):
        calls.append(self)
        if len(calls) > 2:
            raise OSError("disk full")
        return write_bytes(self, data)

    monkeypatch.setattr(type(store.path), "write_bytes", failing)
    with pytest.raises(OSError, match="disk full"):
        store.write_section_result(_result(30, seed=5), DIVE, "visual", 0)
    monkeypatch.undo()
    assert len(calls) == 3
    assert_same(store.open_section_result(DIVE, "visual", 0), before)
    assert list(layout.scratch(store.path).iterdir()) == []                # the temporary folder is gone
    (layout.scratch(store.path) / ".s00001.x.tmp").mkdir()                  # as a kill would leave it
    store.prepare_results([DIVE])
    assert not layout.scratch(store.path).exists()


def test_a_section_of_parts_is_written_whole_and_zarr_opens_it(store):
    cells, windows = _result(9, seed=1), _result(4, seed=2)
    store.write_section_results(DIVE, "fusion", 5, {"cells": cells, "windows": windows})
    section = zarr.open_group(str(store.path / layout.result(DIVE, "fusion", 5)), mode="r")
    assert sorted(section.group_keys()) == ["cells", "windows"] and dict(section.attrs) == {}
    for what, ds in (("cells", cells), ("windows", windows)):       # as xarray's writer gives them back
        store.write_result(ds, layout.result("OLD", "fusion", 5, what))
        assert_same(store.open_section_result(DIVE, "fusion", 5, what), store.open_section_result("OLD", "fusion", 5, what))
    store.write_section_results(DIVE, "fusion", 5, {"cells": windows})        # replaced whole: no windows left
    assert sorted(p.name for p in (store.path / layout.result(DIVE, "fusion", 5)).iterdir()) == ["cells", "zarr.json"]
    assert_same(store.open_section_result(DIVE, "fusion", 5, "cells"), store.open_section_result("OLD", "fusion", 5, "windows"))
    assert list(layout.scratch(store.path).iterdir()) == []


def test_the_packed_table_names_every_variable_once():
    arrays, attrs = packed.pack(_result(5))
    table = attrs[packed.ATTR]["variables"]
    assert [row[0] for row in table] == list(_result(5).variables)
    assert {(row[1], row[2]) for row in table} == {(a, i) for a, (_, _, fields) in arrays.items()
                                                   for i in range(len(fields))}


def test_the_sections_of_a_frame_write_its_frames_once(store):
    from crustflow.stages.acoustic import open_section_pings

    frames = xr.Dataset({"spatial": (("depth", "trace"), np.arange(12, dtype=np.float32).reshape(3, 4))},
                        coords={"depth_m": ("depth", np.arange(3.0))})
    written = layout.frame(DIVE, 2)
    store.write_frame(frames, DIVE, 2, "key-a")
    stamp = (store.path / written / "zarr.json").stat().st_mtime_ns
    store.write_frame(frames * 2, DIVE, 2, "key-a")                       # a second section of the same frame
    assert (store.path / written / "zarr.json").stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(store.open_frame(DIVE, 2).spatial.values, frames.spatial.values)
    store.write_frame(frames * 2, DIVE, 2, "key-b")                       # computed from other inputs: replaced
    assert store.group_attrs(written)["frame_key"] == "key-b"
    store.write_section_results(DIVE, "acoustic", 7, {"pings": _result(4).assign_attrs(frame=2)})
    np.testing.assert_array_equal(open_section_pings(store, DIVE, 7, "frames").spatial.values, 2 * frames.spatial.values)
    # a store of the previous layout: each section kept its own frames
    store.write_result(_result(4), layout.result("OLD", "acoustic", 7, "pings"))
    store.write_result(frames, layout.result("OLD", "acoustic", 7, "frames"))
    np.testing.assert_array_equal(open_section_pings(store, "OLD", 7, "frames").spatial.values, frames.spatial.values)
