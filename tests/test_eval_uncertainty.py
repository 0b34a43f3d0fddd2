"""The 20-seed benchmark's scoring (benchmarks/eval_uncertainty.py) on made-up runs, so that it cannot rot."""
from benchmarks.eval_uncertainty import score, seed_line


def _run(true_t, interval, verdict, estimate, true_sample):
    facts = {"bootstrap": {"interval_t": interval}, "mass_t": {"value": 10.0, "uncertainty": 2.7, "uncertainty_rss": 1.5},
             "cover_pct": {"mean": 60.0}, "cover_corrected": {"corrected_pct": 55.0},
             "total_corrected": {"total_t": 9.2, "interval_t": [7.0, 11.0]},
             "samples": [{"sample_id": "S1", "verdict": verdict, "estimate_mm": estimate, "inside_range": True}]}
    return {"facts": facts, "truth": {"mass_t": true_t, "cover_pct": 55.0, "samples": {"S1": true_sample}}}


def test_coverage_bias_and_verdicts_are_counted():
    runs = [_run(9.0, [8.0, 12.0], "agrees", 60.0, 65.0), _run(13.0, [8.0, 12.0], "disagrees", 60.0, 80.0)]
    s = score(runs)
    assert s["coverage_bootstrap"] == 0.5 and s["coverage_corrected"] == 0.5
    assert s["bias"]["cover_raw"]["mean"] == 5.0 and s["bias"]["cover_corrected"]["mean"] == 0.0
    assert s["verdicts"]["agrees"] == [1, 0] and s["verdicts"]["disagrees"] == [0, 1]


def test_the_truth_of_mass_uses_the_vertical_column_of_the_rebuilt_scene(tmp_path):
    import json

    import numpy as np
    import pytest

    from benchmarks.truth import cos_slope, scene_of
    from crustflow.simulate import Scene

    scene = Scene(seed=3, gradient_x=0.0, gradient_y=np.tan(np.radians(12.0)), relief_m=0.0, meso_m=0.0,
                  ledge_height_m=0.0, ridge_height_m=0.0)
    (tmp_path / "scene.json").write_text(json.dumps({"scene": scene.as_dict()}))
    rebuilt = scene_of(tmp_path)
    assert np.array_equal(rebuilt.params(), scene.params())
    x, y = scene.origin_x + np.array([1.0, 7.3]), scene.origin_y + np.array([2.0, -4.1])
    np.testing.assert_allclose(cos_slope(rebuilt, x, y), np.cos(np.radians(12.0)), atol=1e-3)
    assert cos_slope(Scene(), x, y) == pytest.approx(1 / np.sqrt(1 + 0.18 ** 2 + 0.10 ** 2), abs=0.05)


def test_the_sampling_interval_and_the_widths_are_scored():
    run = _run(13.0, [8.0, 14.0], "agrees", 60.0, 65.0)
    run["facts"]["bootstrap"].update(interval_sampling_t=[9.0, 12.0], expansion=1.5, resampled_sd_t=1.0, sd_t=2.0,
                                     total_t=10.0)
    s = score([run])
    assert s["coverage_bootstrap"] == 1.0 and s["coverage_bootstrap_sampling"] == 0.0
    assert s["median"]["expansion"] == 1.5 and s["median"]["sd_pct"] == 20.0
    assert abs(s["median"]["error_pct"] - -100 * 3 / 13) < 1e-9
    # error -3 t: over sd_t 2 and over the widened blocks' 1.5; over the half widths above the estimate, 4 and 2
    assert s["z"]["z"]["mean"] == -1.5 and s["z"]["z_sampling"]["mean"] == -2.0
    assert s["z"]["error_over_half_width"]["mean"] == -0.75 and s["z"]["error_over_half_width_sampling"]["mean_abs"] == 1.5


def test_a_seed_line_says_which_intervals_hold_the_truth_and_the_cover_error():
    run = _run(12.0, [8.0, 12.0], "agrees", 60.0, 65.0)           # 12 t: in the bootstrap and linear, not rss
    run["facts"]["cover_corrected"]["correctable"] = True
    line = seed_line(run)
    assert "bootstrap 8.00-12.00 t inside" in line and "linear ±2.70 inside" in line and "rss ±1.50 OUTSIDE" in line
    assert "(+5.0 points)" in line and "corrected 55.0 % (+0.0)" in line
