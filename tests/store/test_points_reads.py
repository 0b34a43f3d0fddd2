"""A section's points: read from the point tiles this process decoded last, the same as the dive's points cut to
the section's time range; the memory they hold is bounded whatever the dive's length (#18)."""
import numpy as np
import pytest

from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore, kept
from tests.builders import build_cruise


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("points")
    ingest(build_cruise(root / "in"), root / "s.zarr")
    return CruiseStore(root / "s.zarr")


def test_a_time_range_is_the_dive_cut_to_it_and_no_tile_time_axis_is_kept_beyond_the_decoded_tiles(store, monkeypatch):
    kept.clear()
    dive = store.dives()[0]
    whole = store.points(dive).load()
    t = whole.time.values
    assert len(store.entries(dive, "points")) == 3
    for t0, t1 in [(t[0], t[-1] + 1), (np.quantile(t, 0.2), np.quantile(t, 0.7)), (np.quantile(t, 0.5), t[-1])]:
        got = store.points(dive, t0, t1)
        want = whole.isel(point=np.flatnonzero((t >= t0) & (t < t1)))
        for name in whole.data_vars:
            np.testing.assert_array_equal(got[name].values, want[name].values, err_msg=name)
        only = store.points(dive, t0, t1, ["x", "z"])
        assert set(only.data_vars) == {"x", "z"} and np.array_equal(only.z.values, want.z.values)
        arrays = store.point_arrays(dive, t0, t1, ["x", "y", "red", "time"])        # the same, without xarray
        assert set(arrays) == {"x", "y", "red", "time"}
        for name, values in arrays.items():
            np.testing.assert_array_equal(values, want[name].values, err_msg=name)
            assert values.dtype == want[name].dtype
    assert store.point_arrays(dive, t[-1] + 10, t[-1] + 20, ["x"]) is None
    point_parts = {e["part"] for e in store.entries(dive, "points")}
    assert not [k for k in kept._MEMO if k[1] == "time" and k[2] in point_parts]      # nothing per tile for the run
    assert len(kept._TILES) == 3
    monkeypatch.setattr(kept, "TILES_KEPT_BYTES", 1)                                   # bounded: the last tile
    got = store.points(dive, t[0], t[-1] + 1)
    assert len(kept._TILES) == 1 and np.array_equal(got.y.values, whole.y.values)
    assert np.array_equal(store.point_arrays(dive, t[0], t[-1] + 1, ["y"])["y"], whole.y.values)
    assert len(kept._TILES) == 1
