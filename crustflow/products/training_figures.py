"""The figures ``crustflow train`` writes for a model."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..stages.visual import labelled_cells, section_cells
from ..store import CruiseStore
from ..visual import figures
from ..visual.classifier import SvmModel
from ..visual.classify import classify_cells


def training_figures(store: CruiseStore, model: SvmModel, folder: str | Path) -> list[Path]:
    """Confusion matrices before/after optimisation, feature distributions, feature-set search, a class map."""
    folder = Path(folder)
    m = model.metadata
    paths = [figures.confusion_matrices(m["before"]["cv"], m["scores"]["cv"], folder / "confusion.png",
                                        labels=("zeta-9, default parameters (CV)", "selected model (CV)"))]
    cells, labels = labelled_cells(store, m["training_dive"])
    paths.append(figures.feature_distributions(cells, labels, folder / "feature_distributions.png"))
    paths.append(figures.feature_set_search(m["feature_search"], folder / "feature_search.png"))
    dive = m["training_dive"]
    sections = store.sections(dive)
    k = sections.sizes["section"] // 2
    classified = classify_cells(section_cells(store, dive, k), model)
    t0, t1 = float(sections.t_start[k]), float(sections.t_end[k])
    paths.append(figures.class_map(classified, store.points(dive, t0, t1), folder / "class_map.png",
                                   title=f"{dive} section {k}: cover {100 * np.mean(classified.class_code.values[classified.valid.values] == 0):.0f} %"))
    return paths
