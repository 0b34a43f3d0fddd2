"""A time range of pings read through the decoded ping files that the process keeps (issue #18)."""
import numpy as np

from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore, kept
from tests.builders import build_cruise


def test_a_range_of_pings_read_again_or_across_files_is_what_a_fresh_read_gives_each_file_decoded_once(tmp_path):
    ingest(build_cruise(tmp_path / "incoming"), tmp_path / "store.zarr")
    store = CruiseStore(tmp_path / "store.zarr")
    kept.clear()
    whole = store.pings("D01").load()                             # lazy, on dask: not through the cache
    t = whole.time.values
    assert len(store.entries("D01", "pings")) == 2 and not kept._PINGS
    for lo, hi in [(0, 15), (15, 40), (5, 35), (0, 40), (5, 35)]:            # within, across and again
        part = store.pings("D01", t[lo], t[hi - 1] + 1e-3).load()
        assert set(part.data_vars) == set(whole.data_vars)
        for name in whole.data_vars:
            assert np.array_equal(part[name].values, whole[name].values[lo:hi])
        assert np.array_equal(part.time.values, t[lo:hi])
    assert len(kept._PINGS) == 2 and not kept._TILES                   # each file decoded once
