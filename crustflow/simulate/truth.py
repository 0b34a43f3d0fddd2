"""Reading the simulator's ground truth (``<cruise>-truth/``) back, for tests, benchmarks and evaluation."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import h5netcdf
import numpy as np

from ..grid import cell_classifier


def read_truth_table(truth_dir: str | Path, dive: str, what: str) -> dict[str, np.ndarray]:
    """The variables of ``<dive>_<what>.nc`` (what: cells, pings, track)."""
    with h5netcdf.File(Path(truth_dir) / f"{dive}_{what}.nc", "r") as nc:
        return {name: np.asarray(nc.variables[name][...]) for name in nc.variables}


def truth_classifier(truth_dir: str | Path, dive: str) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """(x, y) -> the true visual class of the 0.1 m cell holding each point (a stand-in for the visual stage)."""
    cells = read_truth_table(truth_dir, dive, "cells")
    return cell_classifier(cells["ix"], cells["iy"], cells["class"], 0.1)
