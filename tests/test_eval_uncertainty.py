"""The 20-seed benchmark's scoring (benchmarks/eval_uncertainty.py) on made-up runs, so that it cannot rot."""
from benchmarks.eval_uncertainty import score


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
