import numpy as np
import pytest

from crustflow.errors import CrustflowError
from crustflow.fusion.bootstrap import (along_track_m, block_bootstrap_total, block_index, block_length_m,
                                        correlation_length, thin_series)


def _ou(rng, n, step_m, scale_m, mean=50.0, sd=20.0):
    """An exponentially correlated series (Ornstein-Uhlenbeck sampled every step_m)."""
    a = np.exp(-step_m / scale_m)
    e = rng.normal(0, sd * np.sqrt(1 - a * a), n)
    z = np.empty(n)
    z[0] = rng.normal(0, sd)
    for i in range(1, n):
        z[i] = a * z[i - 1] + e[i]
    return mean + z


def test_along_track_distance_and_blocks():
    s = along_track_m([0, 3, np.nan, 3, 6], [0, 4, np.nan, 8, 8])
    np.testing.assert_allclose(s, [0, 5, 5, 9, 12])
    np.testing.assert_array_equal(block_index(s, 5.0), [0, 1, 1, 1, 2])
    t = np.arange(2000) * 0.005                                  # a zigzag of +-0.25 m across a straight track
    zig = along_track_m(t, 0.25 * np.sin(2 * np.pi * t / 0.7), smooth=281)
    assert zig[-1] == pytest.approx(t[-1], rel=0.05) and along_track_m(t, 0.25 * np.sin(2 * np.pi * t / 0.7))[-1] > 1.5 * t[-1]
    np.testing.assert_allclose(thin_series([0, 0.05, 0.1, 0.35], [1, 3, np.nan, 7], 0.1), [2, np.nan, np.nan, 7])


def test_correlation_length_is_recovered_from_the_semivariogram():
    rng = np.random.default_rng(0)
    s = [np.arange(4000) * 0.1 for _ in range(3)]
    z = [_ou(rng, 4000, 0.1, 4.0) for _ in range(3)]
    fit = correlation_length(s, z, step_m=0.1, max_lag_m=40.0)
    assert fit["fitted"] and 2.5 < fit["len_scale_m"] < 6.0
    assert 2 * fit["len_scale_m"] < fit["practical_range_m"] < 4 * fit["len_scale_m"]      # exponential: 3 scales
    assert block_length_m(fit, factor=1.0, minimum_m=2.0, longest_m=400) == pytest.approx(fit["practical_range_m"])
    assert block_length_m({"practical_range_m": float("nan")}, factor=1, minimum_m=2, longest_m=40) == 40


def _coverage(block_m, reps=80, len_scale_m=3.0):
    rng = np.random.default_rng(1)
    inside = []
    for _ in range(reps):
        series = [_ou(rng, 1500, 0.1, 3.0) for _ in range(2)]     # 2 transects of 150 m, mean 50 kg/m2
        s = [np.arange(1500) * 0.1] * 2
        b = block_bootstrap_total(s, series, 1000.0, block_m=block_m, resamples=400, seed=int(rng.integers(1 << 30)),
                                  len_scale_m=len_scale_m)
        inside.append(b["interval_t"][0] <= 50.0 <= b["interval_t"][1])
    return float(np.mean(inside))


def test_blocks_beyond_the_correlation_length_cover_the_true_total():
    assert 0.8 <= _coverage(block_m=15.0) <= 0.98


def test_single_windows_would_understate_the_uncertainty():
    assert _coverage(block_m=0.1, len_scale_m=None) < 0.5


def test_systematic_factors_widen_the_interval_and_bad_input_is_named():
    rng = np.random.default_rng(2)
    s, m = [np.arange(1000) * 0.1], [_ou(rng, 1000, 0.1, 1.0)]
    plain = block_bootstrap_total(s, m, 500.0, block_m=5.0, resamples=500)
    wide = block_bootstrap_total(s, m, 500.0, block_m=5.0, resamples=500, systematic_rel_sd=[0.061, 0.019],
                                 extra_factors=np.full(100, 0.9))
    assert plain["total_t"] == pytest.approx(np.mean(m[0]) * 500 / 1000)
    assert wide["sd_t"] > plain["sd_t"] and wide["median_t"] < plain["median_t"]
    with pytest.raises(CrustflowError, match="no window"):
        block_bootstrap_total([np.arange(3.0)], [np.full(3, np.nan)], 1.0, block_m=1.0)


def test_one_block_per_transect_pools_the_transects_instead_of_pretending_certainty():
    rng = np.random.default_rng(5)
    s = [np.arange(300) * 0.1, np.arange(300) * 0.1]
    m = [_ou(rng, 300, 0.1, 1.0, mean=40.0), _ou(rng, 300, 0.1, 1.0, mean=80.0)]    # two unlike transects
    b = block_bootstrap_total(s, m, 100.0, block_m=50.0, resamples=500)             # each transect one block
    assert not b["stratified"] and b["blocks"] == 2
    assert b["interval_t"][1] - b["interval_t"][0] > 0.5 * b["total_t"] and b["interval_t"][0] >= 0.0


def test_the_cut_correlation_factor_is_the_fitted_models_own():
    from crustflow.fusion.bootstrap import cut_correlation_factor

    def g_exponential(a, scale):                   # int_0^a (1 - h/a) exp(-h/l) dh in closed form
        return scale - scale ** 2 / a * (1 - np.exp(-a / scale))

    assert cut_correlation_factor(6.0, 60.0, 2.0, 1.0) == pytest.approx(
        np.sqrt(g_exponential(60.0, 2.0) / g_exponential(6.0, 2.0)), rel=1e-4)
    # a smooth (Gaussian) series loses less across block ends than the exponential formula 1/sqrt(1 - l/b) said
    from scipy.special import gamma
    integral = gamma(1.5)                           # l0 = 1: practical range sqrt(3)
    smooth = cut_correlation_factor(np.sqrt(3), 10 * np.sqrt(3), integral, 2.0)
    assert 1.05 < smooth < 1.25 < 1 / np.sqrt(1 - 0.5)
    assert cut_correlation_factor(5.0, 5.0, 2.0, 1.0) == 1.0 and cut_correlation_factor(5.0, 50.0, None) == 1.0


def test_the_sampling_interval_leaves_the_systematic_factors_out():
    rng = np.random.default_rng(3)
    s, m = [np.arange(1000) * 0.1] * 2, [_ou(rng, 1000, 0.1, 1.0) for _ in range(2)]
    b = block_bootstrap_total(s, m, 500.0, block_m=5.0, resamples=1000, systematic_rel_sd=[0.061, 0.019])
    lo, hi = b["interval_sampling_t"]
    assert b["interval_t"][0] < lo < b["total_t"] < hi < b["interval_t"][1]


def test_gstools_is_imported_only_for_a_fit():
    """Importing gstools costs ~0.5 s CPU (#18): a series too short to fit does not pay it, a fit does."""
    import subprocess
    import sys

    code = ("import sys; from crustflow.fusion.bootstrap import correlation_length as f; "
            "short = f([[0.0, 0.1]], [[1.0, 2.0]]); print(short['fitted'], 'gstools' in sys.modules); "
            "s = [i * 0.1 for i in range(200)]; long = f([s], [[(i // 7) % 3 for i in range(200)]]); "
            "print(long['fitted'], 'gstools' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False", "True", "True"]
