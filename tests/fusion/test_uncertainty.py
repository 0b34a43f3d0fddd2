import numpy as np
import pytest

import crustflow
from crustflow.errors import CrustflowError
from crustflow.fusion.uncertainty import samples_needed


def test_thesis_table_4_3_check_figures():
    rows = crustflow.error_budget(12510, 52.0, 69.6)
    assert rows["mass_kg_m2"]["value"] == pytest.approx(69.5, abs=0.1)        # thesis prints 69.6 (rounded inputs)
    assert rows["mass_kg_m2"]["uncertainty"] == pytest.approx(12.5, abs=0.05)
    assert rows["mass_kg_m2"]["relative_pct"] == pytest.approx(18.0)
    assert rows["total_t"]["value"] == pytest.approx(870, abs=1)
    assert rows["total_t"]["uncertainty"] == pytest.approx(237, abs=1)
    assert rows["area_m2"]["uncertainty"] == pytest.approx(1147, abs=1)          # thesis: +-1150
    assert rows["cover_pct"]["uncertainty"] == pytest.approx(5.2)
    assert rows["thickness_mm"]["uncertainty"] == pytest.approx(4.25, abs=0.01)


def test_root_sum_square_is_smaller_than_linear():
    linear = crustflow.error_budget(12510, 52.0, 69.6)
    rss = crustflow.error_budget(12510, 52.0, 69.6, combine="rss")
    assert rss["mass_kg_m2"]["relative_pct"] == pytest.approx(np.sqrt(6.1 ** 2 + 10 ** 2 + 1.9 ** 2))
    assert rss["total_t"]["uncertainty"] < linear["total_t"]["uncertainty"]
    assert rss["total_t"]["value"] == linear["total_t"]["value"]


def test_sample_column_of_table_4_3():
    rng = np.random.default_rng(0)
    t = rng.normal(0, 1, 7)
    t = 63.3 + 29.5 * (t - t.mean()) / t.std(ddof=1)          # seven samples: mean 63.3 mm, sd 29.5 mm
    s = crustflow.sample_estimate(t, 52.0, 12510)
    assert s["statistical_error_pct"] == pytest.approx(37.8, abs=0.05)
    assert s["thickness_mean_uncertainty_mm"] == pytest.approx(23.9, abs=0.05)
    assert s["thickness_sd_uncertainty_mm"] == pytest.approx(11.2, abs=0.06)   # 11.15, printed as 11.2
    assert s["mass_kg_m2"] == pytest.approx(63.2, abs=0.05) and s["mass_uncertainty_kg_m2"] == pytest.approx(31.4, abs=0.1)
    assert s["mass_relative_pct"] == pytest.approx(49.7, abs=0.05) and s["total_relative_pct"] == pytest.approx(58.9, abs=0.05)
    assert s["total_t"] == pytest.approx(791, abs=1) and s["total_uncertainty_t"] == pytest.approx(466, abs=1)
    assert s["samples_needed"] == 269


def test_samples_needed_is_the_smallest_n():
    for target in (6.1, 10.0, 37.8, 50.0):
        n = samples_needed(target)
        assert 100 / np.sqrt(n) < target
        assert n > 1 and 100 / np.sqrt(n - 1) >= target           # n - 1 samples would not do


def test_bad_arguments():
    with pytest.raises(CrustflowError, match="unknown key"):
        crustflow.error_budget(1, 1, 1, errors={"speed_pct": 3})
    with pytest.raises(CrustflowError, match="thickness_mm"):
        crustflow.error_budget(1, 1, np.nan)
    with pytest.raises(CrustflowError, match="at least 2"):
        crustflow.sample_estimate([60.0], 50, 100)


def test_simulated_sampling_narrows_with_more_points():
    from crustflow.fusion.estimates import simulated_sampling

    rng = np.random.default_rng(1)
    series = [rng.gamma(2.0, 30.0, 4000), rng.gamma(3.0, 20.0, 3000)]
    rows = simulated_sampling(series, ks=(6, 50, 500), repeats=50, seed=3)
    assert [r["k"] for r in rows] == [6, 50, 500]
    sds = [r["sd_kg_m2"] for r in rows]
    assert sds[0] > sds[1] > sds[2] > 0
    truth = np.mean([np.mean(s) for s in series])                 # equal shares from each transect
    assert abs(rows[-1]["mean_kg_m2"] - truth) < 3 * sds[-1] / np.sqrt(50) + 1.0
    assert simulated_sampling(series, ks=(10,), seed=3) == simulated_sampling(series, ks=(10,), seed=3)
