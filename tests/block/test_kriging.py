import gstools as gs
import numpy as np

from crustflow.block.kriging import OrdinaryKriging, leave_group_out
from crustflow.block.variogram import VariogramModel


def _case(seed=0, n=60):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 50, n), rng.uniform(0, 50, n)
    values = 30 + 10 * np.sin(x / 7) + rng.normal(0, 3, n)
    return x, y, values, VariogramModel("exponential", nugget=9.0, sill=60.0, len_scale_m=8.0, r2=1.0, rmse=0.0)


def test_ordinary_kriging_equals_gstools_with_the_nugget_as_data_error():
    x, y, values, model = _case()
    tx, ty = np.random.default_rng(1).uniform(0, 50, (2, 200))
    est, var = OrdinaryKriging(model, x, y, values).predict(tx, ty)
    reference = gs.krige.Ordinary(gs.Exponential(dim=2, var=51.0, len_scale=8.0, nugget=9.0), (x, y), values,
                                  exact=False, cond_err="nugget")
    ref_est, ref_var = reference((tx, ty), mesh_type="unstructured", return_var=True)
    np.testing.assert_allclose(est, ref_est, rtol=1e-8, atol=1e-8)
    # gstools' variance is that of a new datum (nugget included); crustflow's that of the structured field
    np.testing.assert_allclose(var + model.nugget, ref_var, rtol=1e-6, atol=1e-6)


def test_total_weights_give_the_weighted_sum_of_the_estimates():
    x, y, values, model = _case()
    tx, ty = np.random.default_rng(2).uniform(0, 50, (2, 5000))     # more than one chunk
    w = np.random.default_rng(3).uniform(0, 1, 5000)
    kriging = OrdinaryKriging(model, x, y, values)
    est, _ = kriging.predict(tx, ty)
    assert np.isclose(kriging.total_weights(tx, ty, w) @ kriging.values, w @ est)


def test_leave_group_out_never_uses_the_held_out_group():
    x, y, values, model = _case()
    group = (x > 25).astype(int)
    pred, _ = leave_group_out(model, x, y, values, group)
    changed = values.copy()
    changed[group == 0] += 100.0                 # group 0's own values cannot move its predictions
    pred2, _ = leave_group_out(model, x, y, changed, group)
    np.testing.assert_allclose(pred[group == 0], pred2[group == 0])
    assert not np.allclose(pred[group == 1], pred2[group == 1])


def test_a_linear_drift_reproduces_a_planar_mean_that_ordinary_kriging_flattens():
    rng = np.random.default_rng(4)
    x, y = rng.uniform(0, 40, 80), rng.uniform(0, 10, 80)            # data in a strip; targets beyond it
    values = 50 + 0.8 * x - 1.5 * y
    model = VariogramModel("exponential", nugget=0.01, sill=1.01, len_scale_m=3.0, r2=1.0, rmse=0.0)
    tx, ty = np.array([20.0, 35.0]), np.array([30.0, 40.0])
    truth = 50 + 0.8 * tx - 1.5 * ty
    drift, drift_var = OrdinaryKriging(model, x, y, values, drift="linear").predict(tx, ty)
    plain, _ = OrdinaryKriging(model, x, y, values).predict(tx, ty)
    np.testing.assert_allclose(drift, truth, atol=0.05)
    assert np.all(np.abs(plain - truth) > 10)
    assert np.all(drift_var > 0)
