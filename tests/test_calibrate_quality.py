"""The quality calibration's arithmetic (benchmarks/calibrate_quality.py) on made-up picks."""
import numpy as np
import pytest

from benchmarks import calibrate_quality as cq


def test_band_table_gives_each_band_its_mean_absolute_error():
    picks = {"quality": np.array([3.0, 7.0, 8.0, 15.0, 25.0, 50.0, np.nan]),
             "error_mm": np.array([-9.0, 5.0, -3.0, 2.0, -1.0, 0.5, 4.0])}
    rows = cq.band_table(picks, (6.0, 10.0, 20.0, 40.0))
    # under the first edge and NaN count in the first band, as the fusion's picking_sigma_mm takes them
    assert [r["pings"] for r in rows] == [4, 1, 1, 1]
    assert rows[0]["mae_mm"] == pytest.approx((9 + 5 + 3 + 4) / 4) and rows[3]["mae_mm"] == pytest.approx(0.5)
    assert rows[0]["within_3mm"] == pytest.approx(0.25)


def test_the_error_correlation_along_the_trace_is_recovered():
    rng = np.random.default_rng(1)
    along = np.arange(20000) * 0.01                            # a ping every centimetre
    smooth = np.zeros(len(along))                              # AR(1) with an e-folding length of 0.3 m
    phi = np.exp(-0.01 / 0.3)
    noise = rng.standard_normal(len(along))
    for k in range(1, len(along)):
        smooth[k] = phi * smooth[k - 1] + np.sqrt(1 - phi ** 2) * noise[k]
    error = np.sqrt(0.6) * smooth + np.sqrt(0.4) * rng.standard_normal(len(along))   # 60 % of the variance shared
    dive = {"quality": np.full(len(along), 30.0), "error_mm": error, "along_m": along}
    rho = cq.error_correlation([dive], (1.0, 1.0, 1.0, 1.0), (6.0, 10.0, 20.0, 40.0))
    shared, length_m = cq.fit_correlation(rho)
    assert shared == pytest.approx(0.6, abs=0.1) and length_m == pytest.approx(0.3, rel=0.3)


def test_the_weak_picks_range_over_dives_and_their_table_by_relative_quality():
    def dive(error, relative):
        return {"quality": np.full(len(error), 8.0), "error_mm": np.asarray(error, float),
                "quality_relative": np.asarray(relative, float)}

    dives = [dive([2.0] * 10 + [0.5] * 5, [0.2] * 10 + [1.0] * 5), dive([6.0] * 12, [0.45] * 12), dive([9.0] * 3, [0.1] * 3)]
    lo, hi, n = cq.seed_range(dives, (6.0, 10.0, 20.0, 40.0), weak=True)[0]
    assert (lo, hi, n) == (2.0, 6.0, 2)                  # the third dive has too few weak picks in the band
    rows = cq.relative_table(cq.pooled([{**d, "stack_length_m": d["error_mm"], "thickness_mm": d["error_mm"],
                                         "along_m": d["error_mm"]} for d in dives]))
    assert [r["pings"] for r in rows] == [13, 0, 12]
    assert rows[0]["mae_mm"] == pytest.approx((10 * 2 + 3 * 9) / 13) and rows[2]["mae_mm"] == pytest.approx(6.0)
