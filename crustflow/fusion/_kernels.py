"""Numba kernels of fusion (``maps.py``, ``sigma_map.py``): the pair sums of a window's error variance."""
from __future__ import annotations

import numpy as np

from .._numba import njit


@njit
def window_pair_sums(u, v, cone, rho, gamma, targets, out_rho, out_gamma):
    """Per target cell k: ``out_rho = sum_a sum_b c_a c_b u_a u_b rho_ab`` and
    ``out_gamma = sum_a sum_b c_a c_b v_a v_b gamma_ab`` over the cells a, b with ``v != 0`` inside the cone
    centred at k (``c`` its weight at a; the diagonal a = b takes the tables' centre); NaN where a ``u`` is NaN,
    0 where no such cell is near (and 0 off the targets).

    u : (nx, ny) a measured cell's weight x picking sigma, 0 elsewhere
    v : (nx, ny) a measured cell's weight, 0 elsewhere
    cone : (2 r + 1, 2 r + 1) the window's weights over cell offsets
    rho, gamma : (4 r + 1, 4 r + 1) two cells' picking-error correlation and thickness semivariogram by their
        offset (centre: 1 and 0)
    targets : (nx, ny) bool, the cells whose sums are wanted
    """
    nx, ny = u.shape
    r = cone.shape[0] // 2
    size = cone.shape[0] * cone.shape[1]
    bu = np.empty(size)
    bv = np.empty(size)
    bi = np.empty(size, np.int64)
    bj = np.empty(size, np.int64)
    for i in range(nx):
        for j in range(ny):
            out_rho[i, j] = 0.0
            out_gamma[i, j] = 0.0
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
                    if c > 0 and v[a, b] != 0:
                        bu[m] = c * u[a, b]
                        bv[m] = c * v[a, b]
                        bi[m] = di
                        bj[m] = dj
                        m += 1
            total_rho = 0.0
            total_gamma = 0.0
            for p in range(m):
                total_rho += rho[2 * r, 2 * r] * bu[p] * bu[p]
                total_gamma += gamma[2 * r, 2 * r] * bv[p] * bv[p]
                for q in range(p + 1, m):
                    oi, oj = 2 * r + bi[p] - bi[q], 2 * r + bj[p] - bj[q]
                    total_rho += 2.0 * rho[oi, oj] * bu[p] * bu[q]
                    total_gamma += 2.0 * gamma[oi, oj] * bv[p] * bv[q]
            out_rho[i, j] = total_rho
            out_gamma[i, j] = total_gamma
