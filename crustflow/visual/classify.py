"""Applying a trained classifier to cells (method.md §2)."""
from __future__ import annotations

import numpy as np
import xarray as xr

from ..classes import CLASS_NAMES, CRUST, INVALID, flag_attrs
from .classifier import SvmModel


def classify_cells(cells: xr.Dataset, model: SvmModel, *, probabilities: bool = False) -> xr.Dataset:
    """Add ``class_code`` (0 crust, 1 nodules, 2 sediment, -1 invalid) and optionally ``probability`` (cell, class)."""
    x = np.column_stack([cells[f].values for f in model.features]) if cells.sizes["cell"] else np.empty((0, len(model.features)))
    ok = cells.valid.values & np.isfinite(x).all(1)
    codes = np.full(cells.sizes["cell"], INVALID, np.int8)
    if ok.any():
        codes[ok] = model.predict(x[ok])
    added = {"class_code": xr.Variable("cell", codes, flag_attrs())}
    coords = {}
    if probabilities:
        proba = np.full((cells.sizes["cell"], len(CLASS_NAMES)), np.nan)
        if ok.any():
            proba[ok] = model.predict_proba(x[ok])
        added["probability"] = xr.Variable(("cell", "class"), proba)
        # class codes with CF flag attributes rather than strings (zarr v3 has no stable string type)
        coords["class"] = xr.Variable("class", np.arange(len(CLASS_NAMES), dtype=np.int8),
                                      {"flag_values": list(range(len(CLASS_NAMES))), "flag_meanings": " ".join(CLASS_NAMES)})
    # one Dataset built from the cells' variables and the new ones: each assign merges the whole Dataset (#18)
    return xr.Dataset({**{name: cells.variables[name] for name in cells.data_vars}, **added},
                      coords={**{name: cells.variables[name] for name in cells.coords}, **coords},
                      attrs={**cells.attrs, "model": model.metadata.get("name", "")})


def percent_cover(cells: xr.Dataset) -> float:
    """Crust cells as a percentage of classified (valid) cells."""
    codes = cells.class_code.values
    valid = codes >= 0
    return float(100.0 * np.sum(codes == CRUST) / valid.sum()) if valid.any() else float("nan")
