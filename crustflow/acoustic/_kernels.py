"""Numba kernels of the acoustic stage."""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._numba import njit


SCRATCH_PINGS = 64             # pings per block of a kernel that reuses its scratch arrays


@njit
def _median3(a, b, c):
    return max(min(a, b), min(max(a, b), c))


@njit
def _median5(a, b, c, d, e):
    """Median of five (the seven compare-exchanges of Devillard's opt_med5)."""
    a, b = min(a, b), max(a, b)
    d, e = min(d, e), max(d, e)
    a, d = min(a, d), max(a, d)
    b, e = min(b, e), max(b, e)
    b, c = min(b, c), max(b, c)
    c, d = min(c, d), max(c, d)
    return max(b, c)


@njit(parallel=True)
def csd_envelope(amplitude, roi_start, n_out, x_shift, kernel_re, kernel_im, out):
    """Band-limited cross-correlation envelope of each ping's region of interest (method.md §3.1).

    For window start k = roi_start + j * x_shift, out[p, j] = |sum_m x[k + m] g*[m]|
    with g the band-limited analytic reference pulse over one window
    (kernel = g*): the sum of the complex band components of the window's
    cross spectrum with the pulse, i.e. the band-limited correlation at lag k.
    Windows running past the record read zeros.
    """
    n_pings, n_samples = amplitude.shape
    width = len(kernel_re)
    lanes = n_out + (width + x_shift - 1) // x_shift
    for p in prange(n_pings):
        # phase[q, i] = x[roi_start + i * x_shift + q] (zero outside the record), so that the window at output j
        # reads phase[m % x_shift, j + m // x_shift]: the loop over j is contiguous, and each output still sums
        # its taps in the order m = 0, 1, ... (the same floating-point result as a loop over m per output)
        phase = np.zeros((x_shift, lanes))
        for q in range(x_shift):
            for i in range(lanes):
                idx = roi_start[p] + i * x_shift + q
                if 0 <= idx < n_samples:
                    phase[q, i] = amplitude[p, idx]
        re = np.zeros(n_out)
        im = np.zeros(n_out)
        for m in range(width):
            row = phase[m % x_shift]
            off = m // x_shift
            k_re, k_im = kernel_re[m], kernel_im[m]
            for j in range(n_out):
                v = row[off + j]
                re[j] += v * k_re
                im[j] += v * k_im
        for j in range(n_out):
            out[p, j] = math.sqrt(re[j] * re[j] + im[j] * im[j])


@njit
def viterbi_track(score, penalty, lo, hi):
    """Row of maximum total score per column, with a cost ``penalty`` per row of change between columns.

    score : (rows, cols); columns with no finite score carry the track through.
    The best predecessor under an L1 penalty, max_q total[q] - penalty |q - r|, is found for every r
    in two linear sweeps (a distance transform), so a column costs O(rows), not O(rows^2).
    Returns (cols,) int rows within [lo, hi).
    """
    rows, cols = score.shape
    span = hi - lo
    total = np.zeros(span)
    back = np.zeros((cols, span), np.int64)
    fwd = np.empty(span)
    fwd_arg = np.empty(span, np.int64)
    for c in range(cols):
        # forward sweep: best over q <= r; backward sweep: best over q >= r
        fwd[0], fwd_arg[0] = total[0], 0
        for r in range(1, span):
            carried = fwd[r - 1] - penalty
            if total[r] > carried:
                fwd[r], fwd_arg[r] = total[r], r
            else:
                fwd[r], fwd_arg[r] = carried, fwd_arg[r - 1]
        new = np.empty(span)
        bwd, bwd_arg = total[span - 1], span - 1
        for r in range(span - 1, -1, -1):
            if r < span - 1:
                carried = bwd - penalty
                if total[r] >= carried:
                    bwd, bwd_arg = total[r], r
                else:
                    bwd = carried
            if bwd > fwd[r]:
                best, arg = bwd, bwd_arg
            else:
                best, arg = fwd[r], fwd_arg[r]
            s = score[lo + r, c]
            new[r] = best + (s if np.isfinite(s) else 0.0)
            back[c, r] = arg
        total = new
    path = np.empty(cols, np.int64)
    r = int(np.argmax(total))
    for c in range(cols - 1, -1, -1):
        path[c] = lo + r
        r = back[c, r]
    return path


