import numpy as np
import pytest
import xarray as xr

from crustflow.block.support import block_grid, polygon_fraction, upscale_maps
from crustflow.errors import CrustflowError


def _maps(x0, y0, nx, ny, mass, cover, thickness, crust):
    x = x0 + (np.arange(nx) + 0.5) * 0.5
    y = y0 + (np.arange(ny) + 0.5) * 0.5
    full = lambda v: np.broadcast_to(np.asarray(v, float), (nx, ny)).copy()  # noqa: E731
    return xr.Dataset({"mass_kg_m2": (("x", "y"), full(mass)), "cover_pct": (("x", "y"), full(cover)),
                       "thickness_mm": (("x", "y"), full(thickness)), "crust_cells": (("x", "y"), full(crust))},
                      coords={"x": x, "y": y})


def test_block_datum_is_the_mean_of_its_surveyed_map_cells_at_the_cell_centre():
    # a 5 m cell [0, 5) x [0, 5): a 1.5 m strip of 0.5 m cells (30 of 100), mass 10 in its west half, 40 east
    strip = _maps(0.0, 0.0, 10, 3, 0.0, 50.0, 70.0, 25)
    strip["mass_kg_m2"][:5] = 10.0
    strip["mass_kg_m2"][5:] = 40.0
    data = upscale_maps({"A": strip}, 5.0, min_support_pct=10)
    assert len(data) == 1
    assert data.x[0] == 2.5 and data.y[0] == 2.5
    assert data.values["mass_kg_m2"][0] == pytest.approx(25.0)
    assert data.support_pct[0] == pytest.approx(30.0)
    assert data.values["thickness_mm"][0] == pytest.approx(70.0)


def test_cells_below_the_support_threshold_are_not_data():
    corner = _maps(0.0, 0.0, 2, 2, 5.0, 50.0, 70.0, 25)           # 4 of 100 map cells: 4 %
    assert len(upscale_maps({"A": corner}, 5.0, min_support_pct=10)) == 0
    assert len(upscale_maps({"A": corner}, 5.0, min_support_pct=4)) == 1


def test_crossing_dives_are_averaged_and_thickness_is_weighted_by_crust_cells():
    a = _maps(0.0, 0.0, 10, 10, 20.0, 40.0, 60.0, 25)
    b = _maps(0.0, 0.0, 10, 10, 40.0, 60.0, 90.0, 5)
    data = upscale_maps({"A": a, "B": b}, 5.0)
    assert data.values["mass_kg_m2"][0] == pytest.approx(30.0)
    assert data.values["cover_pct"][0] == pytest.approx(50.0)
    assert data.values["thickness_mm"][0] == pytest.approx((60 * 25 + 90 * 5) / 30)


def test_block_cell_must_be_a_multiple_of_the_map_cell():
    with pytest.raises(CrustflowError, match="multiple"):
        upscale_maps({"A": _maps(0, 0, 2, 2, 1, 1, 1, 1)}, 1.2)


def test_polygon_fraction_counts_the_share_of_each_cell_inside():
    ring = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 2.5], [0.0, 2.5], [0.0, 0.0]])   # half of the 5 m row
    fraction = polygon_fraction([ring], np.array([2.5, 7.5]), np.array([2.5, 7.5]), 5.0)
    np.testing.assert_allclose(fraction, [[0.5, 0.0], [0.5, 0.0]])
    grid = block_grid([ring], 5.0, extra_xy=np.array([[22.0, 1.0]]))
    assert grid.x[0] == 2.5 and grid.x[-1] == 22.5 and grid.fraction.sum() == pytest.approx(1.0)
