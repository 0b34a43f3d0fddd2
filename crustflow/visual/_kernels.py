"""Numba kernels of the visual stage: arrays and scalars in, arrays out."""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._numba import njit

N_FEATURES = 13
DEGENERATE = 1e-9      # eigenvalue ratio under which a cell's plane is undefined (collinear / identical points)


@njit
def plane_normal(cov):
    """Unit normal of the least-squares plane of a 3x3 covariance, oriented up.

    Degenerate clouds get a defined normal so that every implementation agrees:
    identical points -> vertical; collinear points -> the normal closest to
    vertical among those perpendicular to the line.
    """
    values, vectors = np.linalg.eigh(cov)          # ascending eigenvalues
    scale = max(values[2], 0.0)
    if scale <= 0.0:
        return np.array([0.0, 0.0, 1.0])
    if values[1] <= DEGENERATE * scale:
        d = vectors[:, 2]
        n = np.array([0.0, 0.0, 1.0]) - d[2] * d
        norm = math.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
        if norm <= 1e-12:                          # a vertical line: any horizontal normal; take +x
            return np.array([1.0, 0.0, 0.0])
        return n / norm
    n = vectors[:, 0].copy()
    if n[2] < 0.0:
        n = -n
    return n


@njit
def counting_order(keys, n_keys):
    """Stable order of ``keys`` (ints in [0, n_keys)), with the first position and the length of each run of
    equal keys in that order: ``np.argsort(keys, kind="stable")`` by a counting sort, O(points + keys)."""
    counts = np.zeros(n_keys, np.int64)
    for k in keys:
        counts[k] += 1
    position = np.empty(n_keys, np.int64)
    total = 0
    runs = 0
    for k in range(n_keys):
        position[k] = total
        total += counts[k]
        runs += counts[k] > 0
    starts = np.empty(runs, np.int64)
    lengths = np.empty(runs, np.int64)
    j = 0
    for k in range(n_keys):
        if counts[k] > 0:
            starts[j] = position[k]
            lengths[j] = counts[k]
            j += 1
    order = np.empty(len(keys), np.int64)
    for i in range(len(keys)):
        order[position[keys[i]]] = i
        position[keys[i]] += 1
    return order, starts, lengths


@njit(parallel=True)
def cell_features(x, y, z, red, green, blue, starts, counts, min_points, features, valid):
    """The 13 features of method.md §1 for cells whose points are contiguous (x[starts[c]:starts[c]+counts[c]]).

    features : (cell, 13) float64 output, NaN for cells under ``min_points``
    valid : (cell,) bool output
    """
    n_cells = len(starts)
    for c in prange(n_cells):
        n = counts[c]
        if n < min_points:
            valid[c] = False
            for k in range(N_FEATURES):
                features[c, k] = np.nan
            continue
        valid[c] = True
        s = starts[c]
        # pass 1 over the cell's points: means (coordinates relative to the first point for precision)
        x0, y0, z0 = x[s], y[s], z[s]
        mx = my = mz = 0.0
        mr = mg = mb = ml = 0.0
        for i in range(s, s + n):
            mx += x[i] - x0
            my += y[i] - y0
            mz += z[i] - z0
            mr += red[i]
            mg += green[i]
            mb += blue[i]
        mx /= n
        my /= n
        mz /= n
        mr /= n
        mg /= n
        mb /= n
        ml = 0.21 * mr + 0.72 * mg + 0.07 * mb
        # pass 2: covariance, colour spreads, histogram of luminosity
        cov = np.zeros((3, 3))
        vr = vg = vb = vl = 0.0
        hist = np.zeros(256, np.int64)
        for i in range(s, s + n):
            dx, dy, dz = x[i] - x0 - mx, y[i] - y0 - my, z[i] - z0 - mz
            cov[0, 0] += dx * dx
            cov[0, 1] += dx * dy
            cov[0, 2] += dx * dz
            cov[1, 1] += dy * dy
            cov[1, 2] += dy * dz
            cov[2, 2] += dz * dz
            lum = 0.21 * red[i] + 0.72 * green[i] + 0.07 * blue[i]
            vr += (red[i] - mr) ** 2
            vg += (green[i] - mg) ** 2
            vb += (blue[i] - mb) ** 2
            vl += (lum - ml) ** 2
            b = int(math.floor(lum))
            hist[min(max(b, 0), 255)] += 1
        cov[1, 0], cov[2, 0], cov[2, 1] = cov[0, 1], cov[0, 2], cov[1, 2]
        normal = plane_normal(cov / n)
        # pass 3: distances to the plane
        habs = 0.0
        hsq = 0.0
        for i in range(s, s + n):
            h = abs(normal[0] * (x[i] - x0 - mx) + normal[1] * (y[i] - y0 - my) + normal[2] * (z[i] - z0 - mz))
            habs += h
            hsq += h * h
        entropy = 0.0
        for b in range(256):
            if hist[b] > 0:
                p = hist[b] / n
                entropy -= p * math.log2(p)
        features[c, 0] = math.degrees(math.acos(min(1.0, abs(normal[2]))))
        features[c, 1] = math.sqrt(cov[2, 2] / (n - 1))
        features[c, 2] = habs / n
        features[c, 3] = math.sqrt(hsq / (n - 1))
        features[c, 4] = ml
        features[c, 5] = math.sqrt(vl / (n - 1))
        features[c, 6] = entropy
        features[c, 7] = mr
        features[c, 8] = mg
        features[c, 9] = mb
        features[c, 10] = math.sqrt(vr / (n - 1))
        features[c, 11] = math.sqrt(vg / (n - 1))
        features[c, 12] = math.sqrt(vb / (n - 1))


@njit(parallel=True)
def quadratic_ovo_predict(x, mean, scale, a, w, c, pair_i, pair_j, n_classes, labels, decisions):
    """Classify standardised rows with folded one-vs-one quadratic forms d = x'Ax + w'x + c (method.md §2).

    Votes as libsvm does: a positive decision votes for pair_i, else pair_j; ties go to the lower class.
    """
    n, d = x.shape
    n_pairs = len(c)
    for r in prange(n):
        z = np.empty(d)
        for k in range(d):
            z[k] = (x[r, k] - mean[k]) / scale[k]
        votes = np.zeros(n_classes, np.int64)
        for p in range(n_pairs):
            value = c[p]
            for k in range(d):
                acc = w[p, k]
                for m in range(d):
                    acc += a[p, k, m] * z[m]
                value += acc * z[k]
            decisions[r, p] = value
            if value > 0:
                votes[pair_i[p]] += 1
            else:
                votes[pair_j[p]] += 1
        best = 0
        for k in range(1, n_classes):
            if votes[k] > votes[best]:
                best = k
        labels[r] = best
