"""Numba kernels of the frame's Otsu level (``filters.otsu_threshold``; issue #18): numpy's histogram rule."""
from __future__ import annotations

import numpy as np

from .._numba import njit


@njit
def column_range(values, columns):
    """(smallest, largest) value of the ``columns`` of a 2-D array (+inf, -inf when there are none)."""
    lo, hi = np.inf, -np.inf
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            if columns[c]:
                lo, hi = min(lo, values[r, c]), max(hi, values[r, c])
    return lo, hi


@njit
def uniform_histogram(values, columns, first, last, edges, counts):
    """``np.histogram(values[:, columns], bins=len(counts), range=(first, last))``'s counts, by numpy's own rule:
    a value's bin from its offset over the bin width, moved by one where that disagrees with ``edges`` (numpy's
    ``linspace`` of the range), the last bin closed."""
    bins = len(counts)
    span = last - first
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            x = values[r, c]
            if not columns[c] or not (first <= x <= last):
                continue
            i = int(((x - first) / span) * bins)
            if i == bins:
                i -= 1
            if x < edges[i]:
                i -= 1
            if x >= edges[i + 1] and i != bins - 1:
                i += 1
            counts[i] += 1

