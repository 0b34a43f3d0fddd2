import numpy as np
import pytest

from crustflow.visual import FEATURES, ZETA9, _kernels, cell_features
from tests import naive


def _compare(x, y, z, r, g, b, min_points=50):
    ds = cell_features(x, y, z, r, g, b, min_points=min_points)
    reference = naive.cell_features(x, y, z, r, g, b, min_points=min_points)
    assert ds.sizes["cell"] == len(reference)
    for c in range(ds.sizes["cell"]):
        key = (int(ds.ix[c]), int(ds.iy[c]))
        expected = reference[key]
        got = np.array([float(ds[name][c]) for name in FEATURES])
        if expected is None:
            assert not bool(ds.valid[c]) and np.isnan(got).all()
        else:
            assert bool(ds.valid[c])
            np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-9, err_msg=str(key))
    return ds


def _colours(rng, n):
    return [rng.integers(0, 256, n).astype(np.uint8) for _ in range(3)]


def test_random_clouds_match_the_numpy_reference():
    rng = np.random.default_rng(1)
    n = 6000
    x = 520000 + rng.uniform(0, 0.5, n)
    y = 3510000 + rng.uniform(0, 0.3, n)
    z = -1450 + 0.2 * x - 0.1 * y + rng.normal(0, 0.003, n) - (0.2 * 520000 - 0.1 * 3510000)
    # and 12 points in a cell of their own, 1 m away: too few for a valid cell
    x, y = np.r_[x, 520001.05 + rng.uniform(0, 0.04, 12)], np.r_[y, 3510000.05 + rng.uniform(0, 0.04, 12)]
    z = np.r_[z, z[:12]]
    ds = _compare(x, y, z, *_colours(rng, n + 12), min_points=50)
    assert int(ds.n_points.sum()) == n + 12
    assert int(ds.valid.sum()) == 15 and int((~ds.valid).sum()) == 1       # the 0.5 x 0.3 m patch is 15 cells
    assert int(ds.n_points.values[~ds.valid.values][0]) == 12


def test_sparse_cells_are_invalid():
    rng = np.random.default_rng(2)
    x = np.r_[rng.uniform(0.0, 0.1, 60), rng.uniform(0.1, 0.2, 49)]
    y = rng.uniform(0.0, 0.1, 109)
    ds = _compare(x, y, rng.normal(0, 0.01, 109), *_colours(rng, 109))
    assert sorted(ds.valid.values.tolist()) == [False, True]


def test_tilted_plane_gives_its_slope():
    rng = np.random.default_rng(3)
    n = 500
    x, y = rng.uniform(0, 0.1, n), rng.uniform(0, 0.1, n)
    z = np.tan(np.radians(30)) * x
    ds = _compare(x, y, z, *_colours(rng, n))
    assert float(ds.slope_deg[0]) == pytest.approx(30.0, abs=1e-6)
    assert float(ds.roughness_mean_m[0]) < 1e-12


@pytest.mark.parametrize("case", ["collinear", "identical", "single_colour", "vertical_wall", "vertical_line"])
def test_degenerate_clouds(case):
    rng = np.random.default_rng(4)
    n = 80
    t = rng.uniform(0, 1, n)
    r, g, b = _colours(rng, n)
    if case == "collinear":
        x, y, z = 0.01 + 0.08 * t, 0.02 + 0.05 * t, -1.0 + 0.03 * t
    elif case == "identical":
        x, y, z = np.full(n, 0.05), np.full(n, 0.05), np.full(n, -3.0)
    elif case == "single_colour":
        x, y, z = rng.uniform(0, 0.1, n), rng.uniform(0, 0.1, n), rng.normal(0, 0.01, n)
        r = g = b = np.full(n, 128, np.uint8)
    elif case == "vertical_line":
        x, y, z = np.full(n, 0.05), np.full(n, 0.05), t
    else:  # a vertical wall: points in the plane x = 0.05
        x, y, z = np.full(n, 0.05), rng.uniform(0, 0.1, n), rng.uniform(0, 0.5, n)
    ds = _compare(x, y, z, r, g, b)
    values = np.array([float(ds[name][0]) for name in FEATURES])
    assert np.isfinite(values).all()
    if case == "single_colour":
        assert float(ds.luminosity_entropy_bits[0]) == 0.0 and float(ds.red_std[0]) == 0.0
    if case in ("vertical_wall", "vertical_line"):
        assert float(ds.slope_deg[0]) == pytest.approx(90.0)
    if case == "identical":
        assert float(ds.slope_deg[0]) == 0.0 and float(ds.roughness_mean_m[0]) == 0.0


