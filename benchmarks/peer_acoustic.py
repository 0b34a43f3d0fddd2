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
5. spatial reframing (the hit points' trace resampled every ``trace_step_m``, nearest ping), the crust columns
   read at depth normal to the seafloor (``stack_normal_depth``: the beam's depth times the refraction cosine), stacking over
   ``stack_m``, SNR over the stacked pre-echo noise, prominent depth peaks over ``min_interface_snr``, a Viterbi
   track (numpy, O(rows^2) per column) through the crust columns; a pick stands where ``stack_min_support`` of
   the crust columns within ``track_support_m`` are picked within ``peak_search_px`` rows of its depth; a gap of
   at most ``stack_bridge_m`` between ends within ``peak_search_px`` rows of each other is stacked again from
   the gap's own columns over each of ``stack_long_m`` in turn, and a silent column takes its strongest peak
   within ``peak_search_px`` of the row joining the ends; the non-crust columns' own track on the short stack;
   each ping's own peak near the track or the track's peak, and the stack length it was picked on;
6. thickness normal to the seafloor (refraction cosine), crust footprints only.

The constants are the store's ``crustflow.config.Config``; none of crustflow's picking functions is used.

    python -m benchmarks.peer_acoustic [--minutes 2] [--decimate 8] [--scenario default|hard] [--work benchmarks/work]

prints the time of crustflow's whole acoustic stage over a dive (reads included, results not written) against
this peer on the same frames, and how often the two agree on detection, thickness and stack length.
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
from .peer_picking import bridged_track, interface_peaks, peak_map, viterbi_rows, window_row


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


def stacked_depths(hit, echo, classes, prof, c, cos_refracted) -> tuple[np.ndarray, ...]:
    """Step 5 (stacked picker): depth along the beam below the seafloor peak per ping, mm (NaN where none), its
    quality (the stacked SNR of the track there), the stack length it was picked on (m), the ping's own echo
    near the track row over its noise floor and the pick's secondary / primary ratio. With
    ``stack_normal_depth``, each crust ping's column is first read at depth normal to the seafloor (the beam's
    depth times the refraction cosine, cos clipped at ``stack_normal_min_cos``)."""
    n = len(classes)
    depth, quality, length_m = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    own_snr, ratio = np.full(n, np.nan), np.full(n, np.nan)
    idx = np.flatnonzero(echo)
    if len(idx) < 2:
        return depth, quality, length_m, own_snr, ratio
    trace = np.full(n, np.nan)
    trace[idx] = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(hit[idx], axis=0), axis=1))]
    grid = np.arange(0.0, trace[idx[-1]] + 1e-9, c.trace_step_m)
    column_ping = idx[cKDTree(trace[idx, None]).query(grid[:, None])[1]]
    size_rows = max(1, int(round(c.median_filter_mm / 1000 / (prof.depth_m[1] - prof.depth_m[0]))) | 1)
    size_cols = max(1, int(round(c.median_filter_mm / 1000 / c.trace_step_m)) | 1)
    spatial = ndimage.median_filter(prof.raw[:, column_ping], size=(size_rows, size_cols))
    allowed = (prof.depth_m >= c.thickness_min_mm / 1000) & (prof.depth_m <= c.thickness_max_mm / 1000)
    col_class = classes[column_ping]
    crust = col_class == 0
    cos = np.ones(n)
    if c.stack_normal_depth:
        cos = np.where((classes == 0) & np.isfinite(cos_refracted), np.clip(cos_refracted, c.stack_normal_min_cos, 1.0), 1.0)
        beam_rows = np.arange(len(prof.depth_m), dtype=float)
        for col, p in enumerate(column_ping):        # normal row r is the beam's row lead + (r - lead) / cos
            spatial[:, col] = np.interp(prof.lead + (beam_rows - prof.lead) / cos[p], beam_rows, spatial[:, col])
    crust_rows, stacked, snr, col_length_m = bridged_track(spatial, prof.quiet[column_ping].T, allowed, crust, c)
    # buried layers under non-crust ground: the short stack's track only
    other = viterbi_rows(interface_peaks(snr, allowed, c) * (~crust & (col_class > 0))[None, :], allowed, c)
    rows = np.where(crust, crust_rows, other)
    col_length_m = np.where(crust, col_length_m, c.stack_m)
    corrected = attenuation(prof.filtered, np.arange(n), prof, c)
    own = peak_map(corrected, allowed, c.prominence_rows)
    column_of = np.clip(np.rint(np.nan_to_num(trace) / c.trace_step_m).astype(int), 0, len(column_ping) - 1)
    v_res_mm = (prof.depth_m[1] - prof.depth_m[0]) * 1000
    for p in np.flatnonzero(echo & (classes >= 0)):
        col = column_of[p]
        r = rows[col]
        if r < 0:
            continue
        quality[p], length_m[p] = snr[r, col], col_length_m[col]
        beam_row = int(np.rint(prof.lead + (r - prof.lead) / cos[p]))
        near = window_row(prof.filtered, beam_row, p, c.peak_search_px)
        own_snr[p] = (prof.filtered[near, p] if near >= 0 else 0.0) / prof.noise[p]
        row = window_row(own, beam_row, p, c.peak_search_px)
        if row >= 0 and prof.filtered[row, p] >= c.own_pick_snr * prof.noise[p]:
            depth[p] = (subpixel(corrected[:, p], row) - prof.lead) * v_res_mm
            ratio[p] = prof.filtered[row, p] / max(prof.filtered[prof.lead, p], 1e-9)
        else:
            depth[p] = (subpixel(stacked[:, col], r) - prof.lead) * v_res_mm / cos[p]
            ratio[p] = stacked[r, col] / max(stacked[prof.lead, col], 1e-9)
    return depth, quality, length_m, own_snr, ratio


