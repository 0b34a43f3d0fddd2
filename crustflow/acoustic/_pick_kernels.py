"""Numba kernels of the interface picking (``picking.py``; issue #18, second round).

They replace per-ping and per-column Python loops and a stack of shifted copies, and give numpy's results to the
last bit: minima and maxima follow numpy's ``minimum``/``maximum`` (NaN wins), argmax takes the first of equal
values, and the arithmetic is done in the same order and type as the numpy code (tests/naive.py keeps that code).
"""
from __future__ import annotations

import math

from numba import prange

from .._numba import njit


@njit
def _np_min(a, b):
    """``np.minimum(a, b)`` of two scalars: NaN propagates, the first of equals is kept."""
    return a if (a <= b or a != a) else b


@njit
def _np_max(a, b):
    """``np.maximum(a, b)`` of two scalars."""
    return a if (a >= b or a != a) else b


@njit
def peak_map(values, allowed, k, out):
    """Prominence of each local maximum along the rows (``picking.peak_map``), 0 elsewhere, into ``out``.

    A maximum is above the row before and not below the row after (rows 1 .. rows-2 only); its prominence is its
    height over the higher of the two flank minima over ``k`` rows (the frame's edge rows repeated beyond it),
    clipped at 0; only ``allowed`` rows count.
    """
    rows, cols = values.shape
    last = rows - 1
    for r in range(rows):
        for c in range(cols):
            out[r, c] = 0.0
        if r == 0 or r >= last or not allowed[r]:
            continue
        for c in range(cols):
            v = values[r, c]
            if not (v > values[r - 1, c] and v >= values[r + 1, c]):
                continue
            above = values[r - 1, c]
            below = values[r + 1, c]
            for j in range(2, k + 1):
                above = _np_min(above, values[max(r - j, 0), c])
                below = _np_min(below, values[min(r + j, last), c])
            prominence = v - _np_max(above, below)
            out[r, c] = _np_max(prominence, 0.0)


@njit
def window_argmax(values, centre, column, w, out):
    """For each i, the row of the largest ``values[:, column[i]]`` within ``centre[i] +- w`` (rows cut at the
    frame's edges; the first of equal values), or -1 where that largest value is not above 0, is NaN, or the
    window is empty: ``lo + np.argmax(window)`` if ``window.max() > 0``."""
    rows = values.shape[0]
    for i in range(len(centre)):
        lo = max(centre[i] - w, 0)
        hi = min(centre[i] + w + 1, rows)
        out[i] = -1
        if hi <= lo:
            continue
        c = column[i]
        best, top = lo, values[lo, c]
        for r in range(lo + 1, hi):
            x = values[r, c]
            if x > top or (x != x and top == top):
                best, top = r, x
        if top > 0:
            out[i] = best


@njit
def subpixel_at(frame, row, column, out):
    """``picking.subpixel(frame[:, column[i]], row[i])`` for each i: the parabolic refinement of a peak."""
    rows = frame.shape[0]
    for i in range(len(row)):
        r, c = row[i], column[i]
        out[i] = r
        if 0 < r < rows - 1:
            a, b, d = frame[r - 1, c], frame[r, c], frame[r + 1, c]
            denom = a - 2 * b + d
            if denom < 0:
                out[i] = r + 0.5 * (a - d) / denom


@njit
def depth_support(rows, columns, half, search, out):
    """Per column: the share of the ``columns`` within ``half`` columns whose row lies within ``search`` rows of
    this column's (0 where it has none; ``picking.depth_support``)."""
    n = len(rows)
    for i in range(n):
        out[i] = 0.0
        if rows[i] < 0:
            continue
        near = 0.0
        total = 0.0
        for j in range(max(i - half, 0), min(i + half + 1, n)):
            if columns[j]:
                total += 1.0
                if rows[j] >= 0 and abs(rows[j] - rows[i]) <= search:
                    near += 1.0
        out[i] = near / max(total, 1.0)


@njit(parallel=True)
def normal_rows(frame, cos, lead, out):
    """``picking.normal_rows`` into ``out``: row r of each column reads the frame's row ``lead + (r - lead) / cos``
    (clipped to the frame), linear between the two rows around it, in numpy's order of operations."""
    rows, cols = frame.shape
    for r in prange(rows):
        for c in range(cols):
            source = min(max(lead + (r - lead) / cos[c], 0.0), rows - 1.0)
            below = min(int(math.floor(source)), rows - 2) if rows > 1 else 0
            frac = source - below
            upper = min(below + 1, rows - 1)
            out[r, c] = frame[below, c] * (1 - frac) + frame[upper, c] * frac
