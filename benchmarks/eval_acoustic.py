"""Acoustic stage against the simulator's truth: both scenarios (default, hard), both pickers; throughput;
footprints, cover, buried crust, pose faults; CSD vs a numpy/scipy peer.

    python -m benchmarks.eval_acoustic [--minutes 10] [--scenario default hard] [--picker viterbi hough] [--seed 5]
        [--set stack_long_m='[]']      (a Config constant, e.g. the stacked picker without its longer stacks)
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def _truth(truth_dir: Path, dive: str):
    from crustflow.simulate.truth import read_truth_table, truth_classifier

    return truth_classifier(truth_dir, dive), read_truth_table(truth_dir, dive, "pings")


def simulated_dive(work: Path, *, scenario: str, seed: int, minutes: float, decimate: int = 32):
    """One simulated dive ``EA-D01`` ingested into ``work/store.zarr``: (store, footprint classifier, the pings'
    truth as arrays)."""
    from crustflow.simulate import simulate_cruise
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore

    root = simulate_cruise(work / "sim", "EA", dives=1, minutes=minutes, seed=seed, decimate=decimate, scenario=scenario)
    ingest(root, work / "store.zarr")
    classify, truth = _truth(root.parent / "EA-truth", "EA-D01")
    return CruiseStore(work / "store.zarr"), classify, {k: np.asarray(v) for k, v in truth.items()}


QUALITY_BANDS = (0.0, 6.0, 10.0, 20.0, 40.0, np.inf)


def scores(result, truth, track=None, cells=None, *, window_m: float = 1.0, noise_counts: float | None = None) -> dict:
    """Thickness, detection, quality bands, footprints, cover and buried-crust flags against the truth."""
    ok = ~(result.dropped.values | result.saturated.values | result.empty.values | result.bad_pose.values)
    crust = (truth["class"] == 0) & ok
    est = result.thickness_mm.values
    error = est[crust] - truth["thickness_mm"][crust]
    # the thickness the picker can reach: the true travel time read at V_res (2932 m/s), i.e. without the
    # crust's own sound-speed spread, which no single-channel picker can see
    nominal = truth["thickness_mm"] * 2932.0 / truth["v_crust_m_s"]
    picker_error = est[crust] - nominal[crust]
    non_crust = (truth["class"] != 0) & ok
    out = {"crust_pings": int(crust.sum()), "detection": float(np.isfinite(est[crust]).mean()),
           "median_abs_error_mm": float(np.nanmedian(np.abs(error))), "mae_mm": float(np.nanmean(np.abs(error))),
           "within_3mm": float(np.mean(np.abs(error) <= 3.0)),
           "within_3mm_of_detected": float(np.mean(np.abs(error[np.isfinite(error)]) <= 3.0)),
           "within_3mm_nominal_speed": float(np.mean(np.abs(picker_error) <= 3.0)),
           "mae_nominal_speed_mm": float(np.nanmean(np.abs(picker_error))),
           "within_3mm_nominal_of_detected": float(np.mean(np.abs(picker_error[np.isfinite(picker_error)]) <= 3.0)),
           "false_thickness_non_crust": float(np.isfinite(est[non_crust]).mean()) if non_crust.any() else float("nan"),
           "non_crust_pings": int(non_crust.sum()),
           "speed_bias_over_3mm": float(np.mean(np.abs(nominal[crust] - truth["thickness_mm"][crust]) > 3.0)),
           "bad_pose": int(result.bad_pose.values.sum()), "pose_clipped": int(result.pose_clipped.values.sum()),
           "gimbal_glitches": int(truth.get("gimbal_glitch", np.zeros(1)).sum()), "pings": int(result.sizes["ping"])}
    quality = result.quality.values[crust]
    error = np.where(np.isfinite(error), error, np.nan)
    bands = []
    for lo, hi in zip(QUALITY_BANDS[:-1], QUALITY_BANDS[1:]):
        inside = (quality >= lo) & (quality < hi)
        if inside.any():
            bands.append((lo, hi, int(inside.sum()), float(np.mean(np.abs(picker_error[inside]))),
                          float(np.mean(np.abs(error[inside]))), float(np.mean(np.abs(error[inside]) <= 3.0))))
    out["quality_bands"] = bands
    if "stack_length_m" in result:            # the stacked picker: which stack length each pick came from
        length = result.stack_length_m.values[crust]
        out["stack_lengths"] = [(float(v), int((length == v).sum()), float(np.mean(np.abs(picker_error[length == v]) <= 3.0)),
                                 float(np.mean(np.abs(picker_error[length == v])))) for v in np.unique(length[np.isfinite(length)])]
    good_pose = ~(result.dropped.values | result.bad_pose.values)
    source = result.footprint_source.values
    out["footprint_share"] = float(np.isfinite(result.hit_x.values[good_pose]).mean())
    out["footprint_share_echo_only"] = float((source[good_pose] == 1).mean())
    out["footprint_share_non_crust_echo_only"] = float((source[good_pose & (truth["class"] != 0)] == 1).mean())
    if track is not None:
        out["worst_2m_bias_mm"] = _worst_stretch_bias(result.time.values[crust], error, track)
        out["worst_2m_bias_nominal_mm"] = _worst_stretch_bias(result.time.values[crust], picker_error, track)
    # what the echoes allow: crust pings whose beam enters the crust (below the critical angle) and whose
    # interface echo stands over the receiver noise in a single ping (amplitude / noise sigma bands)
    entering = np.isfinite(truth["cos_refracted"][crust])
    out["beyond_critical"] = float(1 - entering.mean())
    out["detection_below_critical"] = float(np.isfinite(est[crust][entering]).mean())
    out["within_3mm_below_critical"] = float(np.mean(np.abs(error[entering]) <= 3.0))
    if noise_counts:
        ratio = truth["interface_counts"][crust] / noise_counts
        out["detection_by_interface_snr"] = [
            (lo, hi, int(((ratio >= lo) & (ratio < hi) & entering).sum()),
             float(np.isfinite(est[crust][(ratio >= lo) & (ratio < hi) & entering]).mean()),
             float(np.mean(np.abs(picker_error[(ratio >= lo) & (ratio < hi) & entering]) <= 3.0)))
            for lo, hi in ((0, 0.5), (0.5, 1), (1, 2), (2, 4), (4, np.inf)) if ((ratio >= lo) & (ratio < hi) & entering).any()]
    if cells is not None:
        out.update(_cover(result, cells, window_m))
    buried = truth["buried_crust"].astype(bool) & ok
    other = (truth["class"] != 0) & ~truth["buried_crust"].astype(bool) & ok
    out["buried_pings"] = int(buried.sum())
    out["buried_flagged"] = float(result.buried_crust.values[buried].mean()) if buried.any() else float("nan")
    out["buried_false"] = float(result.buried_crust.values[other].mean()) if other.any() else float("nan")
    return out


def _worst_stretch_bias(time: np.ndarray, error: np.ndarray, track: dict, stretch_m: float = 2.0) -> float:
    """Largest |median error| over 2 m stretches of the true track (stretches with at least 10 thicknesses)."""
    along = np.r_[0.0, np.cumsum(np.hypot(np.diff(track["x"]), np.diff(track["y"])))]
    s = np.interp(time, track["time"], along)
    k = np.floor(s / stretch_m).astype(int)
    worst = 0.0
    for stretch in np.unique(k):
        e = error[(k == stretch) & np.isfinite(error)]
        if len(e) >= 10:
            worst = max(worst, abs(float(np.median(e))))
    return worst


def _cover(result, cells: dict, window_m: float) -> dict:
    """Cover of the dive as the moving windows see it (true cell classes within ``window_m`` of each footprint),
    with every footprint and with echo footprints only, against the true cover of the swath's cells."""
    from scipy.spatial import cKDTree

    xy = np.column_stack([(cells["ix"] + 0.5) * 0.1, (cells["iy"] + 0.5) * 0.1])
    crust = cells["class"] == 0
    tree = cKDTree(xy)
    hit = np.column_stack([result.hit_x.values, result.hit_y.values])
    out = {"cover_true_pct": 100 * float(crust.mean())}
    for name, keep in (("all", np.isfinite(hit[:, 0])), ("echo_only", result.footprint_source.values == 1)):
        near = tree.query_ball_point(hit[keep], window_m)
        out[f"cover_windows_{name}_pct"] = 100 * float(np.mean([crust[n].mean() for n in near if len(n)]))
    return out


