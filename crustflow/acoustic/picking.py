"""The secondary reflection: depth peaks, the frame's pickers, and each ping's own pick (method.md §3.5-3.6)."""
from __future__ import annotations

import numpy as np

from ..config import Config
from ..errors import CrustflowError
from . import _kernels, _pick_kernels

# why a crust ping has no thickness (``no_thickness_reason``); 0: it has one
REASONS = {0: "measured", 1: "not crust", 2: "no seafloor echo", 3: "bad pose", 4: "no interface on the track",
           5: "interface too weak", 6: "beyond the critical angle", 7: "at a class boundary without its own crust echo"}


def subpixel(column: np.ndarray, r: int) -> float:
    """Parabolic refinement of a peak at row r."""
    if 0 < r < len(column) - 1:
        a, b, c = column[r - 1], column[r], column[r + 1]
        denom = a - 2 * b + c
        if denom < 0:
            return r + 0.5 * (a - c) / denom
    return float(r)


def subpixel_rows(frame: np.ndarray, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """:func:`subpixel` of ``frame[:, columns[i]]`` at ``rows[i]`` for each i."""
    out = np.empty(len(rows))
    _pick_kernels.subpixel_at(frame, np.asarray(rows, np.int64), np.asarray(columns, np.int64), out)
    return out


def window_peak(values: np.ndarray, centre: np.ndarray, columns: np.ndarray, w: int) -> np.ndarray:
    """Per i, the row of the strongest ``values[:, columns[i]]`` within ``centre[i] +- w`` rows, -1 where no value
    there is above 0 (the first of equal values)."""
    out = np.empty(len(centre), np.int64)
    _pick_kernels.window_argmax(values, np.asarray(centre, np.int64), np.asarray(columns, np.int64), w, out)
    return out


def peak_map(values: np.ndarray, allowed: np.ndarray, prominence_rows: int) -> np.ndarray:
    """Local maxima along depth (rows) within the allowed rows, valued by their prominence over the higher of
    the two flank minima within ``prominence_rows`` (a bump on the seafloor echo's decaying tail is a maximum
    too, but barely prominent; the thesis values a peak by its height)."""
    out = np.empty_like(values)
    _pick_kernels.peak_map(values, np.asarray(allowed, bool), prominence_rows, out)
    return out


def pick_frame(peaks: np.ndarray, allowed: np.ndarray, picker: str, config: Config) -> np.ndarray:
    """Row of the secondary reflection per column of the spatial frame (-1 where none)."""
    cols = peaks.shape[1]
    if cols == 0 or not peaks.any():
        return np.full(cols, -1)
    rows_allowed = np.flatnonzero(allowed)
    lo, hi = rows_allowed[0], rows_allowed[-1] + 1
    if picker == "viterbi":
        return _viterbi(peaks, lo, hi, config)
    return _hough(peaks, lo, hi, config)


def _viterbi(peaks: np.ndarray, lo: int, hi: int, config: Config) -> np.ndarray:
    """A dynamic-programming track through the peak map with a continuity penalty; each column's pick is its
    strongest peak within ``peak_search_px`` of the track."""
    w = config.peak_search_px
    out = np.full(peaks.shape[1], -1)
    positive = peaks > 0
    score = np.zeros_like(peaks)                        # the log only where there are peaks (a few % of the frame)
    score[positive] = np.log1p(peaks[positive] / np.median(peaks[positive]))
    track = _kernels.viterbi_track(np.ascontiguousarray(score), config.viterbi_penalty, lo, hi)
    columns = np.flatnonzero(peaks.any(axis=0))
    out[columns] = window_peak(peaks, track[columns], columns, w)
    return out


def _hough(peaks: np.ndarray, lo: int, hi: int, config: Config) -> np.ndarray:
    """The thesis: progressive probabilistic Hough for candidate depths, the cost of eq. 3.14 for the frame's
    mean depth tau, each column's strongest peak within +-w rows of tau (eq. 3.15)."""
    from skimage.transform import probabilistic_hough_line

    out = np.full(peaks.shape[1], -1)
    w = config.peak_search_px
    lines = probabilistic_hough_line(peaks > 0, threshold=10,
                                     line_length=max(2, int(round(config.hough_min_length_m / config.trace_step_m))),
                                     line_gap=int(round(config.hough_max_gap_m / config.trace_step_m)), rng=0)
    candidates = sorted({r for (c0, r0), (c1, r1) in lines for r in range(min(r0, r1), max(r0, r1) + 1) if lo <= r < hi})
    if not candidates:
        return out
    padded = np.pad(peaks, ((w, w), (0, 0)))
    costs = [-padded[tau:tau + 2 * w + 1].max(axis=0).sum() for tau in candidates]      # eq. 3.14
    tau = candidates[int(np.argmin(costs))]
    window = padded[tau:tau + 2 * w + 1]
    best = window.argmax(axis=0)
    has = window.max(axis=0) > 0
    out[has] = tau - w + best[has]                                                      # eq. 3.15
    return out


def track_support(col_rows: np.ndarray, columns: np.ndarray, config: Config) -> np.ndarray:
    """Per column: the share of the columns within ``track_support_m`` that have a pick (the track is there).

    A weak interface under scatterers leaves a track that jumps between isolated peaks; where few columns
    around have a pick at all, the track is not an interface, and its depth is not reported.
    """
    from scipy.ndimage import convolve1d

    has = (col_rows >= 0) & columns
    half = max(1, int(round(config.track_support_m / config.trace_step_m / 2)))
    kernel = np.ones(2 * half + 1)
    # convolve1d keeps the frame's length also when the frame is shorter than the window (np.convolve does not)
    counted = convolve1d(columns.astype(float), kernel, mode="constant")
    return convolve1d(has.astype(float), kernel, mode="constant") / np.maximum(counted, 1.0)


def refine_pings(col_rows: np.ndarray, column_of_ping: np.ndarray, candidates: np.ndarray, own_peaks: np.ndarray,
                 profile: np.ndarray, corrected: np.ndarray, noise_floor: np.ndarray, lead_rows: int, v_res_m: float,
                 config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each candidate ping's pick: its column's row refined within +-``peak_search_px`` on its own profile.

    Returns (depth below the seafloor peak in mm along the beam, interface SNR over the ping's noise floor (also
    its own echo's, see :func:`own_picks`), secondary / primary amplitude ratio, reason code: 0 picked, 4 no pick
    near the track, 5 too weak).
    """
    n = profile.shape[1]
    depth_mm = np.full(n, np.nan)
    snr = np.full(n, np.nan)
    ratio = np.full(n, np.nan)
    reason = np.where(candidates, 4, 0).astype(np.int8)       # 4 until a pick near the track is found
    p = np.flatnonzero(candidates)
    row = col_rows[column_of_ping[p]]
    p, row = p[row >= 0], row[row >= 0]
    row = window_peak(own_peaks, row, p, config.peak_search_px)
    p, row = p[row >= 0], row[row >= 0]
    snr[p] = profile[row, p] / noise_floor[p]
    reason[p] = np.where(snr[p] < config.min_echo_snr, 5, 0)  # 5: too weak to tell from noise
    p, row = p[reason[p] == 0], row[reason[p] == 0]
    depth_mm[p] = (subpixel_rows(corrected, row, p) - lead_rows) * v_res_m * 1000
    ratio[p] = profile[row, p] / floored(profile[lead_rows, p])
    return depth_mm, snr, ratio, reason


def floored(values: np.ndarray) -> np.ndarray:
    """``max(value, 1e-9)`` of each value (a ratio's denominator)."""
    return np.where(1e-9 > values, 1e-9, values)


def stack_columns(frame: np.ndarray, columns: int) -> np.ndarray:
    """Mean of each column with its neighbours within ``columns // 2`` along the trace (incoherent stacking:
    the interface lies at the same depth below the seafloor in neighbouring pings, noise does not)."""
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(frame, max(1, columns), axis=1, mode="nearest") if frame.size else frame


def stacked_snr(spatial: np.ndarray, quiet: np.ndarray, columns: int, use: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """The spatial frame stacked over ``columns`` of trace, and its matched-filter SNR: the excess of the stacked
    envelope over the noise it would have without echo (``quiet``: the same columns' pre-echo rows, stacked
    alike), in units of that noise's standard deviation (smoothed over 5 stack lengths). With ``use``, only
    those columns enter the stacks (a column with none of them within reach keeps its own values)."""
    use = np.ones(spatial.shape[1], bool) if use is None else use
    stacked, quiet = masked_stack(spatial, use, columns), masked_stack(quiet, use, columns)     # quiet: (row, column)
    mu = np.median(quiet, axis=0)
    sigma = masked_stack(np.std(quiet, axis=0)[None, :], use, 5 * columns)[0] + 1e-9
    return stacked, (stacked - mu[None, :]) / sigma[None, :]


def masked_stack(frame: np.ndarray, use: np.ndarray, columns: int) -> np.ndarray:
    """:func:`stack_columns` over the ``use`` columns only (all of them: the plain stack)."""
    if use.all():
        return stack_columns(frame, columns)
    weight = stack_columns(use[None, :].astype(float), columns)[0]
    inside = weight > 1e-9
    return np.where(inside, stack_columns(frame * use[None, :], columns) / np.where(inside, weight, 1.0), frame)


def snr_track(snr: np.ndarray, allowed: np.ndarray, columns: np.ndarray, config: Config) -> np.ndarray:
    """Row of the interface per column of ``columns`` on a Viterbi track through the SNR frame's peaks that stand
    ``min_interface_snr`` over the noise (-1 where none near the track, or where fewer than ``stack_min_support``
    of the columns around have a pick: isolated peaks in a silent stretch are clutter, not an interface)."""
    peaks = peak_map(snr, allowed, config.prominence_rows)
    peaks = np.where(snr >= config.min_interface_snr, peaks, 0.0) * columns[None, :]
    rows = pick_frame(peaks, allowed, "viterbi", config)
    rows = np.where(columns & (track_support(rows, columns, config) >= config.min_track_support), rows, -1)
    return np.where(depth_support(rows, columns, config) >= config.stack_min_support, rows, -1)


def depth_support(rows: np.ndarray, columns: np.ndarray, config: Config) -> np.ndarray:
    """Per column: the share of the ``columns`` within ``track_support_m`` whose pick lies within
    ``peak_search_px`` rows of this column's (0 where it has none). Unlike :func:`track_support`, picks of the
    interface at another depth do not support a clutter peak beside them."""
    half = max(1, int(round(config.track_support_m / config.trace_step_m / 2)))
    out = np.empty(len(rows))
    _pick_kernels.depth_support(np.asarray(rows, np.int64), np.asarray(columns, bool), half, config.peak_search_px, out)
    return out


def bridge_guide(rows: np.ndarray, max_gap: int, max_step: int) -> np.ndarray:
    """Per column, the interface row a gap in the track is bridged with: linear between the picked columns on
    either side of a gap of at most ``max_gap`` columns (or the one side's row within ``max_gap // 2`` of a
    frame end); -1 where the track is picked already, or the gap is too long to bridge."""
    n = len(rows)
    picked = np.flatnonzero(rows >= 0)
    guide = np.full(n, -1.0)
    if len(picked) == 0:
        return guide
    column = np.arange(n)
    after = np.searchsorted(picked, column)                     # first picked column at or after each column
    left = np.where(after > 0, picked[np.maximum(after - 1, 0)], -1)
    right = np.where(after < len(picked), picked[np.minimum(after, len(picked) - 1)], -1)
    both = (left >= 0) & (right >= 0) & (right - left <= max_gap) & \
        (np.abs(rows[np.maximum(right, 0)] - rows[np.maximum(left, 0)]) <= max_step)
    one = ((left < 0) & (right >= 0) & (right - column <= max_gap // 2)) | \
          ((right < 0) & (left >= 0) & (column - left <= max_gap // 2))
    inside = (both | one) & (rows < 0)
    guide[inside] = np.interp(column[inside], picked, rows[picked])
    return guide


def multiscale_track(spatial: np.ndarray, quiet: np.ndarray, allowed: np.ndarray, crust_cols: np.ndarray,
                     config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The crust interface over stacks of ``stack_m``, then of each of ``stack_long_m`` across the gaps (issue 14).

    A crust column keeps the shortest stack that puts an interface peak on the track. A column where the track
    is silent and the gap is at most ``stack_bridge_m`` long is looked at in each longer stack in turn: its
    strongest peak over ``min_interface_snr`` (in that stack's own noise sigma) within ``peak_search_px`` of the
    row bridging the gap's two ends is taken. The longer stack averages the gap's own columns only, so the
    strong interface at its ends is not smeared into it. A long stack alone is not trusted: it averages the
    crust's inclusions and the seafloor echo's tail into peaks that stand many noise sigmas high; continuity
    with the track on both sides is what makes a weak peak the interface. Returns (row per column, stacked frame
    and SNR frame at each column's length, index of the length: 0 ``stack_m``, k the k-th of
    ``stack_long_m``, -1 no interface).
    """
    lengths = (config.stack_m, *config.stack_long_m)
    stacked, snr = stacked_snr(spatial, quiet, max(1, int(round(lengths[0] / config.trace_step_m))))
    rows = snr_track(snr, allowed, crust_cols, config)
    scale = np.where(rows >= 0, 0, -1).astype(np.int8)
    guide = np.rint(bridge_guide(np.where(crust_cols, rows, -1), int(round(config.stack_bridge_m / config.trace_step_m)),
                                 config.peak_search_px))
    w = config.peak_search_px
    gaps = crust_cols & (rows < 0) & (guide >= 0)                 # the columns a longer stack averages
    for k, length_m in enumerate(lengths[1:], 1):
        silent = np.flatnonzero(gaps & (rows < 0))
        if len(silent) == 0:
            break
        stacked_k, snr_k = stacked_snr(spatial, quiet, max(1, int(round(length_m / config.trace_step_m))), gaps)
        peaks = peak_map(snr_k, allowed, config.prominence_rows)
        peaks = np.where(snr_k >= config.min_interface_snr, peaks, 0.0)
        found = window_peak(peaks, guide[silent].astype(np.int64), silent, w)
        c, found = silent[found >= 0], found[found >= 0]
        rows[c], scale[c] = found, k
        stacked[:, c], snr[:, c] = stacked_k[:, c], snr_k[:, c]
    return rows, stacked, snr, scale


def stacked_interface(spatial: np.ndarray, column_ping: np.ndarray, trace: np.ndarray, classes: np.ndarray,
                      profiles: dict, candidates: np.ndarray, config: Config, *, own: tuple[np.ndarray, np.ndarray],
                      cos_refracted: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The ``stacked`` picker (issue 14): right or silent on a weak interface.

    1. The spatial frame is stacked over ``stack_m`` of trace and turned into a matched-filter SNR: the
       excess of the stacked envelope over the noise it would have without echo (the stacked pre-echo rows of
       the same pings), in units of that noise's standard deviation.
    2. Depth peaks in SNR units (prominence) within the thickness range; a Viterbi track through the crust
       columns (and separately the non-crust columns, for buried layers).
    3. Each ping's depth: where its own (attenuation-corrected) profile has a peak within ``peak_search_px``
       of the track that stands ``own_pick_snr`` over its noise floor, that peak (eq. 3.15, sub-pixel);
       else the track's peak in its column of the stacked frame. Its quality is the stacked SNR there. Below
       ``min_interface_snr``, or where the track has no support around the ping, it gets no thickness and a reason.

    With ``stack_normal_depth`` and ``cos_refracted`` (per ping, cos of the refracted angle in crust), the crust
    columns are first resampled from depth along the beam to depth normal to the seafloor (:func:`normal_rows`),
    so the stacks average the interface at one depth: along the beam its delay follows each ping's incidence
    (on the hard dive the true delay jumps 1.9 samples between neighbouring pings at the 90th percentile, 0.17
    normal to the seafloor). The depths returned stay along the beam.

    ``own`` : (attenuation-corrected profiles (depth, ping), their peak map)
    """
    n = len(classes)
    depth_m = profiles["depth_m"]
    out = {"depth_mm": np.full(n, np.nan), "snr": np.full(n, np.nan), "ratio": np.full(n, np.nan),
           "reason": np.where(candidates, 4, 0).astype(np.int8), "picked_row": np.full(len(column_ping), -1),
           "stack_length_m": np.full(n, np.nan), "own_snr": np.full(n, np.nan)}
    if len(column_ping) == 0:
        return {**out, "spatial": spatial}
    allowed = (depth_m >= config.thickness_min_mm / 1000) & (depth_m <= config.thickness_max_mm / 1000)
    quiet = profiles["quiet"][column_ping].T                                   # (quiet row, column)
    col_class = classes[column_ping]
    crust_cols = col_class == 0
    ping_cos = np.ones(n)
    if config.stack_normal_depth and cos_refracted is not None:
        ping_cos = stacking_cos(classes, cos_refracted, config)
        spatial = normal_rows(spatial, ping_cos[column_ping], profiles["lead_rows"])
    crust_rows, stacked, snr, col_scale = multiscale_track(spatial, quiet, allowed, crust_cols, config)
    lengths = (config.stack_m, *config.stack_long_m)
    # the second layer under non-crust ground (buried crust): the short stack only (non-crust columns keep it)
    peaks = peak_map(snr, allowed, config.prominence_rows)
    peaks = np.where(snr >= config.min_interface_snr, peaks, 0.0)
    other_rows = pick_frame(peaks * (~crust_cols & (col_class > 0))[None, :], allowed, "viterbi", config)
    col_rows = np.where(crust_cols, crust_rows, other_rows)
    column_of = np.clip(np.rint(np.nan_to_num(trace) / config.trace_step_m).astype(np.int64), 0, len(column_ping) - 1)
    own_picks(out, np.flatnonzero(candidates), column_of, col_rows, column_stack_m(col_rows, col_scale, lengths),
              stacked, snr, profiles, own, config, ping_cos=ping_cos)
    return {**out, "picked_row": np.where(crust_cols, crust_rows, -1), "spatial": stacked}


def stacking_cos(classes: np.ndarray, cos_refracted: np.ndarray, config: Config) -> np.ndarray:
    """Per ping, the refraction cosine its column is stacked with at depth normal to the seafloor: crust pings'
    own, not under ``stack_normal_min_cos`` (a steeper refracted angle is not stretched further), 1 elsewhere."""
    usable = (classes == 0) & np.isfinite(cos_refracted)
    return np.where(usable, np.clip(cos_refracted, config.stack_normal_min_cos, 1.0), 1.0)


def normal_rows(frame: np.ndarray, cos_refracted: np.ndarray, lead_rows: int) -> np.ndarray:
    """Each column of a (depth row, column) frame resampled from depth along the beam to depth normal to the
    seafloor: normal row r reads the beam's row ``lead_rows + (r - lead_rows) / cos`` (linear between rows; the
    last row repeated below the frame, the seafloor peak at ``lead_rows`` stays). ``cos_refracted`` per column."""
    if frame.size == 0:
        return frame
    frame, cos = np.ascontiguousarray(frame, np.float64), np.asarray(cos_refracted, np.float64)
    if cos.shape != frame.shape[1:] or not (np.isfinite(cos).all() and (cos > 0).all()):
        raise CrustflowError(f"normal_rows: expected finite positive cosines, one per column of the {frame.shape} "
                             f"frame, got {cos.shape}")
    out = np.empty(frame.shape)
    _pick_kernels.normal_rows(frame, cos, int(lead_rows), out)        # numpy's take_along_axis: tests/naive.py
    return out


def column_stack_m(col_rows: np.ndarray, col_scale: np.ndarray, lengths: tuple) -> np.ndarray:
    """Per column, the trace length (m) its track row was picked on: ``lengths[col_scale]`` on crust columns,
    the short stack on the other columns' rows (buried crust: ``col_scale`` is -1 there), NaN without a row."""
    scale = np.where(col_scale >= 0, col_scale, 0)
    return np.where(col_rows >= 0, np.asarray(lengths, float)[scale], np.nan)


def own_picks(out: dict, p: np.ndarray, column_of: np.ndarray, col_rows: np.ndarray, col_stack_m: np.ndarray,
              stacked: np.ndarray, snr: np.ndarray, profiles: dict, own: tuple[np.ndarray, np.ndarray], config: Config,
              *, ping_cos: np.ndarray | None = None) -> None:
    """Step 3 of :func:`stacked_interface` for the candidate pings ``p``, into ``out``: the depth, SNR and
    ratio of each one whose column has a track row, from its own profile's peak near that row where it stands
    ``own_pick_snr`` over its noise floor, else from the stacked frame's column at the track row. With
    ``ping_cos``, the frames' rows are normal to the seafloor (:func:`normal_rows`) and the ping's own profile
    (along its beam) is searched around the track row divided by its cosine; depths are along the beam.
    ``own_snr``: the strongest value of its own profile within ``peak_search_px`` of that row over its noise
    floor (what of the pick is the ping's own echo, not its neighbours')."""
    c = column_of[p]
    r = col_rows[c]
    p, c, r = p[r >= 0], c[r >= 0], r[r >= 0]
    out["snr"][p] = snr[r, c]
    out["reason"][p] = 0
    out["stack_length_m"][p] = col_stack_m[c]
    corrected, own_peaks = own
    filtered, lead, depth_m = profiles["filtered"], profiles["lead_rows"], profiles["depth_m"]
    cos = np.ones(len(p)) if ping_cos is None else ping_cos[p]
    beam_row = np.rint(lead + (r - lead) / cos).astype(np.int64)
    near = window_peak(filtered, beam_row, p, config.peak_search_px)
    out["own_snr"][p] = np.where(near >= 0, filtered[np.maximum(near, 0), p], 0.0) / profiles["noise_floor"][p]
    row = window_peak(own_peaks, beam_row, p, config.peak_search_px)
    mine = row >= 0
    mine[mine] = filtered[row[mine], p[mine]] >= config.own_pick_snr * profiles["noise_floor"][p[mine]]
    q, row, r_st, c_st = p[mine], row[mine], r[~mine], c[~mine]
    v_res_m = depth_m[1] - depth_m[0]
    out["depth_mm"][q] = (subpixel_rows(corrected, row, q) - lead) * v_res_m * 1000
    out["ratio"][q] = filtered[row, q] / floored(filtered[lead, q])
    out["depth_mm"][p[~mine]] = (subpixel_rows(stacked, r_st, c_st) - lead) * v_res_m * 1000 / cos[~mine]
    out["ratio"][p[~mine]] = stacked[r_st, c_st] / floored(stacked[lead, c_st])
