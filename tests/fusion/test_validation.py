import numpy as np
import pytest

from crustflow.errors import CrustflowError
from crustflow.fusion.validation import cruise_bias, validate_samples, weighted_estimate


def _track(rng, thickness_mm=65.9, sd_mm=3.0):
    """Pings every 5 mm along y = 0 for 20 m, all over crust."""
    x = np.arange(0, 20, 0.005)
    return x, np.zeros_like(x), thickness_mm + rng.normal(0, sd_mm, len(x))


def test_a_sample_far_below_the_nearby_pings_disagrees():
    rng = np.random.default_rng(0)
    px, py, pt = _track(rng)
    rows = validate_samples(["S1", "S2"], [5.0, 12.0], [0.3, 0.2], [42.5, 64.0], px, py, pt)
    bad, good = rows
    assert bad["verdict"] == "disagrees" and bad["z"] < -2
    assert bad["difference_mm"] == pytest.approx(42.5 - 65.9, abs=1.0)
    assert good["verdict"] == "agrees" and abs(good["z"]) < 2
    assert good["median_mm"] == pytest.approx(65.9, abs=1.0) and good["cells"] >= 10


def test_the_thesis_range_check_passes_what_the_z_score_rejects():
    rng = np.random.default_rng(1)
    px, py, pt = _track(rng, sd_mm=12.0)            # a noisy picker: a wide range within 10 m
    row = validate_samples(["S1"], [5.0], [0.5], [42.5], px, py, pt, radius_m=10.0)[0]
    assert row["inside_range"] and row["verdict"] == "disagrees"


def test_far_and_thin_samples_are_listed_not_judged():
    rng = np.random.default_rng(2)
    px, py, pt = _track(rng)
    pt[(px > 14) & (px < 16)] = np.nan               # a stretch without thickness (no crust echo)
    rows = validate_samples(["far", "thin", "bad"], [5.0, 15.0, np.nan], [3.0, 0.1, 0.0], [60.0, 60.0, 60.0],
                            px, py, pt, min_pings=3)
    assert [r["verdict"] for r in rows] == ["too far", "too few pings", "too far"]
    assert rows[0]["nearest_ping_m"] == pytest.approx(3.0, abs=0.01) and rows[1]["n"] == 0
    bias = cruise_bias(rows)
    assert bias["n"] == 0 and bias["verdicts"]["too far"] == 2 and bias["interval_mm"] is None


def test_the_cruise_bias_finds_a_sound_speed_error_and_rarely_invents_one():
    rng = np.random.default_rng(3)
    px, py, pt = _track(rng)
    xs = np.linspace(1, 19, 12)
    false_alarms, found = 0, 0
    for _ in range(40):
        measured = 65.9 + rng.normal(0, 5, 12)            # samples with their own 5 mm error, no bias
        false_alarms += cruise_bias(validate_samples(range(12), xs, np.full(12, 0.2), measured, px, py, pt))["significant"]
        biased = cruise_bias(validate_samples(range(12), xs, np.full(12, 0.2), measured * 1.15, px, py, pt))
        found += biased["significant"] and biased["interval_mm"][0] > 0
    assert false_alarms <= 6 and found >= 36


def test_weighted_estimate_and_its_error():
    est = weighted_estimate([0.0, 0.5, 0.9], [60.0, 70.0, 80.0], [0.0, 0.0, 0.0], 1.0, 0.0)
    w = np.array([1.0, 0.5, 0.1]) + 1e-9
    assert est["estimate_mm"] == pytest.approx(np.sum(w * [60, 70, 80]) / w.sum())
    assert est["n_eff"] == pytest.approx(w.sum() ** 2 / (w * w).sum())
    assert weighted_estimate([0.0, 0.5], [60.0, 70.0], [0, 0], 1.0, 0.061)["se_systematic_mm"] > 3.5
    with pytest.raises(CrustflowError, match="positive"):
        validate_samples(["S"], [0.0], [0.0], [1.0], [0.0], [0.0], [1.0], radius_m=0)


def test_the_student_and_normal_quantiles_are_scipy_stats_to_the_bit():
    """cruise_bias and small_sample_expansion take their quantiles from scipy.special, not scipy.stats (whose
    import costs ~0.7 s CPU per summary, #18): the same floats as scipy.stats' t.ppf and norm.ppf."""
    from scipy import stats
    from scipy.special import ndtri, stdtrit

    from crustflow.fusion.bootstrap import small_sample_expansion

    for q in (0.5 + 0.9 / 2, 0.5 + 0.95 / 2, 0.5 + 0.99 / 2, 0.6):
        assert ndtri(q) == stats.norm.ppf(q)
        for df in (1, 2, 3, 5, 9, 30, 1000):
            assert stdtrit(df, q) == stats.t.ppf(q, df)
    factor = small_sample_expansion(7, 2, 0.95, block_m=10.0)
    assert factor == float(stats.t.ppf(0.975, 5) / stats.norm.ppf(0.975) * np.sqrt(7 / 5))
    rows = [{"verdict": "agrees", "difference_mm": d} for d in (1.0, -0.5, 2.0, 0.25)]
    diffs = np.array([r["difference_mm"] for r in rows])
    half = stats.t.ppf(0.975, 3) * diffs.std(ddof=1) / np.sqrt(4)
    assert cruise_bias(rows)["interval_mm"] == [diffs.mean() - half, diffs.mean() + half]
