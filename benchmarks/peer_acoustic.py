"""A plain scipy/numpy peer of the acoustic stage (issue #18): the same steps of method.md §3, written the way
a script would (per-ping loops, scipy.fft, scipy.ndimage, skimage's Otsu, a numpy Viterbi), on the same pings.

Steps, as in ``crustflow.acoustic.thickness`` with the default ``stacked`` picker:

1. band filter: first strong echo (3-sample median of |a|, moving mean over half a pulse, first sample over a
   quarter of the peak), region of interest, despiking, the CSD envelope by FFT of every window (scipy.fft);
2. signal region: 3x3 median, Otsu of the log frame, closing, top and bottom of the first long-enough runs,
   the seafloor peak below the top (sub-pixel);
3. footprints: ``crustflow.acoustic.thickness.ping_footprints`` (pose and terrain geometry, not what is
   timed against: it is the same call in both);
4. depth profiles below the seafloor peak, ~5 mm median, attenuation correction (eq. 3.13) inside the region;
5. spatial reframing (the hit points' trace resampled every ``trace_step_m``, nearest ping), stacking, SNR over
   the stacked pre-echo noise, prominent depth peaks, a Viterbi track (numpy, O(rows^2) per column), each
   ping's own peak near the track or the track's peak;
6. thickness normal to the seafloor (refraction cosine), crust footprints only.

    python -m benchmarks.peer_acoustic [--minutes 2] [--decimate 8] [--work benchmarks/work]

prints the time of crustflow's whole acoustic stage over a dive (reads included, results not written) against
this peer on the same frames, and how often the two agree on thickness.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .eval_acoustic import csd_peer


def first_echo(amplitude: np.ndarray, pulse_samples: int, c) -> tuple:
    """Step 1a: onset of the first strong echo and the dropped / saturated / empty flags."""
    m = amplitude.shape[1]
    blank = min(int(round(c.record_blank_s * c.sample_rate_hz)), max(0, m - 2 * pulse_samples))
    rect = ndimage.median_filter(np.abs(amplitude[:, blank:].astype(float)), size=(1, 3), mode="nearest")
    width = max(2, pulse_samples // 2)
    total = np.cumsum(rect, axis=1)
    level = (total - np.pad(total, ((0, 0), (width, 0)))[:, :total.shape[1]]) / width      # mean of the last width
    peak = level.max(axis=1)
    noise = level[:, width:min(1000, level.shape[1])].mean(axis=1)
    onset = np.argmax(level >= 0.25 * peak[:, None], axis=1) + blank
    dropped = np.abs(amplitude).max(axis=1) == 0
    saturated = (np.abs(amplitude) >= c.saturation_counts).sum(axis=1) >= 3
    return onset, dropped, saturated, ~dropped & (peak < c.echo_over_noise * (noise + 1e-9))


def band_filter(amplitude: np.ndarray, pulse: np.ndarray, fs: float, c) -> SimpleNamespace:
    """Step 1: region of interest, despiked, CSD envelope (ping, row)."""
    onset, dropped, saturated, empty = first_echo(amplitude, max(2, len(pulse)), c)
    roi = np.maximum(onset - c.roi_lead_samples, 0)
    span = c.roi_samples + c.csd_window_samples + 1
    piece = np.zeros((len(amplitude), span))
    for p in range(len(amplitude)):                                   # the ROI (and one sample before it)
        lo = roi[p] - 1
        got = amplitude[p, max(lo, 0):lo + span].astype(float)
        piece[p, max(0, -lo):max(0, -lo) + len(got)] = got
    a, b, d = piece[:, :-2], piece[:, 1:-1], piece[:, 2:]
    spike = (np.abs(b) > c.despike_floor_counts) & (np.abs(b) > c.despike_ratio * np.abs(a)) \
        & (np.abs(b) > c.despike_ratio * np.abs(d))
    piece[:, 1:-1] = np.where(spike, 0.5 * (a + d), b)
    csd = csd_peer(piece, np.ones(len(piece), int), pulse, c.roi_samples // c.csd_x_shift, c.csd_window_samples, fs)
    return SimpleNamespace(roi=roi, onset_row=(onset - roi) // c.csd_x_shift, csd=csd, dropped=dropped,
                           saturated=saturated, empty=empty, v_res=c.csd_x_shift * c.sound_speed_crust_m_s / (2 * fs))


def subpixel(column: np.ndarray, r: int) -> float:
    if 0 < r < len(column) - 1:
        denom = column[r - 1] - 2 * column[r] + column[r + 1]
        if denom < 0:
            return r + 0.5 * (column[r - 1] - column[r + 1]) / denom
    return float(r)


def signal_region(e: SimpleNamespace, fs: float, delay_s: float, c) -> SimpleNamespace:
    """Step 2: median, Otsu, closing, top / bottom boundary, seafloor peak and its two-way time."""
    from skimage.filters import threshold_otsu

    usable = ~(e.dropped | e.empty)
    logf = np.log10(ndimage.median_filter(e.csd.T, size=3) + 1.0)
    level = threshold_otsu(logf[:, usable]) if usable.sum() > 1 else np.inf
    binary = ndimage.binary_closing(logf > level, structure=np.ones((c.closing_rows, c.closing_pings)))
    run = max(1, int(round(c.min_run_mm / 1000 / e.v_res)))
    n = len(e.csd)
    top, bottom, peak_row, peak = np.full(n, -1), np.full(n, -1), np.full(n, -1), np.full(n, np.nan)
    search = max(1, int(round((c.pulse_length_s * fs + c.csd_window_samples) / c.csd_x_shift)))
    for p in np.flatnonzero(usable):
        starts = np.flatnonzero(np.convolve(binary[:, p], np.ones(run), "valid") >= run)   # runs of >= run rows
        if len(starts):
            top[p], bottom[p] = starts[0], starts[-1] + run - 1
        start = max(max(top[p], 0), e.onset_row[p] - c.csd_window_samples // c.csd_x_shift)
        peak_row[p] = start + int(np.argmax(e.csd[p, start:start + search]))
        peak[p] = subpixel(e.csd[p], peak_row[p])
    twt = np.where(peak_row >= 0, (e.roi + peak * c.csd_x_shift) / fs + delay_s, np.nan)
    return SimpleNamespace(top=top, bottom=bottom, peak_row=peak_row, seafloor_twt_s=twt)


def depth_profiles(e, region, echo: np.ndarray, c) -> SimpleNamespace:
    """Step 4: envelope below the seafloor peak, its median, the region's top and bottom, the noise before it."""
    lead = 8
    rows = lead + int(np.ceil(c.thickness_max_mm / 1000 / e.v_res)) + 8
    raw = np.zeros((rows, len(e.csd)))
    for p in np.flatnonzero(echo):
        got = e.csd[p, max(region.peak_row[p] - lead, 0):region.peak_row[p] - lead + rows]
        first = max(0, lead - region.peak_row[p])
        raw[first:first + len(got), p] = got
    size = max(1, int(round(c.median_filter_mm / 1000 / e.v_res)) | 1)
    quiet = e.csd[:, :max(1, (c.roi_lead_samples - c.csd_window_samples) // c.csd_x_shift)]
    return SimpleNamespace(depth_m=(np.arange(rows) - lead) * e.v_res, lead=lead, raw=raw, quiet=quiet,
                           filtered=ndimage.median_filter(raw, size=(size, 1)), noise=np.median(quiet, axis=1) + 1e-9,
                           top_m=np.where(echo, (region.top - region.peak_row) * e.v_res, 0.0),
                           bottom_m=np.where(echo, (region.bottom - region.peak_row) * e.v_res, 0.0))


def attenuation(values: np.ndarray, pings: np.ndarray, prof, c) -> np.ndarray:
    """Eq. 3.13 inside the signal region."""
    depth, top = prof.depth_m[:, None], prof.top_m[pings][None, :]
    inside = (depth >= top) & (depth <= prof.bottom_m[pings][None, :])
    return np.where(inside, values * 10 ** (2 * c.attenuation_db_cm * (depth - top) * 100 / 20), values)


def peak_map(v: np.ndarray, allowed: np.ndarray, k: int) -> np.ndarray:
    """Local maxima along depth valued by their prominence over the higher flank minimum within k rows."""
    is_max = np.zeros(v.shape, bool)
    is_max[1:-1] = (v[1:-1] > v[:-2]) & (v[1:-1] >= v[2:])
    padded = np.pad(v, ((k, k), (0, 0)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, k, axis=0)              # (rows + k + 1, cols, k)
    above, below = windows[:len(v)].min(-1), windows[k + 1:k + 1 + len(v)].min(-1)
    return np.where(is_max & allowed[:, None], np.maximum(v - np.maximum(above, below), 0.0), 0.0)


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
    w = c.peak_search_px
    for col in np.flatnonzero(peaks.any(axis=0)):
        r = lo + track[col]
        window = peaks[max(r - w, 0):r + w + 1, col]
        if window.max() > 0:
            out[col] = max(r - w, 0) + int(np.argmax(window))
    return out


def stacked_depths(hit, echo, classes, prof, c) -> tuple[np.ndarray, np.ndarray]:
    """Step 5 (stacked picker): depth along the beam below the seafloor peak per ping, mm (NaN where none), and
    its quality (the stacked SNR of the track there)."""
    n = len(classes)
    depth, quality = np.full(n, np.nan), np.full(n, np.nan)
    idx = np.flatnonzero(echo)
    if len(idx) < 2:
        return depth, quality
    trace = np.full(n, np.nan)
    trace[idx] = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(hit[idx], axis=0), axis=1))]
    grid = np.arange(0.0, trace[idx[-1]] + 1e-9, c.trace_step_m)
    column_ping = idx[cKDTree(trace[idx, None]).query(grid[:, None])[1]]
    size_rows = max(1, int(round(c.median_filter_mm / 1000 / (prof.depth_m[1] - prof.depth_m[0]))) | 1)
    size_cols = max(1, int(round(c.median_filter_mm / 1000 / c.trace_step_m)) | 1)
    spatial = ndimage.median_filter(prof.raw[:, column_ping], size=(size_rows, size_cols))
    cols = max(1, int(round(c.stack_m / c.trace_step_m)))
    stacked = ndimage.uniform_filter1d(spatial, cols, axis=1, mode="nearest")
    quiet = ndimage.uniform_filter1d(prof.quiet[column_ping].T, cols, axis=1, mode="nearest")
    sigma = ndimage.uniform_filter1d(np.std(quiet, axis=0), 5 * cols, mode="nearest") + 1e-9
    snr = (stacked - np.median(quiet, axis=0)[None, :]) / sigma[None, :]
    allowed = (prof.depth_m >= c.thickness_min_mm / 1000) & (prof.depth_m <= c.thickness_max_mm / 1000)
    peaks = np.where(snr >= c.min_interface_snr, peak_map(snr, allowed, c.prominence_rows), 0.0)
    col_class = classes[column_ping]
    crust = col_class == 0
    crust_rows = viterbi_rows(peaks * crust[None, :], allowed, c)
    half = max(1, int(round(c.track_support_m / c.trace_step_m / 2)))
    box = np.ones(2 * half + 1)
    support = ndimage.convolve1d(((crust_rows >= 0) & crust).astype(float), box, mode="constant") \
        / np.maximum(ndimage.convolve1d(crust.astype(float), box, mode="constant"), 1.0)
    crust_rows = np.where(support >= c.min_track_support, crust_rows, -1)
    rows = np.where(crust, crust_rows, viterbi_rows(peaks * (~crust & (col_class > 0))[None, :], allowed, c))
    corrected = attenuation(prof.filtered, np.arange(n), prof, c)
    own = peak_map(corrected, allowed, c.prominence_rows)
    column_of = np.clip(np.rint(np.nan_to_num(trace) / c.trace_step_m).astype(int), 0, len(column_ping) - 1)
    v_res_mm, w = (prof.depth_m[1] - prof.depth_m[0]) * 1000, c.peak_search_px
    for p in np.flatnonzero(echo & (classes >= 0)):
        col = column_of[p]
        r = rows[col]
        if r < 0:
            continue
        quality[p] = snr[r, col]
        window = own[max(r - w, 0):r + w + 1, p]
        row = max(r - w, 0) + int(np.argmax(window)) if window.max() > 0 else -1
        if row >= 0 and prof.filtered[row, p] >= c.own_pick_snr * prof.noise[p]:
            depth[p] = (subpixel(corrected[:, p], row) - prof.lead) * v_res_mm
        else:
            depth[p] = (subpixel(stacked[:, col], r) - prof.lead) * v_res_mm
    return depth, quality


