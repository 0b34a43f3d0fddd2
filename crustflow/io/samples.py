"""``samples.csv``: physical samples collected by ROV."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from .tables import HEADER_ROWS, numeric_column, read_csv_text, require_columns, xy_columns


@dataclass
class Samples:
    sample_id: list[str]
    x: np.ndarray
    y: np.ndarray
    depth: np.ndarray
    thickness_mm: np.ndarray
    collected: list[str]          # ISO date or ""
    weight_kg: np.ndarray         # NaN where not given
    warnings: list[str] = field(default_factory=list)     # what the reader did not use, and why (a cut last row)

    def __len__(self) -> int:
        return len(self.sample_id)

    def to_attrs(self) -> dict:
        return {"sample_id": self.sample_id, "collected": self.collected}


def read_samples(path: str | Path, crs) -> Samples:
    """Read and validate ``samples.csv``; lat/lon are projected to ``crs``."""
    path = Path(path)
    warnings: list[str] = []
    frame = read_csv_text(path, warnings)
    require_columns(frame, path, ["sample_id", "depth", "thickness_mm"])
    ids = frame["sample_id"].astype(str).str.strip()
    for i, value in enumerate(ids):
        if not value:
            raise InputError(path, f"row {i + HEADER_ROWS + 1}, column 'sample_id'", "expected an id, got an empty field")
    duplicated = ids.duplicated()
    if duplicated.any():
        i = int(np.argmax(duplicated.to_numpy()))
        raise InputError(path, f"row {i + HEADER_ROWS + 1}, column 'sample_id'", f"expected unique ids, {ids.iloc[i]!r} repeats")
    x, y = xy_columns(frame, path, crs)
    depth = numeric_column(frame, path, "depth")
    thickness = numeric_column(frame, path, "thickness_mm")
    bad = (thickness < 0) | (thickness > 1000)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(path, f"row {i + HEADER_ROWS + 1}, column 'thickness_mm'", f"expected 0-1000 mm, got {float(thickness[i])}")
    crust = thickness[thickness > 0]
    if len(crust) >= 2 and crust.max() < 1.0:      # crust is centimetres thick: every value under 1 mm is metres
        raise InputError(path, "column 'thickness_mm'", f"expected millimetres, got {len(crust)} values of "
                                                        f"{crust.min():g}-{crust.max():g}, all under 1 mm: metres?")
    collected = [""] * len(frame)
    if "collected" in frame.columns:
        text = frame["collected"].astype(str).str.strip()
        parsed = pd.to_datetime(text.where(text != ""), errors="coerce", format="ISO8601")
        bad = parsed.isna().to_numpy() & (text != "").to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(path, f"row {i + HEADER_ROWS + 1}, column 'collected'", f"expected an ISO date, got {text.iloc[i]!r}")
        collected = text.tolist()
    weight = numeric_column(frame, path, "weight_kg", required=False) if "weight_kg" in frame.columns else np.full(len(frame), np.nan)
    return Samples(ids.tolist(), np.asarray(x, float), np.asarray(y, float), depth, thickness, collected, weight,
                   warnings)
