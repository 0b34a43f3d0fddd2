"""Train, store, list and apply seafloor classifiers (``crustflow train`` / ``models`` / ``process``)."""
from __future__ import annotations

import datetime
from pathlib import Path
from typing import Any, Callable

import numpy as np
import xarray as xr

from ..errors import CrustflowError
from ..io.labels import INVALID
from ..io.meta import check_id
from ..io.store import CruiseStore
from .cells import dive_cells, label_cells
from .classifier import SvmModel, fit_svm, scores
from .features import FEATURES, feature_matrix
from .selection import make_split, select


def labelled_cells(store: CruiseStore, dive: str):
    doc = store.labels_geojson(dive)
    if doc is None:
        raise CrustflowError(f"{store.path}: dive {dive!r} has no labels.geojson; train on a labelled dive")
    cells = dive_cells(store, dive)
    return cells, label_cells(cells, doc)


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
    x_b = y_b = None
    if cv_dive:
        cells_b, y_b = labelled_cells(cv_store or store, cv_dive)
        x_b = feature_matrix(cells_b)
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
        "split": split.note, "search": search, "seed": seed, "scores": final,
        "before": {"features": report["baseline_zeta9"]["features"], "cv": report["baseline_zeta9"]["cv"],
                   "test": report["baseline_zeta9"]["test"]},
        "zeta9_tuned": {"cv": report["zeta9_tuned"]["cv"], "test": report["zeta9_tuned"]["test"]},
        "feature_search": [_compact(r) for r in report["feature_search"]],
        "hyper_search": [_compact(r) for r in report["hyper_search"]],
        "store": str(store.path), **config.as_record(),
    })
    model.save(store.path / "models" / name)
    return model


def _compact(record: dict) -> dict:
    out = {k: v for k, v in record.items() if k not in ("test", "cv")}
    for which in ("test", "cv"):
        if which in record:
            out[f"{which}_crust_f1"] = record[which]["crust_f1"]
    return out


def list_models(store: CruiseStore) -> list[dict[str, Any]]:
    """Stored models, newest first, with their scores."""
    out = []
    for path in sorted((store.path / "models").glob("*")):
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
    """The named model (a name in the store, or a path to a model from anywhere), else the newest."""
    if name is None:
        models = list_models(store)
        if not models:
            raise CrustflowError(f"{store.path}: no trained model; run `crustflow train` first")
        return SvmModel.load(models[0]["path"])
    candidate = Path(name)
    if (candidate / "zarr.json").exists():
        return SvmModel.load(candidate)
    path = store.path / "models" / check_id(name, "--model", "model name")
    if not path.exists():
        raise CrustflowError(f"{store.path}: no model {name!r}; `crustflow models` lists them")
    return SvmModel.load(path)


def classify_cells(cells: xr.Dataset, model: SvmModel, *, probabilities: bool = False) -> xr.Dataset:
    """Add ``class_code`` (0 crust, 1 nodules, 2 sediment, -1 invalid) and optionally ``probability`` (cell, class)."""
    x = np.column_stack([cells[f].values for f in model.features]) if cells.sizes["cell"] else np.empty((0, len(model.features)))
    ok = cells.valid.values & np.isfinite(x).all(1)
    codes = np.full(cells.sizes["cell"], INVALID, np.int8)
    if ok.any():
        codes[ok] = model.predict(x[ok])
    out = cells.assign(class_code=("cell", codes, {"flag_values": [-1, 0, 1, 2],
                                                   "flag_meanings": "invalid crust nodules sediment"}))
    if probabilities:
        proba = np.full((cells.sizes["cell"], 3), np.nan)
        if ok.any():
            proba[ok] = model.predict_proba(x[ok])
        out["probability"] = (("cell", "class"), proba)
        out = out.assign_coords({"class": ["crust", "nodules", "sediment"]})
    out.attrs["model"] = model.metadata.get("name", "")
    return out


def percent_cover(cells: xr.Dataset) -> float:
    """Crust cells as a percentage of classified (valid) cells."""
    codes = cells.class_code.values
    valid = codes >= 0
    return float(100.0 * np.sum(codes == 0) / valid.sum()) if valid.any() else float("nan")


def results_path(dive: str, section: int, stage: str = "visual") -> str:
    return f"results/{dive}/{stage}/s{section:05d}"


def write_section_cells(store: CruiseStore, cells: xr.Dataset, dive: str, section: int) -> str:
    """Write a section's classified cells (opened lazily with ``open_section_cells``)."""
    return store.write_result(cells, results_path(dive, section))


def open_section_cells(store: CruiseStore, dive: str, section: int) -> xr.Dataset:
    return store.open_result(results_path(dive, section))