def frame_thickness(amplitude, ping_time, gimbal_roll, gimbal_pitch, pulse, fs, delay_s, pose, classify, c,
                    terrain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thickness normal to the seafloor per ping of one frame (mm, NaN where none), the footprints (ping, xyz)
    and the picks' quality: steps 1-6."""
    from crustflow.acoustic.thickness import ping_footprints

    echoes = band_filter(amplitude, pulse, fs, c)
    region = signal_region(echoes, fs, delay_s, c)
    feet = ping_footprints(region, ping_time, gimbal_roll, gimbal_pitch, pose, terrain, c)
    classes = np.full(len(ping_time), -1, np.int8)
    at = np.isfinite(feet["hit"][:, 0])
    classes[at] = classify(feet["hit"][at, 0], feet["hit"][at, 1]) if at.any() else []
    depth, quality = stacked_depths(feet["hit"], feet["echo"], classes, depth_profiles(echoes, region, feet["echo"], c), c)
    thickness = np.where(classes == 0, depth * feet["cos_refracted"], np.nan)
    return thickness, feet["hit"], np.where(np.isfinite(thickness), quality, np.nan)


def dive_thickness(store, dive: str, classify) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ping time, thickness, footprint xyz, quality) of every ping of a dive, frame by frame as the stage cuts them, read
    from the store."""
    from crustflow.io.pings import default_pulse
    from crustflow.stages.acoustic import dive_pose, frame_table, range_terrain

    c, pose = store.config(), dive_pose(store, dive)
    times, thickness, hits, quality = [], [], [], []
    frames = frame_table(store, dive, c)
    for f0, f1 in zip(frames.t_start, frames.t_end):
        pings = store.pings(dive, f0, f1)
        if pings is None or pings.sizes["ping"] == 0:
            continue
        pings, part = pings.load(), store.ping_part(dive, f0)
        fs = float(part.attrs["sample_rate_hz"])
        pulse = part["pulse"].values if "pulse" in part else default_pulse(fs, float(part.attrs["pulse_frequency_hz"]),
                                                                          c.pulse_length_s)
        times.append(pings.time.values)
        t, hit, q = frame_thickness(pings.amplitude.values, pings.time.values, pings.gimbal_roll.values,
                                         pings.gimbal_pitch.values, pulse, fs, float(part.attrs["record_delay_s"]),
                                 pose, classify, c, range_terrain(store, dive, f0, f1, c))
        thickness.append(t)
        hits.append(hit)
        quality.append(q)
    return np.concatenate(times), np.concatenate(thickness), np.concatenate(hits), np.concatenate(quality)


def compare(store, dive: str, classify, repeats: int = 1) -> dict:
    """crustflow's acoustic stage over a dive (warm) against the peer on the same frames: time and agreement."""
    from crustflow.stages.acoustic import dive_acoustic

    dive_acoustic(store, dive, classify)                         # kernels loaded, parts opened: both start warm
    ours_s, peer_s, ours_w, peer_w = [], [], [], []
    for _ in range(repeats):
        t0, w0 = time.process_time(), time.perf_counter()
        ours = dive_acoustic(store, dive, classify)
        ours_s.append(time.process_time() - t0)
        ours_w.append(time.perf_counter() - w0)
        t0, w0 = time.process_time(), time.perf_counter()
        t, theirs, _, _ = dive_thickness(store, dive, classify)
        peer_s.append(time.process_time() - t0)
        peer_w.append(time.perf_counter() - w0)
    mine = ours.thickness_mm.values[np.searchsorted(ours.time.values, t)]
    both = np.isfinite(mine) & np.isfinite(theirs)
    either = np.isfinite(mine) | np.isfinite(theirs)
    out = {"pings": len(t), "stage_cpu_s": float(np.median(ours_s)), "peer_cpu_s": float(np.median(peer_s)),
           "stage_wall_s": float(np.median(ours_w)), "peer_wall_s": float(np.median(peer_w)),
           "with_thickness": int(np.isfinite(mine).sum()), "peer_with_thickness": int(np.isfinite(theirs).sum()),
           "same_detection": float(both.sum() / max(1, either.sum())),
           "within_0_1mm": float(np.mean(np.abs(mine[both] - theirs[both]) <= 0.1)) if both.any() else float("nan"),
           "mean_mm": float(np.nanmean(mine)), "peer_mean_mm": float(np.nanmean(theirs))}
    out["ratio"] = out["peer_cpu_s"] / out["stage_cpu_s"]
    out["wall_ratio"] = out["peer_wall_s"] / out["stage_wall_s"]
    return out


