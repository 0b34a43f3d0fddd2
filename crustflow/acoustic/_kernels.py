"""Numba kernels of the acoustic stage."""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._numba import njit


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
    for p in prange(n_pings):
        for j in range(n_out):
            k = roi_start[p] + j * x_shift
            re = 0.0
            im = 0.0
            for m in range(width):
                idx = k + m
                if 0 <= idx < n_samples:
                    v = amplitude[p, idx]
                    re += v * kernel_re[m]
                    im += v * kernel_im[m]
            out[p, j] = math.sqrt(re * re + im * im)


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
def first_echo(amplitude, width, noise_samples, fraction, onset, peak_level, noise_level):
    """First strong echo of each ping.

    |amplitude| is despiked by a 3-sample median (shot noise is one sample
    wide), averaged over ``width`` samples; the onset is the first sample whose
    level reaches ``fraction`` of the strongest level. The noise level is the
    mean level of the first ``noise_samples`` samples (before any echo).
    """
    n, m = amplitude.shape
    for p in prange(n):
        level = np.zeros(m)
        acc = 0.0
        for k in range(m):
            a = abs(float(amplitude[p, max(k - 1, 0)]))
            b = abs(float(amplitude[p, k]))
            c = abs(float(amplitude[p, min(k + 1, m - 1)]))
            med = max(min(a, b), min(max(a, b), c))
            acc += med
            if k >= width:
                k0 = k - width
                a0 = abs(float(amplitude[p, max(k0 - 1, 0)]))
                b0 = abs(float(amplitude[p, k0]))
                c0 = abs(float(amplitude[p, min(k0 + 1, m - 1)]))
                acc -= max(min(a0, b0), min(max(a0, b0), c0))
            level[k] = acc / width
        best = 0.0
        for k in range(m):
            if level[k] > best:
                best = level[k]
        noise = 0.0
        for k in range(width, min(noise_samples, m)):
            noise += level[k]
        noise /= max(1, min(noise_samples, m) - width)
        peak_level[p] = best
        noise_level[p] = noise
        onset[p] = 0
        for k in range(m):
            if level[k] >= fraction * best:
                onset[p] = k                      # the echo has begun by k (within one averaging width)
                break


@njit(parallel=True)
def despike(amplitude, ratio, floor, out):
    """Shot-noise spikes (one sample wide) replaced by the mean of their neighbours.

    A sample is a spike when its magnitude exceeds ``ratio`` times both neighbours' and ``floor`` (counts);
    a 200 kHz echo sampled at 2 MHz changes by at most ~60 % from one sample to the next, so echoes stay.
    """
    n, m = amplitude.shape
    for p in prange(n):
        out[p, 0] = amplitude[p, 0]
        out[p, m - 1] = amplitude[p, m - 1]
        for k in range(1, m - 1):
            a = float(amplitude[p, k - 1])
            b = float(amplitude[p, k])
            c = float(amplitude[p, k + 1])
            if abs(b) > floor and abs(b) > ratio * abs(a) and abs(b) > ratio * abs(c):
                out[p, k] = 0.5 * (a + c)
            else:
                out[p, k] = b
