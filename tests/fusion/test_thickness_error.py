import numpy as np
import pytest

from crustflow.errors import CrustflowError
from crustflow.fusion.thickness_error import effective_count, mean_thickness_uncertainty, ping_thickness_sigma_mm


def test_parts_add_in_quadrature_and_the_slope_matters_only_on_a_slope():
    t = np.array([70.0, 70.0, np.nan])
    s = ping_thickness_sigma_mm(t, [2.0, 2.0, 2.0], sound_speed_rel_sd=0.061, slope_deg=[0.0, 30.0, 0.0],
                                slope_sigma_deg=2.0)
    assert s["sound_speed"][0] == pytest.approx(70 * 0.061) and s["slope"][0] == 0.0
    assert s["slope"][1] == pytest.approx(70 * np.tan(np.radians(30)) * np.radians(2))
    assert s["total"][1] == pytest.approx(np.sqrt(4 + (70 * 0.061) ** 2 + s["slope"][1] ** 2))
    assert np.isnan(s["total"][2])
    with pytest.raises(CrustflowError, match="slope"):
        ping_thickness_sigma_mm(t, 1.0, sound_speed_rel_sd=0.0, slope_deg=95.0)


def test_picking_averages_out_but_the_sound_speed_does_not():
    rng = np.random.default_rng(0)
    t = 65.0 + rng.normal(0, 10, 5000)
    few = mean_thickness_uncertainty(t[:10], 3.0, sound_speed_rel_sd=0.061)
    many = mean_thickness_uncertainty(t, 3.0, sound_speed_rel_sd=0.061)
    assert many["random_mm"] < few["random_mm"] / 10
    assert many["total_mm"] == pytest.approx(many["systematic_mm"], rel=0.01)
    assert many["relative_pct"] == pytest.approx(6.1, abs=0.05)
    correlated = mean_thickness_uncertainty(t, 3.0, sound_speed_rel_sd=0.0, n_eff=effective_count(5000, 99.5))
    assert correlated["random_mm"] == pytest.approx(3.0 / np.sqrt(25), rel=1e-6)
    assert mean_thickness_uncertainty([np.nan], 1.0, sound_speed_rel_sd=0.061)["n"] == 0