def main(argv=None) -> dict:
    from crustflow.simulate.truth import truth_classifier
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore

    from .bench_e2e import CRUISE, dive

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=2.0)
    parser.add_argument("--decimate", type=int, default=8, help="of the points (the pings are kept at full rate)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    args = parser.parse_args(argv)
    work = args.work.resolve()
    folder = dive(work, args.minutes, args.decimate)
    path = work / f"peer-acoustic-{args.minutes:g}min-d{args.decimate}.zarr"
    if not (path / "zarr.json").exists():
        ingest(folder, path)
    classify = truth_classifier(folder.parent / f"{CRUISE}-truth", f"{CRUISE}-D01")
    out = compare(CruiseStore(path), f"{CRUISE}-D01", classify, args.repeats)
    print(f"acoustic stage {out['stage_cpu_s']:.2f} s CPU vs plain scipy/numpy peer {out['peer_cpu_s']:.2f} s CPU on "
          f"{out['pings']:,} pings: {out['ratio']:.1f}x (target >= 10x; wall {out['stage_wall_s']:.2f} vs "
          f"{out['peer_wall_s']:.2f} s, {out['wall_ratio']:.1f}x); thickness on {out['with_thickness']} vs "
          f"{out['peer_with_thickness']} pings, same detection {100 * out['same_detection']:.1f} %, within 0.1 mm "
          f"{100 * out['within_0_1mm']:.1f} %, mean {out['mean_mm']:.2f} vs {out['peer_mean_mm']:.2f} mm")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
