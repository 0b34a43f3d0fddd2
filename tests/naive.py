"""Slow, readable references of the numba kernels (stumpy's tests/naive.py habit)."""
from __future__ import annotations

import numpy as np

DEGENERATE = 1e-9


def plane_normal(points: np.ndarray) -> np.ndarray:
    cov = np.cov(points.T, bias=True)
    values, vectors = np.linalg.eigh(cov)
    if values[2] <= 0:
        return np.array([0.0, 0.0, 1.0])
    if values[1] <= DEGENERATE * values[2]:
        d = vectors[:, 2]
        n = np.array([0.0, 0.0, 1.0]) - d[2] * d
        return n / np.linalg.norm(n) if np.linalg.norm(n) > 1e-12 else np.array([1.0, 0.0, 0.0])
    n = vectors[:, 0]
    return -n if n[2] < 0 else n


def cell_feature_row(x, y, z, r, g, b) -> np.ndarray:
    """The 13 features of one cell's points, straight from method.md §1."""
    n = len(x)
    p = np.column_stack([x, y, z])
    c = p.mean(0)
    normal = plane_normal(p - p[0])
    h = np.abs((p - c) @ normal)
    lum = 0.21 * r + 0.72 * g + 0.07 * b
    hist, _ = np.histogram(np.clip(np.floor(lum), 0, 255), bins=256, range=(0, 256))
    prob = hist[hist > 0] / n
    return np.array([
        np.degrees(np.arccos(min(1.0, abs(normal[2])))), np.std(z, ddof=1), h.mean(), np.sqrt((h ** 2).sum() / (n - 1)),
        lum.mean(), np.std(lum, ddof=1), -(prob * np.log2(prob)).sum(),
        r.mean(), g.mean(), b.mean(), np.std(r.astype(float), ddof=1), np.std(g.astype(float), ddof=1),
        np.std(b.astype(float), ddof=1)])


def cell_features(x, y, z, r, g, b, cell_size=0.1, min_points=50) -> dict[tuple[int, int], np.ndarray | None]:
    """{(ix, iy): 13 features, or None for an invalid cell}."""
    ix, iy = np.floor(x / cell_size).astype(int), np.floor(y / cell_size).astype(int)
    out = {}
    for key in set(zip(ix.tolist(), iy.tolist())):
        m = (ix == key[0]) & (iy == key[1])
        out[key] = None if m.sum() < min_points else cell_feature_row(x[m], y[m], z[m], r[m], g[m], b[m])
    return out


def csd_envelope(trace: np.ndarray, pulse: np.ndarray, starts, window: int, fs: float, band=(70e3, 300e3)) -> np.ndarray:
    """method.md §3.1 literally: per window start, DFT of the window and of the padded pulse, the cross spectrum
    X P* summed over the positive in-band bins, magnitude."""
    freqs = np.fft.fftfreq(window, 1 / fs)
    keep = (freqs >= band[0]) & (freqs <= band[1])
    p = np.fft.fft(np.asarray(pulse, float), window)
    out = []
    for k in starts:
        w = np.zeros(window)
        piece = trace[max(k, 0):k + window]
        w[max(0, -k):max(0, -k) + len(piece)] = piece
        out.append(abs(np.sum((np.fft.fft(w) * np.conj(p))[keep])))
    return np.array(out)


def viterbi(score: np.ndarray, penalty: float, lo: int, hi: int) -> np.ndarray:
    """Plain dynamic programme: the row path maximising sum(score) - penalty * sum |row change|."""
    rows = np.arange(lo, hi)
    total = np.zeros(len(rows))
    back = []
    for c in range(score.shape[1]):
        cand = total[None, :] - penalty * np.abs(rows[:, None] - rows[None, :])   # [to, from]
        arg = np.argmax(cand, axis=1)
        s = np.nan_to_num(score[lo:hi, c], nan=0.0)
        total = cand[np.arange(len(rows)), arg] + s
        back.append(arg)
    path = [int(np.argmax(total))]
    for c in range(score.shape[1] - 1, 0, -1):
        path.append(int(back[c][path[-1]]))
    return rows[np.array(path[::-1])]


def signal_bounds(binary: np.ndarray, min_run: int) -> tuple[np.ndarray, np.ndarray]:
    """First row of the first run of min_run set pixels from the top, last row of the first from the bottom."""
    tops, bottoms = [], []
    for column in binary.T:
        runs = [r for r in range(len(column) - min_run + 1) if column[r:r + min_run].all()]
        tops.append(runs[0] if runs else -1)
        bottoms.append(runs[-1] + min_run - 1 if runs else -1)
    return np.array(tops), np.array(bottoms)


