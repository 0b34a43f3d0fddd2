import numpy as np
import pytest

import crustflow
from crustflow.fusion.variability import sample_mass_variability, variability_column
from crustflow.fusion.windows import window_positions


def test_thesis_table_4_3_variability_column():
    budget = crustflow.error_budget(12510, 52.0, 69.6)
    v = variability_column(39.0, 18.7, 59.7, budget)
    assert v["cover_pct"]["uncertainty"] == pytest.approx(3.90)
    assert v["thickness_mm"]["uncertainty"] == pytest.approx(1.14, abs=0.005)
    assert v["mass_kg_m2"]["uncertainty"] == pytest.approx(10.7, abs=0.05)


def test_thesis_sample_mass_variability():
    s = sample_mass_variability(29.5, 39.0, 7, density_kg_m3=1920, thickness_error_pct=6.1, density_error_pct=1.9)
    assert s["value_kg_m2"] == pytest.approx(22.1, abs=0.05)
    assert s["uncertainty_kg_m2"] == pytest.approx(10.1, abs=0.05)


def test_window_centres():
    t = np.array([np.nan, 60.0, np.nan, 70.0])
    assert window_positions(t, "pings").all()
    np.testing.assert_array_equal(window_positions(t, "thickness_pings"), [False, True, False, True])
    with pytest.raises(crustflow.errors.CrustflowError, match="window_centres"):
        window_positions(t, "cells")