@njit(parallel=True)
def signal_bounds(binary, usable, min_run, top, bottom):
    """Per ping (column of ``binary`` (row, ping)): first row of the first run of at least ``min_run`` set
    pixels from the top, and last row of the first such run from the bottom (-1 where none)."""
    rows, n = binary.shape
    for p in prange(n):
        top[p] = -1
        bottom[p] = -1
        if not usable[p]:
            continue
        run = 0
        for r in range(rows):
            run = run + 1 if binary[r, p] else 0
            if run >= min_run:
                top[p] = r - min_run + 1
                break
        run = 0
        for r in range(rows - 1, -1, -1):
            run = run + 1 if binary[r, p] else 0
            if run >= min_run:
                bottom[p] = r + min_run - 1
                break


@njit(parallel=True)
def seafloor_peaks(csd, start, search_rows, usable, peak_row, peak_sub):
    """Per usable ping (row of ``csd`` (ping, row)): the strongest row within ``start[p] .. start[p] +
    search_rows - 1`` (the first of equals, as ``np.argmax``), and that row refined by a parabola through it
    and its neighbours where they bend down (``picking.subpixel``); others are left as they are."""
    n, rows = csd.shape
    for p in prange(n):
        if not usable[p]:
            continue
        r = start[p]
        for k in range(start[p] + 1, min(start[p] + search_rows, rows)):
            if csd[p, k] > csd[p, r]:
                r = k
        peak_row[p] = r
        peak_sub[p] = float(r)
        if 0 < r < rows - 1:
            a, b, c = csd[p, r - 1], csd[p, r], csd[p, r + 1]
            denom = a - 2 * b + c
            if denom < 0:
                peak_sub[p] = r + 0.5 * (a - c) / denom


@njit
def _echo_onset(row, width, noise_samples, fraction, clip_counts, magnitude, total):
    """One record's first strong echo (see :func:`first_echo`): (onset, strongest level, noise level, largest
    |sample|, samples at or above ``clip_counts`` in magnitude). ``magnitude`` (int32) and ``total`` (int64)
    are scratch of at least ``len(row)``.

    The record holds integer counts (at most 16 bits), so |a|, its 3-sample median and the running sums of the
    median are integers: summed as integers, they are exactly the floating-point sums of the plain form (a
    moving sum of the median, rising and falling sample by sample), and each level is the same sum over
    ``width``. Short loops without a chain of floating-point additions run several times faster (#18).
    """
    m = len(row)
    if m == 0:
        return 0, 0.0, 0.0, 0.0, 0
    largest, clipped = 0, 0
    for k in range(m):
        magnitude[k] = abs(np.int32(row[k]))     # in 32 bits: |-32768| is 32768 (an int16 abs wraps it)
        largest = max(largest, magnitude[k])
        clipped += magnitude[k] >= clip_counts
    total[0] = _median3(magnitude[0], magnitude[0], magnitude[min(1, m - 1)])
    for k in range(1, m - 1):
        total[k] = _median3(magnitude[k - 1], magnitude[k], magnitude[k + 1])
    if m > 1:
        total[m - 1] = _median3(magnitude[m - 2], magnitude[m - 1], magnitude[m - 1])
    for k in range(1, m):                         # cumulative sum of the medians
        total[k] += total[k - 1]
    best = 0
    for k in range(m):
        best = max(best, _moving_sum(total, k, width))
    noise = 0.0
    noise_end = min(noise_samples, m)
    for k in range(width, noise_end):
        noise += _moving_sum(total, k, width) / width
    noise /= max(1, noise_end - width)
    strongest = best / width
    onset = 0
    for k in range(m):
        if _moving_sum(total, k, width) / width >= fraction * strongest:
            onset = k                             # the echo has begun by k (within one averaging width)
            break
    return onset, strongest, noise, float(largest), clipped


@njit
def _moving_sum(total, k, width):
    """The sum of the last ``width`` values up to k (fewer at the start) from their cumulative sum ``total``."""
    return total[k] - total[k - width] if k >= width else total[k]


