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
         weight=None, variance_mm2=None, shared=0.0, correlation_m=0.5, variogram=None, sound_speed_rel_sd=0.0,
         local_prior=np.inf):
    """method.md §4 by neighbour search over every pair of cells; ``column_mm`` (default: the thickness) is
    extrapolated as the thickness is and gives the mass; ``weight`` (default 1) multiplies the cone of a
    measured cell (normalised weights only); ``variance_mm2`` gives the extrapolation's picking sigma, the errors
    of two measured cells d apart correlated by ``shared exp(-d / correlation_m)`` (every pair summed); with
    ``variogram`` = (sill, length_m) the sigma also holds the interpolation variance
    ``2 sum_a a_a g(d_ak) - sum_ab a_a a_b g(d_ab)`` (``a`` the cone x weight normalised, ``g`` the exponential
    semivariogram) times the window's own spread over the variogram's (``local_prior``, see
    ``crustflow.fusion.sigma_map.local_scale``), and ``(sound_speed_rel_sd x thickness)^2``."""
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
            u = [wk * np.sqrt(variance_mm2[a, b]) for wk, (a, b) in zip(w, js)]
            total = sum(uk * uk for uk in u)
            for k, (a, b) in enumerate(js):
                for m, (c, d) in enumerate(js):
                    if k != m:
                        total += shared * np.exp(-np.hypot(a - c, b - d) * cell / correlation_m) * u[k] * u[m]
            variance = total / den ** 2 + (sound_speed_rel_sd * thickness[i, j]) ** 2
            if variogram is not None:
                sill, length = variogram
                g = lambda d: sill * (1 - np.exp(-d * cell / length))       # noqa: E731
                c = [(1 - np.hypot(a - i, b - j) * cell / d_th) * (weight[a, b] if weights == "normalised" else 1.0)
                     for a, b in js]
                alpha = [ck / sum(c) for ck in c]
                to_k = sum(ak * g(np.hypot(a - i, b - j)) for ak, (a, b) in zip(alpha, js))
                pairs = sum(alpha[k] * alpha[m] * g(np.hypot(a - e, b - f)) for k, (a, b) in enumerate(js)
                            for m, (e, f) in enumerate(js))
                m_ = [measured_mm[a, b] for a, b in js]
                s2 = [variance_mm2[a, b] for a, b in js]
                spread = sum(ak * mk * mk for ak, mk in zip(alpha, m_)) - sum(ak * mk for ak, mk in zip(alpha, m_)) ** 2
                from_picks = sum(ak * sk for ak, sk in zip(alpha, s2)) - total / sum(c) ** 2
                observed = max(spread - from_picks, 0.0) / pairs if pairs > 0 else 1.0
                n = 1.0 / sum(ak * ak for ak in alpha)
                scale = 1.0 if not np.isfinite(local_prior) else (n * observed + local_prior) / (n + local_prior)
                variance += max(2 * to_k - pairs, 0.0) * scale
            sigma[i, j] = np.sqrt(variance)
    for i, j in cells:
        J = near(i, j)
        out["thickness_mm"][i, j] = thickness[i, j]
        out["thickness_sigma_mm"][i, j] = sigma[i, j]
        out["cover_pct"][i, j] = 100 * sum(crust[a, b] for a, b in J) / len(J)
        # density x cover x the mean column of the window's crust whose thickness is known; NaN when none is
        crust_j = [(a, b) for a, b in J if crust[a, b]]
        known = [(a, b) for a, b in crust_j if np.isfinite(column[a, b])]
        mean_column = sum(column[a, b] / 1000 for a, b in known) / len(known) if known else np.nan
        out["mass_kg_m2"][i, j] = density * len(crust_j) / len(J) * mean_column if crust_j else 0.0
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


# --- interface picking (crustflow/acoustic/picking.py): the numpy code and per-ping loops the kernels replaced ---

def peak_map(values: np.ndarray, allowed: np.ndarray, k: int) -> np.ndarray:
    """Prominence of local maxima along the rows over the higher flank minimum within k rows (edge-padded)."""
    is_max = np.zeros_like(values, bool)
    is_max[1:-1] = (values[1:-1] > values[:-2]) & (values[1:-1] >= values[2:])
    padded = np.pad(values, ((k, k), (0, 0)), mode="edge")
    rows = len(values)
    above_min = np.min([padded[k - j:k - j + rows] for j in range(1, k + 1)], axis=0)
    below_min = np.min([padded[k + j:k + j + rows] for j in range(1, k + 1)], axis=0)
    prominence = values - np.maximum(above_min, below_min)
    return np.where(is_max & allowed[:, None], np.maximum(prominence, 0.0), 0.0)


def window_peak(values: np.ndarray, centre, columns, w: int) -> np.ndarray:
    """Per i: lo + argmax of values[lo:centre + w + 1, column] if its max is above 0, else -1."""
    out = np.full(len(centre), -1)
    for i, (r, c) in enumerate(zip(centre, columns)):
        lo = max(int(r) - w, 0)
        window = values[lo:int(r) + w + 1, c]
        if window.size and window.max() > 0:
            out[i] = lo + int(np.argmax(window))
    return out


