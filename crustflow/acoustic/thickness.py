"""Crust thickness of a section's pings (thesis 3.3, method.md §3 steps 2-6)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import xarray as xr

from .. import geometry
from ..config import Config
from . import _kernels
from .csd import csd_envelope, first_echo


@dataclass
class Pose:
    """Navigation of a dive (degrees as in nav.csv) and the probe's mounting."""

    time: np.ndarray
    nav: dict[str, np.ndarray]       # x, y, depth, roll, pitch, heading
    lever_arm_m: tuple[float, float, float]
    water_m_s: float


def _subpixel(column: np.ndarray, r: int) -> float:
    """Parabolic refinement of a peak at row r."""
    if 0 < r < len(column) - 1:
        a, b, c = column[r - 1], column[r], column[r + 1]
        denom = a - 2 * b + c
        if denom < 0:
            return r + 0.5 * (a - c) / denom
    return float(r)


def section_thickness(amplitude: np.ndarray, ping_time: np.ndarray, gimbal_roll_deg: np.ndarray,
                      gimbal_pitch_deg: np.ndarray, pulse: np.ndarray, sample_rate_hz: float, record_delay_s: float,
                      pose: Pose, footprint_class: Callable[[np.ndarray, np.ndarray], np.ndarray],
                      config: Config | None = None, *, picker: str | None = None) -> tuple[xr.Dataset, xr.Dataset]:
    """Thickness per ping of one section, and the intermediate frames.

    Parameters
    ----------
    amplitude : (ping, sample) int16
    ping_time, gimbal_roll_deg, gimbal_pitch_deg : (ping,)
    pulse : reference waveform at ``sample_rate_hz``
    pose : the dive's navigation and probe mounting
    footprint_class : (x, y) -> class code per hit point (0 crust, 1 nodules, 2 sediment, -1 unknown)
    picker : "hough" (thesis, eq. 3.14-3.15) or "viterbi"; default from config

    Returns
    -------
    pings : Dataset over ``ping`` (time, hit_x/y/z, footprint_class, thickness_mm, quality, buried_crust, flags)
    frames : Dataset with the CSD frame, the binary signal region and the spatial frame

    References
    ----------
    Thesis section 3.3, eqs. 3.12-3.15; method.md §3.
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree
    from skimage.filters import threshold_otsu

    config = config or Config()
    picker = picker or config.picker
    n = len(ping_time)
    fs = sample_rate_hz
    x_shift = config.csd_x_shift
    v_res_m = x_shift * config.sound_speed_crust_m_s / (2 * fs)              # eq. 3.12
    pulse_samples = max(2, len(pulse))
    onset, dropped, saturated, empty = first_echo(amplitude, pulse_samples, config=config)
    roi_start = np.maximum(onset - config.roi_lead_samples, 0)
    csd = csd_envelope(amplitude, roi_start, pulse, config, fs)              # (ping, row)
    usable = ~(dropped | empty)
    rows = csd.shape[1]

    # step 2: frame -> median -> Otsu (log) -> closing -> signal region per ping
    frame = ndimage.median_filter(csd.T, size=3)                             # (row, ping)
    logf = np.log10(frame + 1.0)
    level = threshold_otsu(logf[:, usable]) if usable.sum() > 1 else np.inf
    binary = ndimage.binary_closing(logf > level, structure=np.ones((config.closing_rows, config.closing_pings)))
    min_run = max(1, int(round(config.min_run_mm / 1000 / v_res_m)))
    # The envelope of a window-W correlation rises W samples before the echo onset, so the seafloor
    # peak is searched over one pulse length plus one window below the top boundary (method.md says
    # one pulse length, which assumes the envelope rises at the onset).
    search_rows = max(1, int(round((config.pulse_length_s * fs + config.csd_window_samples) / x_shift)))
    top = np.empty(n, np.int64)
    bottom = np.empty(n, np.int64)
    _kernels.signal_bounds(np.ascontiguousarray(binary), usable, min_run, top, bottom)
    peak_row = np.full(n, -1)
    peak_sub = np.full(n, np.nan)
    # at high noise the signal region can begin in noise well before the echo: never search above
    # one window before the first strong echo that ``first_echo`` found
    onset_row = (onset - roi_start) // x_shift
    window_rows = config.csd_window_samples // x_shift
    for p in np.flatnonzero(top >= 0):
        start = max(top[p], onset_row[p] - window_rows)
        window = csd[p, start:min(rows, start + search_rows)]
        peak_row[p] = start + int(np.argmax(window))
        peak_sub[p] = _subpixel(csd[p], peak_row[p])
    found = peak_row >= 0
    twt = (roi_start + peak_sub * x_shift) / fs + record_delay_s             # two-way time of the seafloor echo peak

    # step 3: hit points, trace distance, spatial frame on a 0.01 m grid
    p6 = geometry.interpolate_pose(pose.time, pose.nav, ping_time)
    hit = geometry.hit_xyz(p6["x"], p6["y"], p6["depth"], p6["roll"], p6["pitch"], p6["heading"],
                           np.radians(gimbal_roll_deg.astype(float)), np.radians(gimbal_pitch_deg.astype(float)),
                           pose.lever_arm_m, np.where(found, twt, 0.0), pose.water_m_s)
    hit[~found] = np.nan
    classes = np.full(n, -1, np.int8)
    if found.any():
        classes[found] = footprint_class(hit[found, 0], hit[found, 1])
    # each ping's profile below its seafloor peak (rows of V_res), ~5 mm median, attenuation (eq. 3.13)
    lead_rows = 8
    depth_rows = lead_rows + int(np.ceil(config.thickness_max_mm / 1000 / v_res_m)) + 8
    depth_m = (np.arange(depth_rows) - lead_rows) * v_res_m
    src = np.where(found, peak_row, 0)[None, :] - lead_rows + np.arange(depth_rows)[:, None]
    profiles = np.where((src >= 0) & (src < rows) & found[None, :], csd[np.arange(n)[None, :], np.clip(src, 0, rows - 1)], 0.0)
    size_rows = max(1, int(round(config.median_filter_mm / 1000 / v_res_m)) | 1)
    size_cols = max(1, int(round(config.median_filter_mm / 1000 / config.trace_step_m)) | 1)
    top_depth = np.where(found, (top - peak_row) * v_res_m, 0.0)
    bottom_depth = np.where(found, (bottom - peak_row) * v_res_m, 0.0)

    def attenuate(values: np.ndarray, pings_of_columns: np.ndarray) -> np.ndarray:
        t, b = top_depth[pings_of_columns][None, :], bottom_depth[pings_of_columns][None, :]
        inside = (depth_m[:, None] >= t) & (depth_m[:, None] <= b)    # never below the bottom boundary
        return np.where(inside, values * 10 ** (2 * config.attenuation_db_cm * (depth_m[:, None] - t) * 100 / 20), values)

    ping_filtered = ndimage.median_filter(profiles, size=(size_rows, 1))
    # noise floor of each ping: the envelope before its echo (the region of interest starts early)
    quiet_rows = max(1, (config.roi_lead_samples - config.csd_window_samples) // x_shift)
    noise_floor = np.median(csd[:, :quiet_rows], axis=1) + 1e-9
    ping_corrected = attenuate(ping_filtered, np.arange(n))
    # step 3: the trace of hit points, resampled every 0.01 m by nearest neighbour -> the spatial frame
    idx = np.flatnonzero(found)
    trace = np.full(n, np.nan)
    column_ping = np.empty(0, np.int64)
    if len(idx) >= 2:
        trace[idx] = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(hit[idx], axis=0), axis=1))]
        grid = np.arange(0.0, trace[idx[-1]] + 1e-9, config.trace_step_m)
        _, nearest = cKDTree(trace[idx, None]).query(grid[:, None])
        column_ping = idx[nearest]
    spatial_raw = profiles[:, column_ping]
    spatial = attenuate(ndimage.median_filter(spatial_raw, size=(size_rows, size_cols)) if spatial_raw.size else spatial_raw,
                        column_ping)

    # step 5: local maxima along depth (10-300 mm, above the bottom boundary) and the pickers
    allowed = (depth_m >= config.thickness_min_mm / 1000) & (depth_m <= config.thickness_max_mm / 1000)
    # The Otsu signal region often ends above a weak interface echo (thick, attenuated crust), so unlike
    # method.md §3.6 the bottom boundary does not limit the candidates, only the attenuation
    # correction (which would amplify noise below it); continuity and the noise floor reject noise.

    def peak_map(values: np.ndarray) -> np.ndarray:
        """Local maxima along depth within the thickness range, valued by their prominence over the lower of
        the two flanks within ``prominence_rows`` (a bump on the seafloor echo's decaying tail is a maximum too,
        but barely prominent; the thesis values a peak by its height)."""
        is_max = np.zeros_like(values, bool)
        is_max[1:-1] = (values[1:-1] > values[:-2]) & (values[1:-1] >= values[2:])
        k = config.prominence_rows
        padded = np.pad(values, ((k, k), (0, 0)), mode="edge")
        rows_ = len(values)
        above_min = np.min([padded[k - j:k - j + rows_] for j in range(1, k + 1)], axis=0)    # min of v[r-k:r]
        below_min = np.min([padded[k + j:k + j + rows_] for j in range(1, k + 1)], axis=0)    # min of v[r+1:r+k+1]
        prominence = values - np.maximum(above_min, below_min)
        return np.where(is_max & allowed[:, None], np.maximum(prominence, 0.0), 0.0)

    col_class = classes[column_ping]
    crust_cols = col_class == 0
    peaks = peak_map(spatial)
    col_rows = _pick(peaks * crust_cols[None, :], allowed, picker, config)
    other_rows = _pick(peaks * (~crust_cols & (col_class > 0))[None, :], allowed, picker, config)

    # step 6, per ping: its column's pick refined within +-3 rows on the ping's own profile (eq. 3.15)
    thickness_mm = np.full(n, np.nan)
    quality = np.full(n, np.nan)
    second = np.full(n, np.nan)
    own_peaks = peak_map(ping_corrected)
    w = config.peak_search_px
    if len(column_ping):
        column_of = np.clip(np.rint(np.nan_to_num(trace) / config.trace_step_m).astype(np.int64), 0, len(column_ping) - 1)
        for p in idx:
            c = column_of[p]
            r = col_rows[c] if crust_cols[c] else other_rows[c]
            if r < 0 or classes[p] < 0:
                continue
            lo = max(r - w, 0)
            window = own_peaks[lo:r + w + 1, p]
            if window.max() <= 0:
                continue
            row = lo + int(np.argmax(window))
            if ping_filtered[row, p] < config.min_echo_snr * noise_floor[p]:
                continue                                             # too weak to tell from noise
            depth_mm = (_subpixel(ping_corrected[:, p], row) - lead_rows) * v_res_m * 1000
            if classes[p] == 0:
                thickness_mm[p] = depth_mm
            else:
                second[p] = depth_mm
            quality[p] = ping_filtered[row, p] / max(ping_filtered[lead_rows, p], 1e-9)
    buried = buried_layer(second, quality, classes, found, config)
    pings = xr.Dataset(
        {"hit_x": ("ping", hit[:, 0], {"units": "m"}), "hit_y": ("ping", hit[:, 1], {"units": "m"}),
         "hit_z": ("ping", hit[:, 2], {"units": "m"}),
         "footprint_class": ("ping", classes, {"flag_values": [-1, 0, 1, 2], "flag_meanings": "unknown crust nodules sediment"}),
         "thickness_mm": ("ping", thickness_mm, {"units": "mm"}),
         "quality": ("ping", quality, {"long_name": "secondary / primary amplitude ratio"}),
         "buried_crust": ("ping", buried), "seafloor_twt_s": ("ping", np.where(found, twt, np.nan), {"units": "s"}),
         "dropped": ("ping", dropped), "saturated": ("ping", saturated), "empty": ("ping", empty | (~dropped & ~found))},
        coords={"time": ("ping", ping_time, {"units": "s"})},
        attrs={"picker": picker, "v_res_m": v_res_m, **config.as_record()})
    pings.attrs["config"] = dict(pings.attrs["config"])
    # the frames are kept for the figures: single precision halves what each section writes
    frames = xr.Dataset(
        {"csd": (("row", "frame_ping"), frame.astype(np.float32)), "signal_region": (("row", "frame_ping"), binary),
         "spatial": (("depth", "trace"), spatial.astype(np.float32)), "column_ping": ("trace", column_ping),
         "picked_row": ("trace", np.where(crust_cols, col_rows, -1) if len(column_ping) else np.empty(0, int))},
        coords={"depth_m": ("depth", depth_m), "trace_m": ("trace", np.arange(len(column_ping)) * config.trace_step_m)})
    return pings, frames


def _pick(peaks: np.ndarray, allowed: np.ndarray, picker: str, config: Config) -> np.ndarray:
    """Row of the secondary reflection per column (-1 where none): Hough + eq. 3.14 cost, or Viterbi."""
    cols = peaks.shape[1]
    out = np.full(cols, -1)
    if cols == 0 or not peaks.any():
        return out
    rows_allowed = np.flatnonzero(allowed)
    lo, hi = rows_allowed[0], rows_allowed[-1] + 1
    w = config.peak_search_px
    if picker == "viterbi":
        score = np.where(peaks > 0, np.log1p(peaks / np.median(peaks[peaks > 0])), 0.0)
        has = peaks.any(axis=0)
        track = _kernels.viterbi_track(np.ascontiguousarray(score), config.viterbi_penalty, lo, hi)
        for c in np.flatnonzero(has):
            window = peaks[max(track[c] - w, 0):track[c] + w + 1, c]
            if window.max() > 0:
                out[c] = max(track[c] - w, 0) + int(np.argmax(window))
        return out
    from skimage.transform import probabilistic_hough_line

    lines = probabilistic_hough_line(peaks > 0, threshold=10,
                                     line_length=max(2, int(round(config.hough_min_length_m / config.trace_step_m))),
                                     line_gap=int(round(config.hough_max_gap_m / config.trace_step_m)), rng=0)
    candidates = sorted({r for (c0, r0), (c1, r1) in lines for r in range(min(r0, r1), max(r0, r1) + 1) if lo <= r < hi})
    if not candidates:
        return out
    padded = np.pad(peaks, ((w, w), (0, 0)))
    # phi_i(tau): strongest peak of column i within +-w rows of tau; cost = -sum_i phi_i (eq. 3.14)
    costs = [-padded[tau:tau + 2 * w + 1].max(axis=0).sum() for tau in candidates]
    tau = candidates[int(np.argmin(costs))]
    window = padded[tau:tau + 2 * w + 1]
    best = window.argmax(axis=0)
    has = window.max(axis=0) > 0
    out[has] = tau - w + best[has]                                            # eq. 3.15
    return out


def buried_layer(second_mm: np.ndarray, quality: np.ndarray, classes: np.ndarray, found: np.ndarray,
                 config: Config, *, max_step_mm: float = 2.0) -> np.ndarray:
    """Non-crust pings over a consistent second layer (possible buried crust).

    A ping qualifies when its second echo is strong (quality >= ``buried_min_quality``: diffuse
    scatter under sediment is a few percent of the seafloor echo) and continues its neighbour's
    depth within ``max_step_mm``; the flag is raised only where such pings make up at least
    ``buried_min_fraction`` of a run of consecutive non-crust pings.
    """
    n = len(classes)
    strong = found & (classes > 0) & np.isfinite(second_mm) & (np.nan_to_num(quality) >= config.buried_min_quality)
    continuous = np.zeros(n, bool)
    idx = np.flatnonzero(strong)
    if len(idx) >= 2:
        close = np.abs(np.diff(second_mm[idx])) <= max_step_mm
        continuous[idx[1:][close]] = True
        continuous[idx[:-1][close]] = True
    flagged = np.zeros(n, bool)
    non_crust = found & (classes > 0)
    edges = np.flatnonzero(np.diff(np.r_[0, non_crust.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):                 # runs of consecutive non-crust pings
        run = slice(start, stop)
        if continuous[run].sum() >= config.buried_min_fraction * (stop - start):
            flagged[run] = continuous[run]
    return flagged