def test_dataset_shape_units_and_bad_input():
    rng = np.random.default_rng(5)
    ds = cell_features(rng.uniform(0, 1, 1000), rng.uniform(0, 1, 1000), rng.normal(size=1000), *_colours(rng, 1000))
    assert set(FEATURES) <= set(ds.data_vars) and ds.slope_deg.attrs["units"] == "deg"
    assert np.allclose(ds.x, (ds.ix + 0.5) * 0.1) and len(ZETA9) == 9
    with pytest.raises(Exception, match="uint8"):
        cell_features([0.0], [0.0], [0.0], [1.0], [1.0], [1.0])
    empty = cell_features(np.empty(0), np.empty(0), np.empty(0), *(np.empty(0, np.uint8),) * 3)
    assert empty.sizes["cell"] == 0


def test_negative_coordinates_use_floor():
    ds = cell_features(np.array([-0.05, 0.05]), np.array([-0.01, -0.01]), np.zeros(2),
                       *(np.zeros(2, np.uint8),) * 3, min_points=1)
    assert sorted(ds.ix.values.tolist()) == [-1, 0] and ds.iy.values.tolist() == [-1, -1]


def test_counting_order_is_a_stable_argsort():
    keys = np.random.default_rng(7).integers(0, 50, 2000)
    keys[keys == 13] = 14                                        # an empty key
    order, starts, lengths = _kernels.counting_order(keys, 50)
    assert np.array_equal(order, np.argsort(keys, kind="stable"))
    assert np.array_equal(keys[order][starts], np.unique(keys)) and lengths.sum() == 2000


def test_far_apart_points_take_the_argsort_and_match_the_reference():
    rng = np.random.default_rng(8)
    n = 3000
    x = np.r_[rng.uniform(0.01, 0.29, n), rng.uniform(2000.01, 2000.29, n)]   # a box of 20,000 x 3 cells
    y = np.r_[rng.uniform(0.01, 0.29, n), rng.uniform(0.01, 0.29, n)]
    ds = _compare(x, y, rng.normal(0, 0.01, 2 * n), *_colours(rng, 2 * n))
    assert ds.sizes["cell"] == 18 and ds.valid.all()


def test_cells_kept_are_those_of_all_cells_chosen():
    """``keep`` (a section's own cells): the chosen cells' features and coordinates as computing every cell and
    selecting them, in the chooser's order, with its extra coordinate."""
    rng = np.random.default_rng(7)
    n = 20000
    x, y = rng.uniform(0, 1.2, n), rng.uniform(0, 0.8, n)
    z = 0.1 * x + rng.normal(0, 0.002, n)
    colours = [rng.integers(0, 256, n).astype(np.uint8) for _ in range(3)]
    every = cell_features(x, y, z, *colours)
    chosen = np.flatnonzero(every.x.values < 0.6)[::2]

    def keep(cx, cy):
        np.testing.assert_array_equal(cx, every.x.values)                 # the centres of every cell, in order
        return chosen, {"along_track_m": (10 * cx[chosen], {"units": "m"})}

    kept = cell_features(x, y, z, *colours, keep=keep)
    expected = every.isel(cell=chosen)
    for name in expected.variables:
        np.testing.assert_array_equal(kept[name].values, expected[name].values)
    np.testing.assert_array_equal(kept.along_track_m.values, 10 * expected.x.values)
    assert kept.along_track_m.attrs == {"units": "m"} and "along_track_m" in kept.coords
