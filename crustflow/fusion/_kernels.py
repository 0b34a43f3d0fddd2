"""Numba kernels of fusion (``maps.py``): the picking variance of a window with correlated picking errors."""
from __future__ import annotations

import numpy as np

from .._numba import njit


@njit
def correlated_window_variance(u, cone, shared, correlation_cells, out):
    """Per cell k of ``out``: ``sum_a sum_b c_a c_b u_a u_b rho_ab`` over the cells a, b with ``u != 0`` inside
    the cone centred at k (``c`` its weight at a), ``rho_aa = 1`` and ``rho_ab = shared exp(-d_ab /
    correlation_cells)`` (d in cells); NaN where one of them is NaN, 0 where none is near.

    u : (nx, ny) a measured cell's weight x sigma, 0 elsewhere
    cone : (2 r + 1, 2 r + 1) the window's weights over cell offsets
    """
    nx, ny = u.shape
    r = cone.shape[0] // 2
    size = cone.shape[0] * cone.shape[1]
    bu = np.empty(size)
    bi = np.empty(size)
    bj = np.empty(size)
    for i in range(nx):
        for j in range(ny):
            m = 0
            for di in range(-r, r + 1):
                a = i + di
                if a < 0 or a >= nx:
                    continue
                for dj in range(-r, r + 1):
                    b = j + dj
                    if b < 0 or b >= ny:
                        continue
                    c = cone[r - di, r - dj]      # ndimage.convolve's orientation (the cone is symmetric)
                    if c > 0 and u[a, b] != 0:
                        bu[m] = c * u[a, b]
                        bi[m] = a
                        bj[m] = b
                        m += 1
            total = 0.0
            for p in range(m):
                total += bu[p] * bu[p]
                for q in range(p + 1, m):
                    d = np.sqrt((bi[p] - bi[q]) ** 2 + (bj[p] - bj[q]) ** 2)
                    total += 2.0 * shared * np.exp(-d / correlation_cells) * bu[p] * bu[q]
            out[i, j] = total