def first_echo_level(trace: np.ndarray, width: int) -> np.ndarray:
    """Trailing mean over ``width`` samples of the 3-sample median of |trace| (edges replicated)."""
    a = np.abs(trace.astype(float))
    padded = np.r_[a[0], a, a[-1]]
    med = np.median(np.stack([padded[:-2], padded[1:-1], padded[2:]]), axis=0)
    csum = np.cumsum(med)
    out = csum.copy()
    out[width:] = csum[width:] - csum[:-width]
    return out / width


def fuse(valid, crust, measured_mm, d_th=1.0, cell=0.1, density=1920.0, weights="normalised", *, column_mm=None,
         weight=None, variance_mm2=None):
    """method.md §4 by neighbour search over every pair of cells; ``column_mm`` (default: the thickness) is
    extrapolated as the thickness is and gives the mass; ``weight`` (default 1) multiplies the cone of a
    measured cell (normalised weights only); ``variance_mm2`` gives the extrapolation's picking sigma."""
    nx, ny = valid.shape
    column_mm = measured_mm if column_mm is None else column_mm
    weight = np.ones((nx, ny)) if weight is None else weight
    variance_mm2 = np.full((nx, ny), np.nan) if variance_mm2 is None else variance_mm2
    out = {k: np.full((nx, ny), np.nan) for k in ("thickness_mm", "cover_pct", "mass_kg_m2", "thickness_sigma_mm")}
    cells = [(i, j) for i in range(nx) for j in range(ny) if valid[i, j]]

    def near(i, j):
        return [(a, b) for a, b in cells if np.hypot(a - i, b - j) * cell <= d_th + 1e-9]

    thickness, column, sigma = np.zeros((nx, ny)), np.zeros((nx, ny)), np.zeros((nx, ny))
    for i, j in cells:
        if not crust[i, j]:
            continue
        js = [(a, b) for a, b in near(i, j) if crust[a, b] and np.isfinite(measured_mm[a, b])]
        # window of influence over all cells (valid or not) holding a measurement
        w = [(1 - np.hypot(a - i, b - j) * cell / d_th) * (weight[a, b] if weights == "normalised" else 1.0)
             for a, b in js]
        if not js:
            thickness[i, j] = column[i, j] = np.nan if weights == "normalised" else 0.0      # eq. 3.16: 0 otherwise
            sigma[i, j] = np.nan
        else:
            den = sum(w) if weights == "normalised" else len(js)
            thickness[i, j] = sum(wk * measured_mm[a, b] for wk, (a, b) in zip(w, js)) / den
            column[i, j] = sum(wk * column_mm[a, b] for wk, (a, b) in zip(w, js)) / den
            sigma[i, j] = np.sqrt(sum(wk * wk * variance_mm2[a, b] for wk, (a, b) in zip(w, js))) / den
    for i, j in cells:
        J = near(i, j)
        out["thickness_mm"][i, j] = thickness[i, j]
        out["thickness_sigma_mm"][i, j] = sigma[i, j]
        out["cover_pct"][i, j] = 100 * sum(crust[a, b] for a, b in J) / len(J)
        known = [(a, b) for a, b in J if np.isfinite(column[a, b])]
        out["mass_kg_m2"][i, j] = density * sum(column[a, b] / 1000 for a, b in known) / len(known) if known else np.nan
    return out


def despike(amplitude: np.ndarray, ratio: float, floor: float) -> np.ndarray:
    """One-sample spikes -> mean of the neighbours (the definition the numba kernel follows)."""
    a = np.asarray(amplitude, float)
    out = a.copy()
    mid = np.abs(a[:, 1:-1])
    spike = (mid > floor) & (mid > ratio * np.abs(a[:, :-2])) & (mid > ratio * np.abs(a[:, 2:]))
    out[:, 1:-1] = np.where(spike, 0.5 * (a[:, :-2] + a[:, 2:]), a[:, 1:-1])
    return out


def csd_direct(amplitude: np.ndarray, starts, n_out: int, shift: int, kernel: np.ndarray) -> np.ndarray:
    """|sum_m x[k + m] kernel[m]| for window starts k = starts[p] + j * shift, taps summed in order m = 0, 1, ...
    (zeros outside the record): the sum the CSD kernel must give to the last bit."""
    import math

    out = np.empty((len(amplitude), n_out))
    for p, trace in enumerate(amplitude):
        for j in range(n_out):
            re = im = 0.0
            for m in range(len(kernel)):
                k = starts[p] + j * shift + m
                if 0 <= k < len(trace):
                    re += float(trace[k]) * kernel[m].real
                    im += float(trace[k]) * kernel[m].imag
            out[p, j] = math.sqrt(re * re + im * im)
    return out
