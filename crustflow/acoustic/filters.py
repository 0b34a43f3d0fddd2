"""The small image filters of the acoustic frame (a median over a few samples, a closing by a rectangle),
as scipy.ndimage defines them, by numba kernels made for those windows (scipy's are generic over any
footprint, and were most of a frame's time: issue #18)."""
from __future__ import annotations

import numpy as np

from ..errors import CrustflowError
from . import _filter_kernels, _kernels


def median_filter(values: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``scipy.ndimage.median_filter(values, size=size)`` (edges mirrored, ``reflect`` mode) of a 2-D array.

    Parameters
    ----------
    values : (M, N) ndarray, finite
    size : (odd, odd) window along each axis

    Returns
    -------
    (M, N) float64 ndarray
    """
    values = np.asarray(values, np.float64)
    if values.ndim != 2 or len(size) != 2 or any(s < 1 or s % 2 == 0 for s in size):
        raise CrustflowError(f"median_filter: expected a 2-D array and two odd window sizes, got {values.shape} and {size}")
    out = np.empty(values.shape)
    if values.size == 0:
        return out
    h0, h1 = size[0] // 2, size[1] // 2
    # numpy's ``symmetric`` padding is scipy.ndimage's ``reflect`` (d c b a | a b c d | d c b a)
    padded = np.pad(values, ((h0, h0), (h1, h1)), mode="symmetric")
    _kernels.median_filter(padded, int(size[0]), int(size[1]), out)
    return out


def binary_closing(binary: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``scipy.ndimage.binary_closing(binary, structure=np.ones(shape))`` (border value 0) of a 2-D mask."""
    binary = np.ascontiguousarray(binary, np.bool_)
    if binary.ndim != 2 or len(shape) != 2 or any(s < 1 for s in shape):
        raise CrustflowError(f"binary_closing: expected a 2-D mask and a rectangle, got {binary.shape} and {shape}")
    out = np.empty(binary.shape, np.bool_)
    if binary.size:
        _kernels.binary_closing(binary, int(shape[0]), int(shape[1]), out)
    return out


def otsu_threshold(values: np.ndarray, columns: np.ndarray, bins: int = 256) -> float:
    """``skimage.filters.threshold_otsu(values[:, columns], nbins=bins)`` of a finite 2-D array: the histogram is
    counted by a numba kernel as numpy counts it (the columns are not gathered out, but a frame that is not
    C-contiguous, as the stage's transposed one, is copied once), then skimage's Otsu."""
    from skimage.filters import threshold_otsu

    values, columns = np.ascontiguousarray(values, np.float64), np.asarray(columns, np.bool_)
    if values.ndim != 2 or columns.shape != values.shape[1:] or not columns.any() or values.shape[0] == 0:
        raise CrustflowError(f"otsu_threshold: expected a 2-D array and a mask of its columns, some set; got "
                             f"{values.shape} and {columns.shape}")
    first, last = _filter_kernels.column_range(values, columns)
    if first == last:                                   # one value: skimage returns it
        return first
    edges = np.linspace(first, last, bins + 1, endpoint=True)
    counts = np.zeros(bins, np.int64)
    _filter_kernels.uniform_histogram(values, columns, first, last, edges, counts)
    return threshold_otsu(hist=(counts, (edges[:-1] + edges[1:]) / 2.0))
