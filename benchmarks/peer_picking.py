"""The stacked picker of the acoustic peer (``benchmarks.peer_acoustic``, issue #18), written plainly: the
interface track of one frame's spatial frame (depth rows, trace columns) as method.md's step 5 and issue 14
describe it, with numpy and scipy.ndimage only (no crustflow picking function, no numba).

- the frame stacked over ``stack_m`` of trace and its SNR over the stacked pre-echo noise;
- prominent depth peaks standing ``min_interface_snr`` over that noise, a Viterbi track through the crust
  columns' peaks (an L1 continuity penalty), each column's strongest peak within ``peak_search_px`` of it;
- a pick stands where ``stack_min_support`` of the crust columns within ``track_support_m`` are picked within
  ``peak_search_px`` rows of its depth (isolated clutter picks in a silent stretch are not an interface);
- a gap of at most ``stack_bridge_m`` between ends within ``peak_search_px`` rows of each other is stacked again
  from the gap's own columns over each of ``stack_long_m`` in turn; a silent column takes its strongest peak
  within ``peak_search_px`` rows of the row joining the gap's ends.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage


def peak_map(v: np.ndarray, allowed: np.ndarray, k: int) -> np.ndarray:
    """Local maxima along depth valued by their prominence over the higher flank minimum within k rows."""
    is_max = np.zeros(v.shape, bool)
    is_max[1:-1] = (v[1:-1] > v[:-2]) & (v[1:-1] >= v[2:])
    padded = np.pad(v, ((k, k), (0, 0)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, k, axis=0)              # (rows + k + 1, cols, k)
    above, below = windows[:len(v)].min(-1), windows[k + 1:k + 1 + len(v)].min(-1)
    return np.where(is_max & allowed[:, None], np.maximum(v - np.maximum(above, below), 0.0), 0.0)


def window_row(values: np.ndarray, centre: int, col: int, w: int) -> int:
    """The row of the strongest ``values[:, col]`` within ``centre +- w`` rows, -1 where none is above 0."""
    lo = max(centre - w, 0)
    window = values[lo:centre + w + 1, col]
    return lo + int(np.argmax(window)) if len(window) and window.max() > 0 else -1


def viterbi_rows(peaks: np.ndarray, allowed: np.ndarray, c) -> np.ndarray:
    """Row per column: a Viterbi track through the peak score (L1 continuity penalty), then the strongest
    peak within ``peak_search_px`` of it (-1 where none)."""
    out = np.full(peaks.shape[1], -1)
    if not peaks.any():
        return out
    lo, hi = np.flatnonzero(allowed)[[0, -1]] + [0, 1]
    score = np.log1p(peaks / np.median(peaks[peaks > 0]))[lo:hi]
    cost = c.viterbi_penalty * np.abs(np.arange(hi - lo)[:, None] - np.arange(hi - lo)[None, :])   # (row, from)
    total, back = np.zeros(hi - lo), np.zeros(score.shape, int).T
    for col in range(score.shape[1]):
        options = total[None, :] - cost
        back[col] = np.argmax(options, axis=1)
        total = options[np.arange(hi - lo), back[col]] + score[:, col]
    track = np.empty(score.shape[1], int)
    track[-1] = np.argmax(total)
    for col in range(score.shape[1] - 1, 0, -1):
        track[col - 1] = back[col, track[col]]
    for col in np.flatnonzero(peaks.any(axis=0)):
        out[col] = window_row(peaks, lo + track[col], col, c.peak_search_px)
    return out


def stack(frame: np.ndarray, cols: int, use: np.ndarray) -> np.ndarray:
    """Mean over ``cols`` columns of trace of the ``use`` columns only; a column with none of them within reach
    keeps its own values."""
    if use.all():
        return ndimage.uniform_filter1d(frame, cols, axis=1, mode="nearest")
    weight = ndimage.uniform_filter1d(use[None, :].astype(float), cols, axis=1, mode="nearest")[0]
    inside = weight > 1e-9
    summed = ndimage.uniform_filter1d(frame * use[None, :], cols, axis=1, mode="nearest")
    return np.where(inside, summed / np.where(inside, weight, 1.0), frame)


def stacked_snr(spatial: np.ndarray, quiet: np.ndarray, length_m: float, use: np.ndarray, c) -> tuple:
    """The spatial frame stacked over ``length_m`` of trace and its SNR: the excess over the median of the same
    columns' stacked pre-echo rows, in their standard deviation (smoothed over 5 stack lengths)."""
    cols = max(1, int(round(length_m / c.trace_step_m)))
    stacked, quiet = stack(spatial, cols, use), stack(quiet, cols, use)
    sigma = stack(np.std(quiet, axis=0)[None, :], 5 * cols, use)[0] + 1e-9
    return stacked, (stacked - np.median(quiet, axis=0)[None, :]) / sigma[None, :]


