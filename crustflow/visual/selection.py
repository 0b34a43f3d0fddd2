"""Model selection (method.md §2): data split, feature-set search, hyper-parameter search.

The scores reported for a model must come from cells that did not choose it.
Hyper-parameters are tuned on the test split of the training dive, and by
default the feature set is chosen there too, so the cross-validation dive only
scores (issue #16). ``selection_split = "cv"`` chooses the feature set on the CV
dive, as the thesis did; its CV score is then optimistic, and the model says so.

Every candidate fit is one dask task; ``compute`` runs them on local
processes by default (scikit-learn's libsvm holds the GIL, so threads would
not run in parallel), or on a dask cluster given as a ``distributed.Client``
or a scheduler address.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..config import Config
from ..errors import CrustflowError
from .classifier import fit_svm, scores
from .features import BATHYMETRIC, FEATURES, IMAGE, ZETA9

FAMILIES = {"image": IMAGE, "bathymetric": BATHYMETRIC, "mixed": FEATURES}
DEFAULT_PARAMS = {"kernel": "poly", "C": 1.0, "gamma": None, "coef0": 1.0}
SEARCH = {  # random draws per kernel, grid points per axis, C and gamma ranges (log10)
    "quick": {"random": 6, "grid": 3, "log_c": (-1.5, 1.5), "log_gamma": (-2.5, 0.5), "max_size": 9},
    "full": {"random": 30, "grid": 5, "log_c": (-2.0, 2.5), "log_gamma": (-3.0, 1.0), "max_size": 13},
}


@dataclass
class Split:
    train: tuple[np.ndarray, np.ndarray]      # (cells x 13 features, labels)
    test: tuple[np.ndarray, np.ndarray]
    cv: tuple[np.ndarray, np.ndarray]
    cv_is_test: bool
    note: str


def make_split(x_a: np.ndarray, y_a: np.ndarray, x_b: np.ndarray | None, y_b: np.ndarray | None,
               config: Config, rng: np.random.Generator) -> Split:
    """5,000 train / 5,000 test cells of dive A (half and half when it has fewer than 10,000), CV = all of dive B."""
    keep = (y_a >= 0) & np.isfinite(x_a).all(1)
    x_a, y_a = x_a[keep], y_a[keep]
    n = len(y_a)
    if n < 20:
        raise CrustflowError(f"dive A has {n} labelled valid cells; at least 20 are needed to train")
    order = rng.permutation(n)
    wanted = config.train_cells + config.test_cells
    if n >= wanted:
        train, test = order[:config.train_cells], order[config.train_cells:wanted]
        note = f"{config.train_cells} train / {config.test_cells} test cells of {n} labelled"
    else:
        train, test = order[: n // 2], order[n // 2:]
        note = f"dive A has {n} labelled cells (< {wanted}): split in half"
    if x_b is not None:
        keep_b = (y_b >= 0) & np.isfinite(x_b).all(1)
        cv, cv_is_test = (x_b[keep_b], y_b[keep_b]), False
        note += f"; cross-validation on all {keep_b.sum()} labelled cells of dive B"
    else:
        cv, cv_is_test = (x_a[test], y_a[test]), True
        note += "; no CV dive given: the test split stands in for cross-validation"
    return Split((x_a[train], y_a[train]), (x_a[test], y_a[test]), cv, cv_is_test, note)


def _columns(names) -> list[int]:
    return [FEATURES.index(n) for n in names]


def evaluate(split: Split, names, params: dict, crust_weight: float, on=("test", "cv")) -> dict[str, Any]:
    """Fit on the train split with ``names`` and ``params``; crust F1 etc. on each of ``on``."""
    cols = _columns(names)
    x, y = split.train
    model = fit_svm(x[:, cols], y, names, crust_weight=crust_weight, **params)
    out = {"features": list(names), **{k: v for k, v in params.items()}, "gamma": model.gamma}
    for which in on:
        xs, ys = getattr(split, which)
        out[which] = scores(ys, model.predict(xs[:, cols]))
    return out


def _dask_compute(tasks: list, scheduler: str | Any = "processes") -> list:
    """Run delayed tasks: a local scheduler by name, or a ``distributed.Client``."""
    import dask

    if hasattr(scheduler, "compute"):
        return list(scheduler.gather(scheduler.compute(tasks)))
    return list(dask.compute(*tasks, scheduler=scheduler))


def all_subsets(family: str) -> list[tuple[str, ...]]:
    """Every subset of a family (mixed: those holding both bathymetric and image features)."""
    pool = FAMILIES[family]
    subsets = [s for k in range(1, len(pool) + 1) for s in itertools.combinations(pool, k)]
    if family == "mixed":
        subsets = [s for s in subsets if set(s) & set(BATHYMETRIC) and set(s) & set(IMAGE)]
    return subsets


def feature_set_search(split: Split, mode: str, crust_weight: float, compute: Callable[[list], list]) -> list[dict]:
    """Forward selection (quick) or every subset (full) within each family, scored on the test split;
    the best two per family and size are re-scored on the CV set."""
    import dask

    settings = SEARCH[mode]
    records = []
    for family, pool in FAMILIES.items():
        if mode == "full":
            subsets = all_subsets(family)
            results = compute([dask.delayed(evaluate)(split, s, DEFAULT_PARAMS, crust_weight, ("test",)) for s in subsets])
        else:
            results, chosen = [], ()
            starts = [(b, i) for b in BATHYMETRIC for i in IMAGE] if family == "mixed" else [(f,) for f in pool]
            candidates = starts
            while candidates and len(candidates[0]) <= min(settings["max_size"], len(pool)):
                step = compute([dask.delayed(evaluate)(split, c, DEFAULT_PARAMS, crust_weight, ("test",)) for c in candidates])
                results += step
                best = max(step, key=lambda r: _rank(r, "test"))
                chosen = tuple(best["features"])
                candidates = [chosen + (f,) for f in pool if f not in chosen]
        for r in results:
            r["family"] = family
        records += results
    # the best two per family and subset size go to the CV set
    finalists = []
    for (family, size), group in itertools.groupby(sorted(records, key=lambda r: (r["family"], len(r["features"]))),
                                                   key=lambda r: (r["family"], len(r["features"]))):
        finalists += sorted(group, key=lambda r: _rank(r, "test"), reverse=True)[:2]
    rescored = compute([dask.delayed(evaluate)(split, r["features"], DEFAULT_PARAMS, crust_weight, ("cv",)) for r in finalists])
    for r, cv in zip(finalists, rescored):
        r["cv"] = cv["cv"]
    return records


def hyperparameter_search(split: Split, names, mode: str, crust_weight: float, rng: np.random.Generator,
                          compute: Callable[[list], list]) -> list[dict]:
    """Random search (log-uniform C, gamma; coef0) then a grid around the best, for rbf, poly-2 and linear."""
    import dask

    s = SEARCH[mode]
    records = []
    for kernel in ("poly", "rbf", "linear"):
        draws = []
        for _ in range(s["random"]):
            params = {"kernel": kernel, "C": float(10 ** rng.uniform(*s["log_c"]))}
            if kernel != "linear":
                params["gamma"] = float(10 ** rng.uniform(*s["log_gamma"]))
            params["coef0"] = float(rng.uniform(0.0, 3.0)) if kernel == "poly" else 0.0
            draws.append(params)
        random_results = compute([dask.delayed(evaluate)(split, names, p, crust_weight, ("test", "cv")) for p in draws])
        for r in random_results:
            r["stage"] = "random"
        best = max(random_results, key=lambda r: _rank(r, "test"))    # the grid centres on the test split's best
        factors = np.logspace(-0.5, 0.5, s["grid"])
        grid = []
        for fc in factors:
            for fg in (factors if kernel != "linear" else [1.0]):
                p = {"kernel": kernel, "C": best["C"] * fc, "coef0": best["coef0"]}
                if kernel != "linear":
                    p["gamma"] = best["gamma"] * fg
                grid.append(p)
        grid_results = compute([dask.delayed(evaluate)(split, names, p, crust_weight, ("test", "cv")) for p in grid])
        for r in grid_results:
            r["stage"] = "grid"
        records += random_results + grid_results
    return records


def _rank(record: dict, which: str) -> tuple:
    """Crust F1 decides (method.md §2); within 0.005 of F1, overall accuracy, then fewer features."""
    s = record[which]
    return (round(s["crust_f1"] / 0.005), s["accuracy"], -len(record["features"]))


def best_feature_set(records: list[dict], on: str = "test") -> dict:
    """The winning feature set by crust F1 on ``on``: the test split, or the CV set (the thesis)."""
    return max((r for r in records if on in r), key=lambda r: _rank(r, on))


def select(split: Split, mode: str = "quick", *, config: Config | None = None, seed: int = 0,
           scheduler: str | Any = "processes", progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The whole search; returns the winner's parameters and every record (for the report and figures)."""
    if mode not in SEARCH:
        raise CrustflowError(f"search must be 'quick' or 'full', got {mode!r}")
    config = config or Config()
    progress = progress or (lambda message: None)
    rng = np.random.default_rng(seed)
    if isinstance(scheduler, str) and scheduler.startswith(("tcp://", "tls://", "inproc://")):
        from distributed import Client

        with Client(scheduler) as client:           # one connection for the whole search
            return select(split, mode, config=config, seed=seed, scheduler=client, progress=progress)
    compute = lambda tasks: _dask_compute(tasks, scheduler)  # noqa: E731
    weight = config.crust_class_weight
    baseline = evaluate(split, ZETA9, DEFAULT_PARAMS, weight)
    progress(f"zeta-9 with default parameters: CV crust F1 {baseline['cv']['crust_f1']:.3f}")
    feature_records = feature_set_search(split, mode, weight, compute)
    on = config.selection_split
    winner_set = best_feature_set(feature_records, on)
    if "cv" not in winner_set:                  # chosen on the test split; score it on CV for the record only
        winner_set["cv"] = evaluate(split, winner_set["features"], DEFAULT_PARAMS, weight, ("cv",))["cv"]
    progress(f"best feature set on the {on} split ({winner_set['family']}, {len(winner_set['features'])}): "
             f"CV crust F1 {winner_set['cv']['crust_f1']:.3f}")
    hyper_records = hyperparameter_search(split, winner_set["features"], mode, weight, rng, compute)
    best = max(hyper_records, key=lambda r: _rank(r, "test"))     # tuned on the test split; CV only scores
    progress(f"best parameters: {best['kernel']} C={best['C']:.3g} gamma={best['gamma']:.3g}: CV crust F1 {best['cv']['crust_f1']:.3f}")
    best_poly = max((r for r in hyper_records if r["kernel"] == "poly"), key=lambda r: _rank(r, "test"))
    zeta9_tuned = evaluate(split, ZETA9, {k: best_poly[k] for k in ("kernel", "C", "gamma", "coef0")}, weight)
    honest = on == "test" and not split.cv_is_test
    selection = {"feature_set_on": on, "hyper_parameters_on": "test", "cv_scores_only": honest,
                 "note": ("feature set and hyper-parameters chosen on the test split; the CV dive only scores" if honest
                          else "the CV score is optimistic: " + ("the test split stands in for CV" if split.cv_is_test
                                                                 else "the feature set was chosen on the CV dive"))}
    return {"baseline_zeta9": baseline, "zeta9_tuned": zeta9_tuned, "feature_search": feature_records,
            "winner_feature_set": winner_set, "hyper_search": hyper_records, "winner": best, "selection": selection}


