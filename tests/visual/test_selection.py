import numpy as np

from crustflow.config import Config
from crustflow.visual.selection import make_split, select


def _cells(rng, n):
    x = rng.normal(0, 1, (n, 13))
    score = x[:, 5] + 0.8 * x[:, 7] - 0.5 * x[:, 2]
    y = np.where(score > 0.3, 0, np.where(score < -1.0, 1, 2))
    return x, y


def test_the_cv_dive_only_scores_the_model(monkeypatch):
    from crustflow.visual import selection

    monkeypatch.setitem(selection.SEARCH, "tiny", {"random": 3, "grid": 2, "log_c": (-1.0, 1.5), "log_gamma": (-2.0, 0.5),
                                                   "max_size": 3})
    rng = np.random.default_rng(0)
    x_a, y_a = _cells(rng, 400)
    x_b, y_b = _cells(rng, 300)
    config = Config(train_cells=200, test_cells=200)
    honest = make_split(x_a, y_a, x_b, y_b, config, np.random.default_rng(1))
    scrambled = make_split(x_a, y_a, x_b, rng.permutation(y_b), config, np.random.default_rng(1))
    a = select(honest, "tiny", config=config, scheduler="sync")
    b = select(scrambled, "tiny", config=config, scheduler="sync")
    choice = lambda r: (r["winner"]["features"], r["winner"]["kernel"], r["winner"]["C"], r["winner"]["gamma"])  # noqa: E731
    assert choice(a) == choice(b)                      # CV labels cannot change what is chosen
    assert a["selection"]["cv_scores_only"] and a["winner"]["cv"]["crust_f1"] > b["winner"]["cv"]["crust_f1"] + 0.2
    thesis = select(honest, "tiny", config=Config(train_cells=200, test_cells=200, selection_split="cv"), scheduler="sync")
    assert not thesis["selection"]["cv_scores_only"] and "optimistic" in thesis["selection"]["note"]
