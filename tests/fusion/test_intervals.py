import numpy as np
import pytest

from crustflow.config import Config
from crustflow.fusion.intervals import Transect, cruise_intervals
from tests.fusion.test_bootstrap import _ou


def _transects(rng):
    out = []
    for k in range(2):
        x = np.arange(3000) * 0.02                     # 60 m at 2 cm per ping
        mass = np.clip(_ou(rng, 3000, 0.02, 2.0, mean=50, sd=25), 0, None)
        t = np.where(mass > 20, 65 + rng.normal(0, 5, 3000), np.nan)
        out.append(Transect(x, np.full(3000, 10.0 * k), mass, t))
    return out


def test_cruise_intervals_hold_the_total_and_widen_with_the_correction():
    rng = np.random.default_rng(0)
    transects = _transects(rng)
    config = Config(bootstrap_resamples=500, cover_draws=500)
    confusion = [[950, 30, 20], [40, 50, 10], [60, 10, 830]]
    out = cruise_intervals(transects, 100.0, 60.0, confusion, config)
    total = np.nanmean(np.concatenate([t.mass_kg_m2 for t in transects])) * 100 / 1000
    boot = out["bootstrap"]
    assert boot["total_t"] == pytest.approx(total)
    assert boot["interval_t"][0] < total < boot["interval_t"][1]
    assert boot["correlation"]["fitted"] and boot["block_m"] >= config.bootstrap_min_block_m
    assert out["cover_corrected"]["corrected_pct"] < 60.0 and "factor_draws" not in out["cover_corrected"]
    corrected = out["total_corrected"]
    assert corrected["total_t"] == pytest.approx(total * out["cover_corrected"]["factor"])
    assert out["thickness_error"]["n_eff"] < out["thickness_error"]["n"]
    assert out["thickness_error"]["relative_pct"] >= 100 * 179 / 2932 - 1e-9


def test_without_a_confusion_matrix_nothing_is_corrected():
    rng = np.random.default_rng(1)
    out = cruise_intervals(_transects(rng), 100.0, 60.0, None, Config(bootstrap_resamples=200))
    assert out["cover_corrected"]["correctable"] is False and "total_corrected" not in out


def test_a_cruise_without_a_valid_window_still_gets_its_blocks():
    from crustflow.fusion.defensible import defensible_estimates
    from crustflow.fusion.uncertainty import error_budget

    x = np.arange(100) * 0.02
    t = [Transect(x, np.zeros(100), np.full(100, np.nan), np.full(100, np.nan))]
    nan = float("nan")
    summary = {"budget_linear": error_budget(1.0, 0.0, 0.0), "budget_rss": error_budget(1.0, 0.0, 0.0, combine="rss"),
               "area_m2": {"mean": 1.0}, "cover_pct": {"mean": nan, "sd": nan}, "thickness_mm": {"mean": nan, "sd": None},
               "mass_kg_m2": {"mean": nan, "sd": nan, "uncertainty": nan}, "mass_t": {"value": nan, "uncertainty": nan},
               "transects": [{"total_t": nan}]}
    samples = {"sample_id": ["S1"], "x": np.array([0.5]), "y": np.array([0.1]), "thickness_mm": np.array([60.0])}
    out = defensible_estimates(summary, t, [[9, 1, 0], [1, 9, 0], [0, 0, 0]], samples, Config(bootstrap_resamples=200))
    assert "note" in out["bootstrap"] and out["mass_t"]["interval_90_bootstrap"] is None
    assert out["samples"][0]["verdict"] == "too few pings" and out["sample_bias"]["n"] == 0
    assert out["cover_corrected"]["correctable"] is False