def better_on_cv(kept_cv_crust_f1: float, candidates: list[dict], *, margin: float) -> dict | None:
    """The candidate (a search record with ``cv_crust_f1``) whose CV crust F1 beats the kept model's by more than
    ``margin``, the best such, or None. The kept model is chosen on the test split (``selection_split = "test"``):
    the best of many candidates on CV is optimistic, hence the margin."""
    scored = [r for r in candidates if r.get("cv_crust_f1") is not None]
    if not scored:
        return None
    best = max(scored, key=lambda r: r["cv_crust_f1"])
    return best if best["cv_crust_f1"] - kept_cv_crust_f1 > margin else None


def weak_classes(confusion: list[list[int]], *, min_recall_pct: float) -> list[dict]:
    """The classes of a held-out confusion matrix (rows true, columns predicted, in class-code order) whose recall
    is below ``min_recall_pct`` or which have no cells: ``{"code", "n", "recall_pct" (None without cells),
    "called": {code: cells}}`` (where its cells went)."""
    out = []
    for code, row in enumerate(np.asarray(confusion, int)):
        n = int(row.sum())
        recall_pct = float(100.0 * row[code] / n) if n else None
        if recall_pct is None or recall_pct < min_recall_pct:
            out.append({"code": code, "n": n, "recall_pct": recall_pct,
                        "called": {c: int(k) for c, k in enumerate(row) if c != code and k}})
    return out