def csd_peer(amplitude: np.ndarray, roi_start: np.ndarray, pulse: np.ndarray, n_out: int, window: int, fs: float) -> np.ndarray:
    """The straightforward implementation: per ping, every window's FFT (scipy.fft), cross spectrum, band sum."""
    import scipy.fft

    freqs = np.fft.fftfreq(window, 1 / fs)
    keep = (freqs >= 70e3) & (freqs <= 300e3)
    p_conj = np.conj(scipy.fft.fft(pulse.astype(float), window))
    out = np.empty((len(amplitude), n_out))
    padded = np.pad(amplitude.astype(float), ((0, 0), (0, window)))
    for i in range(len(amplitude)):
        windows = np.lib.stride_tricks.sliding_window_view(padded[i], window)[roi_start[i]:roi_start[i] + 2 * n_out:2]
        out[i] = np.abs((scipy.fft.fft(windows, axis=1) * p_conj)[:, keep].sum(axis=1))
    return out


def csd_comparison(amplitude: np.ndarray, repeats: int = 1) -> dict:
    """The numba CSD kernel against the scipy.fft window peer on the same pings (median of ``repeats``)."""
    from crustflow.acoustic.csd import csd_envelope, first_echo
    from crustflow.config import Config
    from crustflow.io.pings import default_pulse

    pulse = default_pulse(2e6, 2e5)
    onset, *_ = first_echo(amplitude, len(pulse))
    roi = np.maximum(onset - 100, 0)
    config = Config()
    csd_envelope(amplitude[:10], roi[:10], pulse, config, 2e6)
    kernel, peer_times = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ours = csd_envelope(amplitude, roi, pulse, config, 2e6)
        kernel.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        peer = csd_peer(amplitude, roi, pulse, ours.shape[1], config.csd_window_samples, 2e6)
        peer_times.append(time.perf_counter() - t0)
    assert np.allclose(ours, peer, rtol=1e-6, atol=1e-3)
    kernel_s, peer_s = float(np.median(kernel)), float(np.median(peer_times))
    out = {"pings": len(amplitude), "kernel_pings_per_s": len(amplitude) / kernel_s,
           "peer_pings_per_s": len(amplitude) / peer_s, "ratio": peer_s / kernel_s}
    print(f"CSD kernel: {out['kernel_pings_per_s']:,.0f} pings/s; scipy.fft window peer "
          f"{out['peer_pings_per_s']:,.0f} pings/s; ratio {out['ratio']:.1f}x")
    return out


