"""The window series of a transect: windows whose crust has no thickness, and cells without a sigma (session 10)."""
import numpy as np
import xarray as xr

from crustflow.fusion.estimates import _sigma_unknown, fill_unknown_mass


def test_a_window_of_unknown_crust_takes_its_cover_times_the_transects_mass_per_cover():
    mass = np.array([96.0, 0.0, np.nan, np.nan, 48.0, np.nan])
    cover = np.array([80.0, 0.0, 90.0, 0.0, 40.0, np.nan])      # sediment (0) and a window outside the cells (NaN)
    filled, n = fill_unknown_mass(mass, cover)
    per_cover = (96.0 + 48.0) / (80.0 + 40.0)                   # 1.2 kg/m2 per point of cover
    assert n == 1 and filled[2] == 90.0 * per_cover
    assert filled[1] == 0.0 and np.isnan(filled[3]) and np.isnan(filled[5])     # no crust there: nothing to give
    np.testing.assert_array_equal(filled[[0, 4]], mass[[0, 4]])
    nothing, n = fill_unknown_mass(np.array([np.nan, 0.0]), np.array([50.0, 0.0]))  # no window measured: stays unknown
    assert n == 0 and np.isnan(nothing[0])


def test_crust_cells_with_a_thickness_but_no_sigma_are_counted():
    cells = xr.Dataset({"class_code": ("cell", np.array([0, 0, 0, 2, 0])),
                        "thickness_mm": ("cell", np.array([80.0, 81.0, np.nan, 0.0, 79.0])),
                        "thickness_sigma_mm": ("cell", np.array([3.0, np.nan, np.nan, 0.0, np.nan]))})
    assert _sigma_unknown(cells) == 2
    assert _sigma_unknown(cells.drop_vars("thickness_sigma_mm")) is None


def test_the_mass_map_counts_crust_of_unknown_thickness_as_the_summary_does():
    from crustflow.config import Config
    from crustflow.fusion.estimates import dive_maps

    ix, iy = np.meshgrid(np.arange(10), np.arange(5), indexing="ij")          # two 0.5 m map cells along x
    ix, iy = ix.ravel(), iy.ravel()
    n = len(ix)
    known = ix < 5
    cells = xr.Dataset({"ix": ("cell", ix), "iy": ("cell", iy), "class_code": ("cell", np.zeros(n, int)),
                        "cover_pct": ("cell", np.full(n, 80.0)),
                        "mass_kg_m2": ("cell", np.where(known, 120.0, np.nan)),
                        "thickness_mm": ("cell", np.where(known, 78.0, np.nan)),
                        "thickness_sigma_mm": ("cell", np.where(known, 3.0, np.nan))})
    maps = dive_maps(cells, Config())
    mass = maps.mass_kg_m2.values.ravel()
    assert mass.tolist() == [120.0, 120.0]                      # 80 % cover x 1.5 kg/m2 per point of cover
    assert maps.mass_filled_cells.values.ravel().tolist() == [0, 25]
    assert np.isnan(maps.thickness_mm.values.ravel()[1])         # the thickness map does not make one up