def depth_support(rows: np.ndarray, columns: np.ndarray, half: int, search: int) -> np.ndarray:
    """Share of the columns within half whose row lies within search rows of each column's, one offset at a time."""
    n = len(rows)
    padded = np.pad(np.where(columns, rows, -1), half, constant_values=-1)
    counted = np.pad(columns, half).astype(float)
    near, total = np.zeros(n), np.zeros(n)
    for d in range(2 * half + 1):
        other = padded[d:d + n]
        near += (other >= 0) & (np.abs(other - rows) <= search)
        total += counted[d:d + n]
    return np.where(rows >= 0, near / np.maximum(total, 1.0), 0.0)


def refine_pings(col_rows, column_of_ping, candidates, own_peaks, profile, corrected, noise_floor, lead_rows, v_res_m,
                 config):
    """picking.refine_pings as one Python loop over the candidate pings."""
    from crustflow.acoustic.picking import subpixel

    n = profile.shape[1]
    depth_mm, snr, ratio, reason = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, np.int8)
    w = config.peak_search_px
    for p in np.flatnonzero(candidates):
        r = col_rows[column_of_ping[p]]
        if r < 0:
            reason[p] = 4
            continue
        lo = max(r - w, 0)
        window = own_peaks[lo:r + w + 1, p]
        if window.max() <= 0:
            reason[p] = 4
            continue
        row = lo + int(np.argmax(window))
        snr[p] = profile[row, p] / noise_floor[p]
        if snr[p] < config.min_echo_snr:
            reason[p] = 5
            continue
        depth_mm[p] = (subpixel(corrected[:, p], row) - lead_rows) * v_res_m * 1000
        ratio[p] = profile[row, p] / max(profile[lead_rows, p], 1e-9)
    return depth_mm, snr, ratio, reason


def own_picks(out, candidates, column_of, col_rows, col_stack_m, stacked, snr, profiles, own, config, ping_cos=None) -> None:
    """picking.own_picks as one Python loop over the candidate pings (``ping_cos``: the frames' rows are normal to
    the seafloor, the ping's own profile along its beam)."""
    from crustflow.acoustic.picking import subpixel

    corrected, own_peaks = own
    lead, depth_m = profiles["lead_rows"], profiles["depth_m"]
    v_res_m = depth_m[1] - depth_m[0]
    w = config.peak_search_px
    for p in np.flatnonzero(candidates):
        c = column_of[p]
        r = col_rows[c]
        if r < 0:
            continue
        out["snr"][p] = snr[r, c]
        out["reason"][p] = 0
        out["stack_length_m"][p] = col_stack_m[c]
        cos = 1.0 if ping_cos is None else ping_cos[p]
        beam = int(np.rint(lead + (r - lead) / cos))
        lo = max(beam - w, 0)
        near = profiles["filtered"][lo:max(beam + w + 1, 0), p]          # the ping's own echo near the track row
        out["own_snr"][p] = (near.max() if near.size and near.max() > 0 else 0.0) / profiles["noise_floor"][p]
        window = own_peaks[lo:max(beam + w + 1, 0), p]
        row = lo + int(np.argmax(window)) if window.size and window.max() > 0 else -1
        if row >= 0 and profiles["filtered"][row, p] >= config.own_pick_snr * profiles["noise_floor"][p]:
            out["depth_mm"][p] = (subpixel(corrected[:, p], row) - lead) * v_res_m * 1000
            out["ratio"][p] = profiles["filtered"][row, p] / max(profiles["filtered"][lead, p], 1e-9)
        else:
            out["depth_mm"][p] = (subpixel(stacked[:, c], r) - lead) * v_res_m * 1000 / cos
            out["ratio"][p] = stacked[r, c] / max(stacked[lead, c], 1e-9)


def normal_rows(frame: np.ndarray, cos_refracted: np.ndarray, lead_rows: int) -> np.ndarray:
    """``picking.normal_rows`` as numpy had it: the beam rows each normal row reads, linear between two rows."""
    rows = frame.shape[0]
    source = lead_rows + (np.arange(rows)[:, None] - lead_rows) / np.asarray(cos_refracted, float)[None, :]
    source = np.clip(source, 0.0, rows - 1.0)
    below = np.minimum(np.floor(source).astype(np.int64), rows - 2) if rows > 1 else np.zeros(source.shape, np.int64)
    frac = source - below
    upper = np.minimum(below + 1, rows - 1)
    return np.take_along_axis(frame, below, axis=0) * (1 - frac) + np.take_along_axis(frame, upper, axis=0) * frac


def depth_window(csd: np.ndarray, start: np.ndarray, use: np.ndarray, rows: int) -> np.ndarray:
    """``_kernels.depth_window`` by numpy's fancy indexing, as ``thickness.depth_profiles`` had it."""
    src = start[None, :] + np.arange(rows)[:, None]
    inside = (src >= 0) & (src < csd.shape[1]) & use[None, :]
    return np.where(inside, csd[np.arange(len(csd))[None, :], np.clip(src, 0, csd.shape[1] - 1)], 0.0)
