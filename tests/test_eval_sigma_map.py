"""The sigma map check's arithmetic (benchmarks/eval_sigma_map.py) on made-up cells."""
import numpy as np
import pytest

from benchmarks import eval_sigma_map as es


def test_coverage_counts_the_cells_within_one_and_two_sigma():
    c = es.coverage(np.array([0.5, -1.5, 2.5, -0.1, np.nan]), np.array([1.0, 1.0, 1.0, np.nan, 1.0]))
    assert c["cells"] == 3 and c["within_1_pct"] == pytest.approx(100 / 3) and c["within_2_pct"] == pytest.approx(200 / 3)
    assert c["mean_error_mm"] == pytest.approx(0.5)


def test_scores_split_the_cells_by_their_distance_to_a_pick_and_add_the_sound_speed_at_the_reference():
    n = 6
    fused = {"estimate_mm": np.full(n, 80.0), "true_mm": np.full(n, 76.0), "nominal_mm": np.full(n, 79.4),
             "distance_m": np.array([0.0, 0.0, 0.3, 0.4, 0.7, 0.9]), "picking_mm2": np.full(n, 0.04),
             "interpolation_mm2": np.full(n, 0.21), "sound_speed_mm2": np.full(n, 16.0)}
    r = es.scores(fused)
    assert [r[g]["truth_speed"]["cells"] for g in es.GROUPS] == [2, 2, 2, 6]
    assert r["all"]["truth_speed"]["within_1_pct"] == 0.0 and r["all"]["truth_speed"]["within_2_pct"] == 100.0
    assert r["all"]["reference"]["within_1_pct"] == 100.0          # 4 mm off, sigma sqrt(16.25)
    assert r["own"]["picking_only"]["within_2_pct"] == 0.0           # 0.6 mm off, 2 sigma 0.4 mm