def main(argv=None) -> dict:
    from crustflow.simulate import scenario, simulate_cruise
    from crustflow.simulate.truth import read_truth_table
    from crustflow.stages.acoustic import dive_acoustic
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--scenario", nargs="+", default=["default", "hard"])
    parser.add_argument("--picker", nargs="+", default=["stacked", "viterbi", "hough"])
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON", help="a Config constant")
    args = parser.parse_args(argv)
    import json

    constants = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    work = Path(tempfile.mkdtemp(prefix="crustflow-eval-acoustic-"))
    results = {}
    try:
        for name in args.scenario:
            _, _, acoustics = scenario(name, seed=args.seed)
            root = simulate_cruise(work / name, "EA", dives=1, minutes=args.minutes, seed=args.seed, decimate=32,
                                   scenario=name)
            ingest(root, work / f"{name}.zarr")
            store = CruiseStore(work / f"{name}.zarr")
            classes, truth = _truth(root.parent / "EA-truth", "EA-D01")
            track = read_truth_table(root.parent / "EA-truth", "EA-D01", "track")
            cells = read_truth_table(root.parent / "EA-truth", "EA-D01", "cells")
            config = store.config().model_validate({**store.config().model_dump(), **constants})
            for picker in args.picker:
                dive_acoustic(store, "EA-D01", classes, picker=picker, config=config)   # compile, warm caches
                started = time.perf_counter()
                result = dive_acoustic(store, "EA-D01", classes, picker=picker, config=config)
                seconds = time.perf_counter() - started
                s = scores(result, truth, track, cells, noise_counts=acoustics.noise_counts)
                s["pings_per_s"] = result.sizes["ping"] / seconds
                results[(name, picker)] = s
                _print(name, acoustics.noise_counts, picker, s)
        # the CSD kernel alone against the peer, same pings
        amplitude = store.pings("EA-D01").isel(ping=slice(0, 2400)).load().amplitude.values
        results["csd"] = csd_comparison(amplitude)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return results