def interface_peaks(snr: np.ndarray, allowed: np.ndarray, c) -> np.ndarray:
    """Prominent depth peaks of the SNR frame that stand ``min_interface_snr`` over the noise (0 elsewhere)."""
    return np.where(snr >= c.min_interface_snr, peak_map(snr, allowed, c.prominence_rows), 0.0)


def neighbours(values: np.ndarray, half: int, fill) -> np.ndarray:
    """(column, 2 half + 1): each column's neighbours within ``half`` columns, ``fill`` beyond the frame."""
    return np.lib.stride_tricks.sliding_window_view(np.pad(values, half, constant_values=fill), 2 * half + 1)


def crust_track(peaks: np.ndarray, crust: np.ndarray, allowed: np.ndarray, c) -> np.ndarray:
    """Row of the interface per crust column on the short stack's Viterbi track (-1 where none), kept where
    ``min_track_support`` of the crust columns within ``track_support_m`` have a pick, and
    ``stack_min_support`` of them a pick within ``peak_search_px`` rows of this one's depth."""
    rows = viterbi_rows(peaks * crust[None, :], allowed, c)
    half = max(1, int(round(c.track_support_m / c.trace_step_m / 2)))
    near_crust = neighbours(crust, half, False)
    total = np.maximum(near_crust.sum(axis=1).astype(float), 1.0)
    near_rows = neighbours(np.where(crust, rows, -1), half, -1)
    support = ((near_rows >= 0) & near_crust).sum(axis=1) / total
    rows = np.where(crust & (support >= c.min_track_support), rows, -1)
    near_rows = neighbours(rows, half, -1)
    same_depth = (near_rows >= 0) & near_crust & (np.abs(near_rows - rows[:, None]) <= c.peak_search_px)
    return np.where((rows >= 0) & (same_depth.sum(axis=1) / total >= c.stack_min_support), rows, -1)


def bridging_rows(rows: np.ndarray, max_gap: int, max_step: int) -> np.ndarray:
    """Per silent column, the row joining the picked columns on either side of its gap where they are at most
    ``max_gap`` columns apart and within ``max_step`` rows of each other (or the one side's row within
    ``max_gap // 2`` of a frame end); -1 where picked or not bridged."""
    n, col = len(rows), np.arange(len(rows))
    if not (rows >= 0).any():
        return np.full(n, -1)
    left = np.maximum.accumulate(np.where(rows >= 0, col, -1))                    # last picked column at or before
    right = np.minimum.accumulate(np.where(rows >= 0, col, n)[::-1])[::-1]        # first picked at or after
    r_left, r_right = rows[np.clip(left, 0, n - 1)], rows[np.clip(right, 0, n - 1)]
    both = (left >= 0) & (right < n) & (right - left <= max_gap) & (np.abs(r_right - r_left) <= max_step)
    slope = (r_right - r_left) / np.maximum(right - left, 1)
    guide = np.where(both, slope * (col - left) + r_left, -1.0)                   # np.interp's arithmetic
    guide = np.where((left < 0) & (right < n) & (right - col <= max_gap // 2), r_right, guide)
    guide = np.where((right == n) & (left >= 0) & (col - left <= max_gap // 2), r_left, guide)
    return np.where(rows < 0, np.rint(guide), -1).astype(int)


def bridged_track(spatial: np.ndarray, quiet: np.ndarray, allowed: np.ndarray, crust: np.ndarray, c) -> tuple:
    """The crust columns' interface over the ``stack_m`` stack, then the gaps of at most ``stack_bridge_m``
    between ends that agree restacked from the gap's own columns over each of ``stack_long_m`` in turn: a
    silent column takes its strongest peak within ``peak_search_px`` of the row joining the ends. Returns (row,
    stacked frame, SNR frame, stack length in m per column; NaN where no row)."""
    stacked, snr = stacked_snr(spatial, quiet, c.stack_m, np.ones(len(crust), bool), c)
    rows = crust_track(interface_peaks(snr, allowed, c), crust, allowed, c)
    length_m = np.where(rows >= 0, c.stack_m, np.nan)
    guide = bridging_rows(rows, int(round(c.stack_bridge_m / c.trace_step_m)), c.peak_search_px)
    gap = crust & (guide >= 0)
    for long_m in c.stack_long_m:
        silent = np.flatnonzero(gap & (rows < 0))
        if len(silent) == 0:
            break
        stacked_k, snr_k = stacked_snr(spatial, quiet, long_m, gap, c)
        peaks = interface_peaks(snr_k, allowed, c)
        for col in silent:
            rows[col] = window_row(peaks, guide[col], col, c.peak_search_px)
            if rows[col] >= 0:
                stacked[:, col], snr[:, col], length_m[col] = stacked_k[:, col], snr_k[:, col], long_m
    return rows, stacked, snr, length_m
