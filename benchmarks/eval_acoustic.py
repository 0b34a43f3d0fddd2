"""Acoustic stage against the simulator's truth, both pickers, two noise levels; throughput; CSD vs a numpy/scipy peer.

    python -m benchmarks.eval_acoustic [--minutes 10] [--noise 60 150]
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


def scores(result, truth) -> dict:
    ok = ~(result.dropped.values | result.saturated.values | result.empty.values)
    crust = (truth["class"] == 0) & ok
    est = result.thickness_mm.values
    error = est[crust] - truth["thickness_mm"][crust]
    return {"crust_pings": int(crust.sum()), "detection": float(np.isfinite(est[crust]).mean()),
            "median_abs_error_mm": float(np.nanmedian(np.abs(error))),
            "within_3mm": float(np.mean(np.abs(error) <= 3.0)),
            "false_thickness_non_crust": float(np.isfinite(est[(truth["class"] != 0) & ok]).mean())
            if ((truth["class"] != 0) & ok).any() else float("nan"),
            "non_crust_pings": int(((truth["class"] != 0) & ok).sum()),
            # what no picker can remove: V_res assumes 2932 m/s, the crust's own speed varies +-6 %
            "speed_bias_over_3mm": float(np.mean(np.abs(truth["thickness_mm"][crust] * (2932.0 / truth["v_crust_m_s"][crust] - 1)) > 3.0))}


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
    from crustflow.stages.acoustic import dive_acoustic
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore
    from crustflow.simulate import Acoustics, simulate_cruise

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--noise", type=float, nargs="+", default=[60.0, 150.0])
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="crustflow-eval-acoustic-"))
    results = {}
    try:
        for noise in args.noise:
            root = simulate_cruise(work / f"n{noise:g}", "EA", dives=1, minutes=args.minutes, seed=5, decimate=32,
                                   acoustics=Acoustics(noise_counts=noise))
            ingest(root, work / f"n{noise:g}.zarr")
            store = CruiseStore(work / f"n{noise:g}.zarr")
            classes, truth = _truth(root.parent / "EA-truth", "EA-D01")
            for picker in ("viterbi", "hough"):
                dive_acoustic(store, "EA-D01", classes, picker=picker)              # compile, warm caches
                started = time.perf_counter()
                result = dive_acoustic(store, "EA-D01", classes, picker=picker)
                seconds = time.perf_counter() - started
                s = scores(result, truth)
                s["pings_per_s"] = result.sizes["ping"] / seconds
                results[(noise, picker)] = s
                print(f"noise {noise:g} counts, {picker:>7}: median |error| {s['median_abs_error_mm']:.2f} mm, "
                      f"within ±3 mm {100 * s['within_3mm']:.1f} % of {s['crust_pings']} crust pings, detection "
                      f"{100 * s['detection']:.1f} %, false thickness {100 * s['false_thickness_non_crust']:.2f} % of "
                      f"{s['non_crust_pings']} non-crust pings; whole stage {s['pings_per_s']:.0f} pings/s; "
                      f"sound-speed bias alone > 3 mm on {100 * s['speed_bias_over_3mm']:.1f} % of crust pings")
        # the CSD kernel alone against the peer, same pings
        amplitude = store.pings("EA-D01").isel(ping=slice(0, 2400)).load().amplitude.values
        results["csd"] = csd_comparison(amplitude)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return results


if __name__ == "__main__":
    main()