def _print(name: str, noise: float, picker: str, s: dict) -> None:
    print(f"{name} (noise {noise:g} counts), {picker}: within ±3 mm {100 * s['within_3mm']:.1f} % of {s['crust_pings']} "
          f"crust pings (of the detected {100 * s['within_3mm_of_detected']:.1f} %; against the truth at 2932 m/s "
          f"{100 * s['within_3mm_nominal_speed']:.1f} %, of the detected {100 * s['within_3mm_nominal_of_detected']:.1f} %, "
          f"MAE {s['mae_nominal_speed_mm']:.2f} mm), MAE {s['mae_mm']:.2f} mm, "
          f"median |error| {s['median_abs_error_mm']:.2f} mm, worst 2 m median bias {s.get('worst_2m_bias_mm', np.nan):.1f} mm, "
          f"detection {100 * s['detection']:.1f} %, false thickness {100 * s['false_thickness_non_crust']:.2f} % of "
          f"{s['non_crust_pings']} non-crust pings; whole stage {s['pings_per_s']:.0f} pings/s; sound-speed spread alone "
          f"> 3 mm on {100 * s['speed_bias_over_3mm']:.1f} % of crust pings")
    print(f"  footprints: {100 * s['footprint_share']:.1f} % of pings with a pose (echo only: "
          f"{100 * s['footprint_share_echo_only']:.1f} %; non-crust echo only {100 * s['footprint_share_non_crust_echo_only']:.1f} %); "
          f"cover from windows {s.get('cover_windows_all_pct', np.nan):.1f} % (echo footprints only "
          f"{s.get('cover_windows_echo_only_pct', np.nan):.1f} %), true {s.get('cover_true_pct', np.nan):.1f} %")
    print(f"  buried crust flagged on {100 * s['buried_flagged']:.1f} % of {s['buried_pings']} pings over it, "
          f"{100 * s['buried_false']:.2f} % elsewhere; pose: {s['bad_pose']} bad (glitches {s['gimbal_glitches']}), "
          f"{s['pose_clipped']} clipped, {s['pings']} pings kept")
    print(f"  beyond the critical angle: {100 * s['beyond_critical']:.1f} % of crust pings (no interface echo); detection "
          f"below it {100 * s['detection_below_critical']:.1f} %, within ±3 mm {100 * s['within_3mm_below_critical']:.1f} %; worst 2 m median bias at 2932 m/s "
          f"{s.get('worst_2m_bias_nominal_mm', np.nan):.1f} mm")
    for lo, hi, count, detected, within in s.get("detection_by_interface_snr", []):
        print(f"  interface echo {lo:g}-{hi:g} x noise sigma (one ping): {count} pings, detection {100 * detected:.0f} %, "
              f"within ±3 mm at 2932 m/s {100 * within:.0f} %")
    for length, count, within, mae in s.get("stack_lengths", []):
        print(f"  stacked over {length:g} m: {count} crust pings, at 2932 m/s within ±3 mm {100 * within:.1f} %, MAE {mae:.2f} mm")
    for lo, hi, count, picker_mae, mae, within in s["quality_bands"]:
        print(f"  quality {lo:g}-{hi:g}: {count} pings, mean |error| {mae:.2f} mm ({picker_mae:.2f} mm at 2932 m/s), "
              f"within ±3 mm {100 * within:.0f} %")


if __name__ == "__main__":
    main()
