"""Train, store, list and find seafloor classifiers over the store (``crustflow train`` / ``models`` / ``process``)."""
from __future__ import annotations

import datetime
from typing import Any, Callable

import numpy as np

from ..config import Config
from ..errors import CrustflowError
from ..io.labels import parse_labels
from ..io.meta import check_id
from ..store import CruiseStore, atomic_directory
from ..visual.classifier import SvmModel, fit_svm, scores
from ..visual.features import FEATURES, feature_matrix
from ..visual.selection import better_on_cv, make_split, select, weak_classes
from .inputs import resolve_model
from .visual import labelled_cells


def train_model(store: CruiseStore, dive: str, *, cv_dive: str | None = None, cv_store: CruiseStore | None = None,
                name: str | None = None, search: str = "quick", seed: int = 0, scheduler: Any = "processes",
                progress: Callable[[str], None] | None = None) -> SvmModel:
    """Model selection and training on labelled dive ``dive``; stored as ``models/<name>``.

    Cross-validation uses ``cv_dive`` of ``cv_store`` (default: this store), so a
    model can be validated on another cruise.
    """
    progress = progress or (lambda message: None)
    config = store.config()
    name = check_id(name or datetime.datetime.now(datetime.timezone.utc).strftime("svm-%Y%m%dT%H%M%S"), "--name", "model name")
    cells_a, y_a = labelled_cells(store, dive)
    x_a = feature_matrix(cells_a)
    check_labelled(store, dive, cells_a, y_a, x_a, MIN_TRAINING_CELLS)
    x_b = y_b = None
    if cv_dive:
        cells_b, y_b = labelled_cells(cv_store or store, cv_dive)
        x_b = feature_matrix(cells_b)
        check_labelled(cv_store or store, cv_dive, cells_b, y_b, x_b, 1)
    split = make_split(x_a, y_a, x_b, y_b, config, np.random.default_rng(seed))
    progress(split.note)
    report = select(split, search, config=config, seed=seed, scheduler=scheduler, progress=progress)
    winner = report["winner"]


    idx = [FEATURES.index(f) for f in winner["features"]]
    model = fit_svm(split.train[0][:, idx], split.train[1], winner["features"], kernel=winner["kernel"], C=winner["C"],
                    gamma=winner["gamma"], coef0=winner["coef0"], crust_weight=config.crust_class_weight,
                    calibrate=(split.test[0][:, idx], split.test[1]))
    final = {which: scores(getattr(split, which)[1], model.predict(getattr(split, which)[0][:, idx]))
             for which in ("train", "test", "cv")}
    model.metadata.update({
        "name": name, "training_dive": dive, "cv_dive": cv_dive, "cv_is_test_split": split.cv_is_test,
        "cv_store": str((cv_store or store).path) if cv_dive else None,
        "split": split.note, "search": search, "seed": seed, "scores": final, "selection": report["selection"],
        "before": {"features": report["baseline_zeta9"]["features"], "cv": report["baseline_zeta9"]["cv"],
                   "test": report["baseline_zeta9"]["test"]},
        "zeta9_tuned": {"cv": report["zeta9_tuned"]["cv"], "test": report["zeta9_tuned"]["test"]},
        "feature_search": [_compact(r) for r in report["feature_search"]],
        "hyper_search": [_compact(r) for r in report["hyper_search"]],
        "store": str(store.path), **config.as_record(),
    })
    with atomic_directory(store.model_path(name)) as folder:
        model.save(folder)
    return model


MIN_TRAINING_CELLS = 20       # make_split's floor: fewer labelled valid cells cannot be split and scored


def check_labelled(store: CruiseStore, dive: str, cells, y: np.ndarray, x: np.ndarray, minimum: int) -> None:
    """At least ``minimum`` labelled cells with every feature, else an error naming the dive, its labels.geojson
    and the likely reason: polygons away from the cells (another CRS, another dive), polygons beside the swath,
    or labelled cells without valid features (no colour, too few points)."""
    valid = (y >= 0) & np.isfinite(x).all(1)
    n = int(valid.sum())
    if n >= minimum:
        return
    labels = parse_labels(store.labels_geojson(dive), "labels.geojson")
    xy, cx, cy = labels.vertices(), cells.x.values, cells.y.values
    labelled = int((y >= 0).sum())
    where = (f"polygons x {xy[:, 0].min():.6g}-{xy[:, 0].max():.6g}, y {xy[:, 1].min():.6g}-{xy[:, 1].max():.6g}"
             if len(xy) else "no polygons")
    cells_at = (f"the cells x {cx.min():.0f}-{cx.max():.0f}, y {cy.min():.0f}-{cy.max():.0f}" if len(cx) else "no cells")
    if labelled == 0 and len(xy) and len(cx):
        from scipy.spatial import cKDTree

        gap = float(cKDTree(np.column_stack([cx, cy])).query(xy)[0].min())
        if gap > store.config().max_track_distance_m:
            reason = (f"its polygons lie {gap:,.0f} m from the nearest cell ({where}; {cells_at}): labels of another "
                      f"dive, or in another CRS than the dive's {store.dive_crs(dive)}?")
        else:
            reason = (f"no cell centre lies in its polygons, which come within {gap:.1f} m of the cells ({where}; "
                      f"{cells_at}): polygons beside the swath, or shifted?")
    elif labelled == 0:
        reason = f"no cell centre lies in its polygons ({where}; {cells_at})"
    else:
        reason = (f"{labelled} cells lie in its polygons, {n} with every feature (the colour features need tiles with "
                  f"colour; a cell needs {store.config().min_points_per_cell} points)")
    raise CrustflowError(f"{store.path}: dive {dive!r} has {n} labelled valid cells from its labels.geojson "
                         f"({len(labels.classes)} polygons); at least {minimum} needed to "
                         f"{'train' if minimum > 1 else 'cross-validate'}: {reason}")


