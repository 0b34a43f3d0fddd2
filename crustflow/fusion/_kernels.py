"""Numba kernels of fusion (``sigma_map.py``): the sums over a window that its thickness error needs."""
from __future__ import annotations

import numpy as np

from .._numba import njit

N_SUMS = 10   # what window_sums gives per target, in this order (see its docstring)


@njit
def window_sums(u, v, m, s2, pings, silent, cone, rho, gamma, targets, out):
    """Per target cell k, over the cells a, b with ``v != 0`` inside the cone centred at k (``c`` its weight at
    a; ``gamma_k`` = gamma at a's offset from k; a pair's diagonal takes the tables' centre):

    ``out[0] = sum_ab c_a c_b u_a u_b rho_ab``, ``out[1] = sum_ab c_a c_b v_a v_b gamma_ab``,
    ``out[2] = sum_a c_a v_a``, ``out[3] = sum_a c_a v_a gamma_ka``, ``out[4] = sum_a c_a v_a m_a``,
    ``out[5] = sum_a c_a v_a m_a^2``, ``out[6] = sum_a c_a v_a s2_a``, ``out[7] = sum_a c_a^2 v_a^2``, and over
    every cell of the cone ``out[8] = sum_a c_a pings_a``, ``out[9] = sum_a c_a silent_a``;

    0 where no such cell is near and off the targets; NaN spreads from a NaN ``u`` or ``s2``.

    u : (nx, ny) a measured cell's weight x picking sigma, 0 elsewhere
    v : (nx, ny) a measured cell's weight, 0 elsewhere
    m, s2 : (nx, ny) a measured cell's thickness and picking variance (anything elsewhere)
    pings, silent : (nx, ny) the pings over a crust cell and those of them without a thickness
    cone : (2 r + 1, 2 r + 1) the window's weights over cell offsets
    rho, gamma : (4 r + 1, 4 r + 1) two cells' picking-error correlation and thickness semivariogram by their
        offset (centre: 1 and 0)
    targets : (nx, ny) bool, the cells whose sums are wanted
    out : (N_SUMS, nx, ny)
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
            for k in range(N_SUMS):
                out[k, i, j] = 0.0
            if not targets[i, j]:
                continue
            n = 0
            for di in range(-r, r + 1):
                a = i + di
                if a < 0 or a >= nx:
                    continue
                for dj in range(-r, r + 1):
                    b = j + dj
                    if b < 0 or b >= ny:
                        continue
                    c = cone[r + di, r + dj]
                    if c <= 0:
                        continue
                    out[8, i, j] += c * pings[a, b]
                    out[9, i, j] += c * silent[a, b]
                    if v[a, b] != 0:
                        cv = c * v[a, b]
                        bu[n] = c * u[a, b]
                        bv[n] = cv
                        bi[n] = di
                        bj[n] = dj
                        n += 1
                        out[2, i, j] += cv
                        out[3, i, j] += cv * gamma[2 * r + di, 2 * r + dj]
                        out[4, i, j] += cv * m[a, b]
                        out[5, i, j] += cv * m[a, b] * m[a, b]
                        out[6, i, j] += cv * s2[a, b]
                        out[7, i, j] += cv * cv
            total_rho = 0.0
            total_gamma = 0.0
            for p in range(n):
                total_rho += rho[2 * r, 2 * r] * bu[p] * bu[p]
                total_gamma += gamma[2 * r, 2 * r] * bv[p] * bv[p]
                for q in range(p + 1, n):
                    oi, oj = 2 * r + bi[p] - bi[q], 2 * r + bj[p] - bj[q]
                    total_rho += 2.0 * rho[oi, oj] * bu[p] * bu[q]
                    total_gamma += 2.0 * gamma[oi, oj] * bv[p] * bv[q]
            out[0, i, j] = total_rho
            out[1, i, j] = total_gamma
