import numpy as np
import pytest

from crustflow.errors import CrustflowError
from crustflow.fusion.cover import correct_cover, corrected_cover, crust_rates


def _confusion(rng, n_crust, n_nod, n_sed, tpr, fpr):
    """Held-out counts of a classifier with the given crust rates (non-crust called crust at fpr)."""
    def row(n, p_crust):
        c = rng.binomial(n, p_crust)
        rest = n - c
        a = rng.binomial(rest, 0.5)
        return [c, a, rest - a]
    return np.array([row(n_crust, tpr), row(n_nod, fpr), row(n_sed, fpr)])


def test_rates_and_exact_inversion():
    confusion = [[900, 50, 50], [30, 60, 10], [70, 20, 810]]
    r = crust_rates(confusion)
    assert r["tpr"] == pytest.approx(0.9) and r["fpr"] == pytest.approx(0.1)
    # a true cover of 40 % is called 0.9 * 40 + 0.1 * 60 = 42 %
    assert float(correct_cover(42.0, 0.9, 0.1)) == pytest.approx(40.0)
    assert float(correct_cover(5.0, 0.9, 0.1)) == 0.0          # clipped to the possible range


def test_the_issue_s_inflation_is_removed():
    # recall 0.999 and 8 % false crust calls among non-crust: cover and tonnes inflate, the correction undoes it
    rng = np.random.default_rng(1)
    true_cover, tpr, fpr = 75.0, 0.999, 0.3
    called = tpr * true_cover + fpr * (100 - true_cover)
    assert called / true_cover > 1.08
    c = corrected_cover(called, _confusion(rng, 5000, 500, 4500, tpr, fpr), seed=2)
    assert c["corrected_pct"] == pytest.approx(true_cover, abs=1.0)
    assert c["interval_pct"][0] < true_cover < c["interval_pct"][1]
    assert c["factor"] == pytest.approx(true_cover / called, rel=0.02)
    assert len(c["factor_draws"]) == c["draws"]


def test_interval_covers_the_truth_about_as_often_as_it_says():
    rng = np.random.default_rng(3)
    inside = []
    for _ in range(120):
        p, tpr, fpr = rng.uniform(20, 80), rng.uniform(0.8, 0.99), rng.uniform(0.01, 0.2)
        confusion = _confusion(rng, 300, 100, 200, tpr, fpr)
        c = corrected_cover(tpr * p + fpr * (100 - p), confusion, draws=1000, seed=int(rng.integers(1 << 30)))
        inside.append(c["interval_pct"][0] <= p <= c["interval_pct"][1])
    assert 0.8 <= np.mean(inside) <= 0.98


def test_more_validation_cells_narrow_the_interval():
    rng = np.random.default_rng(4)
    small = corrected_cover(50.0, _confusion(rng, 100, 50, 50, 0.9, 0.1))
    large = corrected_cover(50.0, _confusion(rng, 10000, 5000, 5000, 0.9, 0.1))
    width = lambda c: c["interval_pct"][1] - c["interval_pct"][0]  # noqa: E731
    assert width(large) < width(small) / 5


def test_an_unvalidated_class_is_named_and_a_useless_classifier_is_not_corrected():
    c = corrected_cover(50.0, [[90, 5, 5], [0, 0, 0], [10, 0, 90]])
    assert c["unvalidated_classes"] == ["nodules"] and c["correctable"]
    useless = corrected_cover(50.0, [[50, 25, 25], [50, 25, 25], [50, 25, 25]])
    assert not useless["correctable"] and np.isnan(useless["corrected_pct"])
    with pytest.raises(CrustflowError, match="3 x 3"):
        corrected_cover(50.0, [[1, 2], [3, 4]])
    with pytest.raises(CrustflowError, match="0-100"):
        corrected_cover(150.0, [[90, 5, 5], [5, 90, 5], [5, 5, 90]])
