"""pipeline.contiguous_workers: a stage's batches go to the workers in runs of consecutive batches."""
from types import SimpleNamespace

import numpy as np

from crustflow.pipeline import contiguous_workers


def _store(lengths_s: dict[str, list[float]]):
    def bounds(dive):
        ends = np.cumsum(lengths_s[dive])
        return SimpleNamespace(t_start=ends - np.asarray(lengths_s[dive]), t_end=ends)
    return SimpleNamespace(section_bounds=bounds)


def test_batches_go_in_runs_of_about_the_same_length_of_dive():
    store = _store({"D01": [60.0] * 10, "D02": [60.0] * 5 + [300.0]})
    cut = [("D01", [k]) for k in range(10)] + [("D02", [k]) for k in range(6)]
    places = contiguous_workers(store, cut, ["a", "b"])
    assert places == ["a"] * 10 + ["b"] * 6       # 600 s of dive and 600 s: the long last section counts as 5
    first_change = [i for i in range(1, len(places)) if places[i] != places[i - 1]]
    assert first_change == [10]                    # one run per worker, never dealt out one by one


def test_three_workers_and_one():
    store = _store({"D01": [10.0] * 9})
    cut = [("D01", [3 * j, 3 * j + 1, 3 * j + 2]) for j in range(3)]
    assert contiguous_workers(store, cut, ["a", "b", "c"]) == ["a", "b", "c"]
    assert contiguous_workers(store, cut, ["a"]) == [None, None, None]
