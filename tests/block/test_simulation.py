import numpy as np
import pytest

from crustflow.block.kriging import OrdinaryKriging
from crustflow.block.simulation import circulant_fields, conditional_chunks, distribution, simulate_totals
from crustflow.block.support import BlockGrid
from crustflow.block.variogram import VariogramModel

MODEL = VariogramModel("exponential", nugget=4.0, sill=29.0, len_scale_m=6.0, r2=1.0, rmse=0.0)


def test_circulant_fields_have_the_model_covariance():
    structured = MODEL.structured()
    fields, negative = circulant_fields(structured, 40, 30, 2.0, 400, np.random.default_rng(0))
    assert negative < 1e-6
    assert fields.var() == pytest.approx(25.0, rel=0.05)
    for lag in (1, 3, 6):                          # 2, 6 and 12 m along x
        c = np.mean(fields[:, lag:, :] * fields[:, :-lag, :]) - fields.mean() ** 2
        assert c == pytest.approx(float(structured.covariance(2.0 * lag)), abs=0.06 * 25)


def _grid_and_kriging():
    x, y = np.arange(10) * 2.0 + 1.0, np.arange(8) * 2.0 + 1.0
    grid = BlockGrid(x, y, 2.0, np.ones((10, 8)))
    rng = np.random.default_rng(5)
    di, dj = rng.choice(10, 12), rng.choice(8, 12)
    keep = np.unique(di * 8 + dj, return_index=True)[1]
    di, dj = di[keep], dj[keep]
    kriging = OrdinaryKriging(MODEL, x[di], y[dj], rng.normal(20, 5, len(di)))
    return grid, kriging


def test_conditional_realisations_average_to_the_kriged_map_with_the_kriging_variance():
    grid, kriging = _grid_and_kriging()
    ci, cj = np.nonzero(grid.inside)
    chunks = conditional_chunks(kriging, grid, (ci, cj), 3000, seed=1)
    next(chunks)
    _, values = next(chunks)
    est, var = kriging.predict(grid.x[ci], grid.y[cj])
    np.testing.assert_allclose(values.mean(axis=1), est, atol=0.35)
    np.testing.assert_allclose(values.var(axis=1), var, atol=0.12 * MODEL.sill)


def test_totals_are_per_class_sums_and_deterministic_for_a_seed():
    grid, kriging = _grid_and_kriging()
    classes = np.zeros(grid.shape, np.int8)
    classes[5:] = 2
    a = simulate_totals(kriging, grid, classes, 20, seed=3)
    b = simulate_totals(kriging, grid, classes, 20, seed=3)
    np.testing.assert_array_equal(a.total_t, b.total_t)
    np.testing.assert_allclose(a.by_class_t.sum(axis=1), a.total_t)
    assert (a.by_class_t[:, 1] == 0).all()
    d = distribution(a.total_t)
    assert d["p10_t"] <= d["p50_t"] <= d["p90_t"] and d["realisations"] == 20