@njit(parallel=True)
def first_echo(amplitude, width, noise_samples, fraction, onset, peak_level, noise_level):
    """First strong echo of each ping.

    |amplitude| is despiked by a 3-sample median (shot noise is one sample
    wide), averaged over ``width`` samples; the onset is the first sample whose
    level reaches ``fraction`` of the strongest level. The noise level is the
    mean level of the first ``noise_samples`` samples (before any echo).
    """
    for p in prange(len(amplitude)):
        magnitude, total = np.empty(amplitude.shape[1], np.int32), np.empty(amplitude.shape[1], np.int64)
        onset[p], peak_level[p], noise_level[p], _, _ = _echo_onset(amplitude[p], width, noise_samples, fraction, np.inf,
                                                                    magnitude, total)


@njit(parallel=True)
def echo_search(amplitude, blank, width, noise_samples, fraction, clip_counts, onset, peak_level, noise_level,
                largest, clipped):
    """:func:`first_echo` of each record after its first ``blank`` samples, and in the same pass over the record
    the largest |sample| and the number of samples at or above ``clip_counts`` in magnitude (whole record)."""
    n, m = amplitude.shape
    for b in prange((n + SCRATCH_PINGS - 1) // SCRATCH_PINGS):     # scratch allocated once per block of pings
        magnitude, total = np.empty(m, np.int32), np.empty(m, np.int64)
        for p in range(b * SCRATCH_PINGS, min(n, (b + 1) * SCRATCH_PINGS)):
            row = amplitude[p]
            big, count = 0.0, 0
            for k in range(blank):
                v = abs(float(row[k]))
                big = max(big, v)
                count += v >= clip_counts
            o, strongest, noise, after_big, after_count = _echo_onset(row[blank:], width, noise_samples, fraction,
                                                                      clip_counts, magnitude, total)
            onset[p], peak_level[p], noise_level[p] = o + blank, strongest, noise
            largest[p], clipped[p] = max(big, after_big), count + after_count


@njit
def despike(amplitude, ratio, floor, out):
    """Shot-noise spikes (one sample wide) replaced by the mean of their neighbours (:func:`despike_window`
    over the whole record)."""
    despike_window(amplitude, np.zeros(len(amplitude), np.int64), ratio, floor, out)


@njit(parallel=True)
def despike_window(amplitude, start, ratio, floor, out):
    """The samples ``start[p] .. start[p] + out.shape[1] - 1`` of each ping (zero outside the record), with
    shot-noise spikes (one sample wide) replaced by the mean of their neighbours.

    A sample is a spike when its magnitude exceeds ``ratio`` times both neighbours' and ``floor`` (counts);
    a 200 kHz echo sampled at 2 MHz changes by at most ~60 % from one sample to the next, so echoes stay.
    The first and last sample of the window are kept as they are.
    """
    n, m = amplitude.shape
    span = out.shape[1]
    for p in prange(n):
        piece = np.zeros(span)
        for k in range(span):
            idx = start[p] + k
            if 0 <= idx < m:
                piece[k] = amplitude[p, idx]
        out[p, 0] = piece[0]
        out[p, span - 1] = piece[span - 1]
        for k in range(1, span - 1):
            a, b, c = piece[k - 1], piece[k], piece[k + 1]
            if abs(b) > floor and abs(b) > ratio * abs(a) and abs(b) > ratio * abs(c):
                out[p, k] = 0.5 * (a + c)
            else:
                out[p, k] = b


@njit(parallel=True)
def median_filter(padded, size0, size1, out):
    """Median over a (size0, size1) window (both odd) of each pixel of ``out``; ``padded`` is the input with
    size0 // 2 and size1 // 2 pixels added on each side (mirrored as scipy.ndimage's ``reflect`` mode does).

    A 3x3 window is the median of three sorted columns: med3(max of the minima, med3 of the medians, min of
    the maxima), exact (the network of Paeth's median of 9), with each column sorted once per row; 3x1 the
    median of three, 5x1 a network of seven compare-exchanges. Other windows are gathered and insertion-sorted (a handful of
    samples: scipy's rank filter is generic over any footprint)."""
    rows, cols = out.shape
    k = size0 * size1
    for r in prange(rows):
        if size0 == 3 and size1 == 3:
            lo = np.empty(cols + 2)
            mid = np.empty(cols + 2)
            hi = np.empty(cols + 2)
            for c in range(cols + 2):
                a, b, d = padded[r, c], padded[r + 1, c], padded[r + 2, c]
                lo[c] = min(min(a, b), d)
                hi[c] = max(max(a, b), d)
                mid[c] = _median3(a, b, d)
            for c in range(cols):
                out[r, c] = _median3(max(max(lo[c], lo[c + 1]), lo[c + 2]), _median3(mid[c], mid[c + 1], mid[c + 2]),
                                     min(min(hi[c], hi[c + 1]), hi[c + 2]))
            continue
        if size0 == 3 and size1 == 1:
            for c in range(cols):
                out[r, c] = _median3(padded[r, c], padded[r + 1, c], padded[r + 2, c])
            continue
        if size0 == 5 and size1 == 1:
            for c in range(cols):
                out[r, c] = _median5(padded[r, c], padded[r + 1, c], padded[r + 2, c], padded[r + 3, c], padded[r + 4, c])
            continue
        window = np.empty(k)
        for c in range(cols):
            n = 0
            for a in range(size0):
                for b in range(size1):
                    v = padded[r + a, c + b]
                    j = n
                    while j > 0 and window[j - 1] > v:
                        window[j] = window[j - 1]
                        j -= 1
                    window[j] = v
                    n += 1
            out[r, c] = window[k // 2]


@njit(parallel=True)
def _line_pass(binary, size, erode, out):
    """Along each row: a dilation (any pixel set) or an erosion (all pixels set, outside the array unset) by a
    line of ``size`` pixels, centred as scipy.ndimage centres a structuring element (mirrored for a dilation),
    by a running count of the set pixels in the window."""
    half = size // 2
    lo = -half if erode else -half + (1 - size % 2)
    hi = lo + size - 1
    need = size if erode else 1
    rows, n = binary.shape
    for i in prange(rows):
        total = 0
        for j in range(max(lo, 0), min(hi, n - 1) + 1):
            total += binary[i, j]
        for j in range(n):
            out[i, j] = total >= need
            if 0 <= j + lo < n:
                total -= binary[i, j + lo]
            if j + hi + 1 < n:
                total += binary[i, j + hi + 1]


@njit
def binary_closing(binary, size0, size1, out):
    """Closing by a (size0, size1) rectangle as ``scipy.ndimage.binary_closing(binary, np.ones((size0, size1)))``
    gives it (border value 0): a rectangle is separable, so the dilation is one pass along the rows and one
    along the columns (of the transposed mask), and so is the erosion (whose two passes commute); each pass is a
    running count, a few operations per pixel whatever the rectangle's size."""
    a = np.empty(binary.shape, np.bool_)
    _line_pass(binary, size1, False, a)
    at = np.ascontiguousarray(a.T)
    bt = np.empty(at.shape, np.bool_)
    _line_pass(at, size0, False, bt)
    _line_pass(bt, size0, True, at)
    b = np.ascontiguousarray(at.T)
    _line_pass(b, size1, True, out)


@njit
def cell_bounds(x, y, cell_size):
    """(smallest, largest) cell index along x and along y of points (x, y) on the grid of ``cell_size``."""
    ix_lo = iy_lo = np.iinfo(np.int64).max
    ix_hi = iy_hi = np.iinfo(np.int64).min
    for i in range(len(x)):
        ix, iy = np.int64(math.floor(x[i] / cell_size)), np.int64(math.floor(y[i] / cell_size))
        ix_lo, ix_hi = min(ix_lo, ix), max(ix_hi, ix)
        iy_lo, iy_hi = min(iy_lo, iy), max(iy_hi, iy)
    return ix_lo, ix_hi, iy_lo, iy_hi


@njit
def cell_sums(x, y, z, cell_size, ix0, iy0, count, total):
    """Number of points and sum of z per cell of the grid patch starting at cell (ix0, iy0), summed in the
    points' order (as ``np.bincount`` does, so the sums are the same to the last bit)."""
    for i in range(len(x)):
        a = np.int64(math.floor(x[i] / cell_size)) - ix0
        b = np.int64(math.floor(y[i] / cell_size)) - iy0
        count[a, b] += 1
        total[a, b] += z[i]


@njit(parallel=True)
def depth_window(csd, start, use, out):
    """``out[r, p] = csd[p, start[p] + r]`` for the pings ``use`` (0 outside the record and for the others): each
    ping's rows below its seafloor peak as columns of a (depth row, ping) frame."""
    rows, n = out.shape
    samples = csd.shape[1]
    for r in prange(rows):
        for p in range(n):
            k = start[p] + r
            out[r, p] = csd[p, k] if use[p] and 0 <= k < samples else 0.0