def training_checks(metadata: dict[str, Any], config: Config) -> dict[str, Any]:
    """What a trained model's scores warn of (``crustflow train`` prints them): ``better_on_cv``, a finalist of
    the feature-set search whose CV crust F1 beats the kept model's by more than ``cv_crust_f1_margin`` (None if
    none, without a CV dive, or when the feature set was already chosen on CV), and ``weak_classes``, the classes
    whose CV recall is under ``cv_recall_warn_pct`` or that have no CV cells (their map is not validated), with
    the crust class's CV recall and precision and whether they are both at least ``cv_crust_ok_pct`` (``crust_ok``:
    then another class's errors leave the crust results standing)."""
    cv = (metadata.get("scores") or {}).get("cv") or {}
    chosen_on = (metadata.get("selection") or {}).get("feature_set_on", config.selection_split)
    # only the feature-search finalists: selection_split = "cv" (what the warning advises) chooses among them;
    # hyper-parameters, and the tuned zeta-9 set, are chosen on the test split whatever it says
    better = (None if metadata.get("cv_is_test_split") or chosen_on == "cv" or "crust_f1" not in cv else
              better_on_cv(cv["crust_f1"], metadata.get("feature_search", []), margin=config.cv_crust_f1_margin))
    weak = weak_classes(cv["confusion"], min_recall_pct=config.cv_recall_warn_pct) if cv.get("confusion") else []
    recall, precision = (100 * cv[k] if k in cv else None for k in ("crust_recall", "crust_precision"))
    # crust found, and called so seldom wrongly, that its cover, thickness and tonnes stand
    crust_ok_pct = config.cv_crust_ok_pct
    crust_ok = recall is not None and precision is not None and min(recall, precision) >= crust_ok_pct
    return {"kept_cv_crust_f1": cv.get("crust_f1"), "better_on_cv": better, "weak_classes": weak,
            "crust_recall_pct": recall, "crust_precision_pct": precision, "crust_ok": crust_ok,
            "crust_ok_pct": crust_ok_pct,
            "validated_on": "test split" if metadata.get("cv_is_test_split") else metadata.get("cv_dive") or "test split",
            "selection_split": chosen_on}


def _compact(record: dict) -> dict:
    out = {k: v for k, v in record.items() if k not in ("test", "cv")}
    for which in ("test", "cv"):
        if which in record:
            out[f"{which}_crust_f1"] = record[which]["crust_f1"]
    return out


def list_models(store: CruiseStore) -> list[dict[str, Any]]:
    """Stored models, newest first, with their scores."""
    out = []
    for path in sorted(store.models_path.glob("*")):
        if path.name.startswith(".") or not (path / "zarr.json").exists():
            continue
        model = SvmModel.load(path)
        m = model.metadata
        out.append({"name": path.name, "created": m.get("created"), "kernel": model.kernel, "features": list(model.features),
                    "training_dive": m.get("training_dive"), "cv_dive": m.get("cv_dive"),
                    "cv_is_test_split": m.get("cv_is_test_split"),
                    "cv_crust_f1": m.get("scores", {}).get("cv", {}).get("crust_f1"),
                    "test_crust_f1": m.get("scores", {}).get("test", {}).get("crust_f1"),
                    "cv_accuracy": m.get("scores", {}).get("cv", {}).get("accuracy"), "path": str(path)})
    return sorted(out, key=lambda r: r["created"] or "", reverse=True)


def load_model(store: CruiseStore, name: str | None = None) -> SvmModel:
    """The named model, else the newest (see :func:`resolve_model`)."""
    return SvmModel.load(resolve_model(store, name))


def model_id(model: SvmModel) -> str:
    """What a result records of the model it was classified with: ``name@created``."""
    return f"{model.metadata.get('name', '')}@{model.metadata.get('created', '')}"
