import numpy as np
import pytest

from crustflow.block.simulation import circulant_fields
from crustflow.block.variogram import VariogramModel, experimental, fit_model, lag_bins, transect_direction_deg


def test_fit_recovers_a_known_model_from_a_simulated_field():
    truth = VariogramModel("exponential", nugget=0.0, sill=50.0, len_scale_m=8.0, r2=1.0, rmse=0.0)
    fields, _ = circulant_fields(truth.structured(), 60, 60, 2.0, 2, np.random.default_rng(2))
    gx, gy = np.meshgrid(np.arange(60) * 2.0, np.arange(60) * 2.0, indexing="ij")
    rng = np.random.default_rng(0)
    nugget = rng.normal(0, 2.0, gx.size)                 # a nugget of 4
    x, y, values = gx.ravel(), gy.ravel(), fields[0].ravel() + nugget
    exp = experimental(x, y, values, lag_bins(2.0, 40.0, 200.0))
    model = fit_model(exp, "exponential")
    assert model.len_scale_m == pytest.approx(8.0, rel=0.5)
    assert model.sill == pytest.approx(54.0, rel=0.35)
    assert model.nugget == pytest.approx(4.0, abs=6.0)
    assert model.r2 > 0.8
    auto = fit_model(exp, "auto")
    assert set(auto.fits) == {"exponential", "spherical"} and auto.name in auto.fits
    assert fit_model(exp, "gaussian").name == "gaussian"


def test_too_few_lag_bins_give_no_model():
    x = np.arange(5.0)
    exp = experimental(x, np.zeros(5), np.sin(x), lag_bins(1.0, 10.0, 5.0))
    assert fit_model(exp) is None


def test_transect_direction_of_parallel_lines():
    along = np.arange(50.0)
    angle = np.radians(60.0)
    x = np.concatenate([along * np.sin(angle) + k * 10 * np.cos(angle) for k in range(3)])
    y = np.concatenate([along * np.cos(angle) - k * 10 * np.sin(angle) for k in range(3)])
    assert transect_direction_deg(x, y, np.repeat(np.arange(3), 50)) == pytest.approx(60.0, abs=0.1)
