"""Numba kernels of fusion (``maps.py``): the picking variance of a window with correlated picking errors."""
from __future__ import annotations

import numpy as np

from .._numba import njit


@njit
def correlated_window_variance(u, cone, rho, targets, out):
    """Per target cell k of ``out``: ``sum_a sum_b c_a c_b u_a u_b rho_ab`` over the cells a, b with ``u != 0``
    inside the cone centred at k (``c`` its weight at a); NaN where one of them is NaN, 0 where none is near
    (and 0 off the targets).

    u : (nx, ny) a measured cell's weight x sigma, 0 elsewhere
    cone : (2 r + 1, 2 r + 1) the window's weights over cell offsets
    rho : (4 r + 1, 4 r + 1) the correlation of two cells by their offset (1 at the centre)
    targets : (nx, ny) bool, the cells whose variance is wanted
    """
    nx, ny = u.shape
    r = cone.shape[0] // 2
    size = cone.shape[0] * cone.shape[1]
    bu = np.empty(size)
    bi = np.empty(size, np.int64)
    bj = np.empty(size, np.int64)
    for i in range(nx):
        for j in range(ny):
            out[i, j] = 0.0
            if not targets[i, j]:
                continue
            m = 0
            for di in range(-r, r + 1):
                a = i + di
                if a < 0 or a >= nx:
                    continue
                for dj in range(-r, r + 1):
                    b = j + dj
                    if b < 0 or b >= ny:
                        continue
                    c = cone[r + di, r + dj]
                    if c > 0 and u[a, b] != 0:
                        bu[m] = c * u[a, b]
                        bi[m] = di
                        bj[m] = dj
                        m += 1
            total = 0.0
            for p in range(m):
                total += bu[p] * bu[p]
                for q in range(p + 1, m):
                    total += 2.0 * rho[2 * r + bi[p] - bi[q], 2 * r + bj[p] - bj[q]] * bu[p] * bu[q]
            out[i, j] = total
