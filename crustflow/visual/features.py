"""Cells on the global grid and their 13 geometric and colour features (thesis 3.2, method.md §1)."""
from __future__ import annotations

from typing import Callable

import numpy as np
import xarray as xr

from ..config import Config
from ..errors import CrustflowError
from ..grid import cell_index
from . import _kernels

# (name, unit, definition) of f1..f13, in order
FEATURE_SPECS = (
    ("slope_deg", "deg", "f1: angle between the plane normal and vertical"),
    ("z_std_m", "m", "f2: std of z (ddof 1)"),
    ("roughness_mean_m", "m", "f3: mean distance to the least-squares plane"),
    ("roughness_std_m", "m", "f4: sqrt(sum h^2 / (n - 1))"),
    ("luminosity_mean", "DN", "f5: mean of I = 0.21 R + 0.72 G + 0.07 B"),
    ("luminosity_std", "DN", "f6: std of I (ddof 1)"),
    ("luminosity_entropy_bits", "bit", "f7: entropy of the 256-bin histogram of I"),
    ("red_mean", "DN", "f8"), ("green_mean", "DN", "f9"), ("blue_mean", "DN", "f10"),
    ("red_std", "DN", "f11"), ("green_std", "DN", "f12"), ("blue_std", "DN", "f13"),
)
FEATURES = tuple(name for name, _, _ in FEATURE_SPECS)
BATHYMETRIC = FEATURES[0:4]                                   # f1-f4
IMAGE = FEATURES[4:13]                                        # f5-f13
ZETA9 = tuple(FEATURES[i - 1] for i in (1, 3, 4, 6, 7, 8, 10, 11, 13))   # the thesis's classifier set


def cell_features(x, y, z, red, green, blue, *, cell_size: float | None = None, min_points: int | None = None,
                  config: Config | None = None, keep: Callable | None = None) -> xr.Dataset:
    """Features f1-f13 of every cell the points fall in (of those ``keep`` chooses).

    Parameters
    ----------
    x, y, z : (n,) ndarray
        Point coordinates in the dive CRS (m), z elevation.
    red, green, blue : (n,) ndarray of uint8
    cell_size, min_points : defaults from ``config`` (0.1 m, 50 points)
    keep : callable, optional
        ``keep(centre_x, centre_y) -> (indices, coordinates)``, given the centres of every cell the points fall
        in: the cells to compute (in that order) and extra coordinates of them ({name: (values, attrs)}). A
        section's stage computes only the cells it owns, not those of the points in its margin (#18).

    Returns
    -------
    xarray.Dataset with dimension ``cell``, coordinates ``ix, iy`` (grid indices) and ``x, y``
    (cell centres), ``n_points``, ``valid`` (at least ``min_points``), and one variable per
    feature (NaN in invalid cells) with its unit in ``attrs``.

    References
    ----------
    Neettiyath (thesis) section 3.2, eqs. 3.1-3.6; method.md §1.
    """
    config = config or Config()
    cell_size = config.cell_size_m if cell_size is None else cell_size
    min_points = config.min_points_per_cell if min_points is None else min_points
    arrays = [np.ascontiguousarray(v, dtype=np.float64) for v in (x, y, z)]
    colours = [np.ascontiguousarray(v) for v in (red, green, blue)]
    n = len(arrays[0])
    if any(len(v) != n for v in arrays + colours):
        raise CrustflowError("cell_features: x, y, z, red, green, blue must have the same length")
    if any(c.dtype != np.uint8 for c in colours):
        raise CrustflowError("cell_features: colours must be uint8 (0-255)")
    if n and not all(np.isfinite(v).all() for v in arrays):
        raise CrustflowError("cell_features: coordinates must be finite")
    ix, iy = cell_index(arrays[0], arrays[1], cell_size)
    order, starts, counts = _cell_order(ix, iy)
    gathered = [v[order] for v in arrays] + [c[order] for c in colours]
    cell_ix, cell_iy = ix[order[starts]], iy[order[starts]]
    coords = {}
    if keep is not None:
        chosen, coords = keep((cell_ix + 0.5) * cell_size, (cell_iy + 0.5) * cell_size)
        starts, counts, cell_ix, cell_iy = starts[chosen], counts[chosen], cell_ix[chosen], cell_iy[chosen]
    features = np.empty((len(starts), len(FEATURES)))
    valid = np.empty(len(starts), np.bool_)
    _kernels.cell_features(*gathered, starts, counts, int(min_points), features, valid)
    return xr.Dataset(          # built in one call: each later assignment merges the whole Dataset again (#18)
        {**{name: ("cell", features[:, k], {"units": unit, "long_name": doc})
            for k, (name, unit, doc) in enumerate(FEATURE_SPECS)},
         "n_points": ("cell", counts), "valid": ("cell", valid)},
        coords={"ix": ("cell", cell_ix), "iy": ("cell", cell_iy),
                "x": ("cell", (cell_ix + 0.5) * cell_size, {"units": "m"}),
                "y": ("cell", (cell_iy + 0.5) * cell_size, {"units": "m"}),
                **{name: ("cell", values, attrs) for name, (values, attrs) in coords.items()}},
        attrs={"cell_size_m": cell_size, "min_points_per_cell": int(min_points)},
    )


def _cell_order(ix: np.ndarray, iy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points' order by cell (x index, then y; stable), and each cell's first position and point count in
    that order. A counting sort over the cells of the points' bounding box, unless that box is much larger
    than the points are many (a long diagonal section): then a stable argsort."""
    if len(ix) == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64)
    span = int(iy.max() - iy.min()) + 1
    keys = (ix - ix.min()) * span + (iy - iy.min())
    n_keys = int(ix.max() - ix.min() + 1) * span
    if n_keys <= 4 * len(keys) + 4096:
        return _kernels.counting_order(keys, n_keys)
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    return order, starts, np.diff(np.r_[starts, len(keys)]).astype(np.int64)


def feature_matrix(cells: xr.Dataset, names=FEATURES) -> np.ndarray:
    """(cell, len(names)) float64 matrix of the chosen features."""
    return np.column_stack([cells[name].values for name in names]).astype(np.float64)
