import numpy as np
import pytest

from crustflow.errors import CrustflowError
from crustflow.visual.classifier import SvmModel, fit_svm, scores


def _blobs(seed=0, n=600, d=5):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, n)
    centres = rng.normal(0, 2.0, (3, d))
    x = centres[y] + rng.normal(0, 1.5, (n, d)) * (1 + np.arange(d))
    return x * [1, 10, 100, 0.1, 1][:d], y


@pytest.mark.parametrize("kernel", ["poly", "linear", "rbf"])
def test_labels_and_decisions_equal_sklearn(kernel):
    x, y = _blobs()
    model = fit_svm(x[:400], y[:400], [f"f{k}" for k in range(5)], kernel=kernel, C=3.0, coef0=0.7)
    z = (x - model.mean) / model.scale
    decisions, labels = model.decision_and_labels(x)
    assert np.allclose(decisions, model._sklearn.decision_function(z), rtol=1e-7, atol=1e-8)
    assert np.array_equal(labels, model._sklearn.predict(z))


def test_folded_form_equals_kernel_expansion():
    x, y = _blobs(1)
    model = fit_svm(x, y, list("abcde"), kernel="poly", gamma=0.3, coef0=1.3)
    a, w, c = model.folded()
    z = (x[:20] - model.mean) / model.scale
    for p, (i, j) in enumerate(model.pairs):
        s, alpha = model._pair_coefficients(i, j)
        expanded = ((model.gamma * z @ s.T + model.coef0) ** 2) @ alpha + model.intercept[p]
        assert np.allclose(np.einsum("nk,km,nm->n", z, a[p], z) + z @ w[p] + c[p], expanded)


def test_save_load_roundtrip_without_pickle(tmp_path):
    x, y = _blobs(2)
    model = fit_svm(x[:400], y[:400], list("abcde"), calibrate=(x[400:], y[400:]), metadata={"name": "m1"})
    path = model.save(tmp_path / "models" / "m1")
    assert not list(path.rglob("*.pkl")) and b"pickle" not in (path / "zarr.json").read_bytes()
    loaded = SvmModel.load(path)
    assert loaded.features == model.features and loaded.metadata["name"] == "m1"
    assert np.array_equal(loaded.predict(x), model.predict(x))
    proba = loaded.predict_proba(x)
    assert np.allclose(proba.sum(1), 1.0) and np.mean(proba.argmax(1) == y) > 0.5


def test_bad_inputs():
    x, y = _blobs(3)
    with pytest.raises(CrustflowError, match="all three classes"):
        fit_svm(x[y < 2], y[y < 2], list("abcde"))
    model = fit_svm(x, y, list("abcde"))
    with pytest.raises(CrustflowError, match=r"expects \(n, 5\)"):
        model.predict(x[:, :3])
    with pytest.raises(CrustflowError, match="without probability"):
        model.predict_proba(x)


def test_scores():
    s = scores(np.array([0, 0, 1, 2, 0]), np.array([0, 1, 1, 2, 2]))
    assert s["crust_precision"] == 1.0 and s["crust_recall"] == pytest.approx(1 / 3)
    assert s["crust_f1"] == pytest.approx(0.5) and s["confusion"][0] == [1, 1, 1]