def at_class_boundary(hit: np.ndarray, classes: np.ndarray, classify, c) -> np.ndarray:
    """Crust footprints with a nodule or sediment cell within ``class_boundary_m`` (eight points around, each
    classified for all the footprints at once, as a script would call a classifier)."""
    out = np.zeros(len(classes), bool)
    at = np.flatnonzero((classes == 0) & np.isfinite(hit[:, 0]))
    if c.class_boundary_m <= 0 or len(at) == 0:
        return out
    for a in np.arange(8) * np.pi / 4:
        x, y = hit[at, 0] + c.class_boundary_m * np.cos(a), hit[at, 1] + c.class_boundary_m * np.sin(a)
        out[at] |= classify(x, y) > 0
    return out


def frame_thickness(amplitude, ping_time, gimbal_roll, gimbal_pitch, pulse, fs, delay_s, pose, classify, c,
                    terrain) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Thickness normal to the seafloor per ping of one frame (mm, NaN where none), the footprints (ping, xyz),
    the picks' quality, the stack length each was picked on (m) and the quality over the frame's median: steps
    1-6 (a crust ping at a class boundary keeps its thickness only from its own echo, not a buried layer's)."""
    from crustflow.acoustic.thickness import ping_footprints

    echoes = band_filter(amplitude, pulse, fs, c)
    region = signal_region(echoes, fs, delay_s, c)
    feet = ping_footprints(region, ping_time, gimbal_roll, gimbal_pitch, pose, terrain, c)
    classes = np.full(len(ping_time), -1, np.int8)
    at = np.isfinite(feet["hit"][:, 0])
    classes[at] = classify(feet["hit"][at, 0], feet["hit"][at, 1]) if at.any() else []
    depth, quality, length_m, own_snr, ratio = stacked_depths(feet["hit"], feet["echo"], classes,
                                                              depth_profiles(echoes, region, feet["echo"], c), c,
                                                              feet["cos_refracted"])
    thickness = np.where(classes == 0, depth * feet["cos_refracted"], np.nan)
    doubtful = at_class_boundary(feet["hit"], classes, classify, c) & (
        (np.nan_to_num(own_snr) < c.min_echo_snr) | (np.nan_to_num(ratio) >= c.buried_min_quality))
    thickness[doubtful] = np.nan
    measured = np.isfinite(thickness)
    quality = np.where(measured, quality, np.nan)
    relative = quality / np.nanmedian(quality) if measured.any() else quality
    return thickness, feet["hit"], quality, np.where(measured, length_m, np.nan), relative


def dive_thickness(store, dive: str, classify) -> tuple[np.ndarray, ...]:
    """(ping time, thickness, footprint xyz, quality, stack length) of every ping of a dive, frame by frame as the
    stage cuts them, read from the store."""
    from crustflow.io.pings import default_pulse
    from crustflow.stages.acoustic import dive_pose, frame_table, range_terrain

    c, pose = store.config(), dive_pose(store, dive)
    times, thickness, hits, quality, lengths, relative = [], [], [], [], [], []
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
        t, hit, q, length_m, rel = frame_thickness(pings.amplitude.values, pings.time.values, pings.gimbal_roll.values,
                                         pings.gimbal_pitch.values, pulse, fs, float(part.attrs["record_delay_s"]),
                                 pose, classify, c, range_terrain(store, dive, f0, f1, c))
        thickness.append(t)
        hits.append(hit)
        quality.append(q)
        lengths.append(length_m)
        relative.append(rel)
    return tuple(np.concatenate(x) for x in (times, thickness, hits, quality, lengths, relative))


def agreement(ours, t: np.ndarray, theirs: np.ndarray, their_length_m: np.ndarray, stack_m: float) -> dict:
    """How the stage's per-ping results (``ours``) and the peer's agree: detection, thickness, stack length."""
    at = np.searchsorted(ours.time.values, t)
    mine, my_length_m = ours.thickness_mm.values[at], ours.stack_length_m.values[at]
    both = np.isfinite(mine) & np.isfinite(theirs)
    either = np.isfinite(mine) | np.isfinite(theirs)
    share = (lambda x: float(np.mean(x))) if both.any() else (lambda x: float("nan"))
    return {"pings": len(t), "with_thickness": int(np.isfinite(mine).sum()),
            "peer_with_thickness": int(np.isfinite(theirs).sum()),
            "same_detection": float(both.sum() / max(1, either.sum())),
            "within_0_1mm": share(np.abs(mine[both] - theirs[both]) <= 0.1),
            "same_stack_length": share(my_length_m[both] == their_length_m[both]),
            "longer_stack": int((my_length_m > stack_m).sum()),
            "peer_longer_stack": int((their_length_m > stack_m).sum()),
            "mean_mm": float(np.nanmean(mine)), "peer_mean_mm": float(np.nanmean(theirs))}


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
        t, theirs, _, _, their_length_m, _ = dive_thickness(store, dive, classify)
        peer_s.append(time.process_time() - t0)
        peer_w.append(time.perf_counter() - w0)
    out = {"stage_cpu_s": float(np.median(ours_s)), "peer_cpu_s": float(np.median(peer_s)),
           "stage_wall_s": float(np.median(ours_w)), "peer_wall_s": float(np.median(peer_w)),
           **agreement(ours, t, theirs, their_length_m, store.config().stack_m)}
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
    parser.add_argument("--scenario", choices=["default", "hard"], default="default", help="the simulated ground")
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    args = parser.parse_args(argv)
    work = args.work.resolve()
    folder = dive(work, args.minutes, args.decimate, scenario=args.scenario)
    name = "" if args.scenario == "default" else f"-{args.scenario}"
    path = work / f"peer-acoustic{name}-{args.minutes:g}min-d{args.decimate}.zarr"
    if not (path / "zarr.json").exists():
        ingest(folder, path)
    classify = truth_classifier(folder.parent / f"{CRUISE}-truth", f"{CRUISE}-D01")
    out = compare(CruiseStore(path), f"{CRUISE}-D01", classify, args.repeats)
    print(f"acoustic stage {out['stage_cpu_s']:.2f} s CPU vs plain scipy/numpy peer {out['peer_cpu_s']:.2f} s CPU on "
          f"{out['pings']:,} pings ({args.scenario} ground): {out['ratio']:.1f}x (target >= 10x; wall "
          f"{out['stage_wall_s']:.2f} vs {out['peer_wall_s']:.2f} s, {out['wall_ratio']:.1f}x); thickness on "
          f"{out['with_thickness']} vs {out['peer_with_thickness']} pings, same detection "
          f"{100 * out['same_detection']:.1f} %, within 0.1 mm {100 * out['within_0_1mm']:.1f} %, same stack length "
          f"{100 * out['same_stack_length']:.1f} % ({out['longer_stack']} vs {out['peer_longer_stack']} pings on a "
          f"longer stack), mean {out['mean_mm']:.2f} vs {out['peer_mean_mm']:.2f} mm")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
