"""How far stacking can reach (issue 14): for each crust ping of a simulated dive, the interface's stacked SNR at
its true depth (the simulator's truth), with the stacked picker's frame, noise and threshold.

Three alignments of the stack: along the beam (the s4 picker), normal to the seafloor with the stage's refraction
cosines (``stack_normal_depth``), and each column shifted to its ping's true interface row (the best any
alignment could do). A ping counts where its column has a depth peak over ``min_interface_snr`` within +-1 row
of the true row. Shares are of the crust pings with an echo footprint (truth class crust, classed crust); those
beyond the critical angle (no interface echo) count as not reached, and the bands of one ping's echo over the
receiver noise are of the others.

    python -m benchmarks.eval_detect_bound [--scenario hard] [--seed 5] [--minutes 10] [--lengths 0.2 0.5 1 2 4]
        [--threshold 5]
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import numpy as np

ALIGNMENTS = ("along the beam", "normal to the seafloor", "on the true depth")
SNR_BANDS = ((0.0, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, np.inf))     # one ping's interface echo / noise sigma


def snr_at_rows(snr: np.ndarray, peaks: np.ndarray, rows: np.ndarray, columns: np.ndarray, halfwidth: int = 1
                ) -> np.ndarray:
    """Per i, the largest ``snr[:, columns[i]]`` within ``rows[i] +- halfwidth`` where ``peaks`` has a peak
    there (-inf where none, or where ``rows[i]`` is negative)."""
    r = np.arange(snr.shape[0])[:, None]
    near = (np.abs(r - rows[None, :]) <= halfwidth) & (peaks[:, columns] > 0) & (rows[None, :] >= 0)
    return np.where(near, snr[:, columns], -np.inf).max(axis=0, initial=-np.inf)


def shifted_to(frame: np.ndarray, rows: np.ndarray, to_row: int) -> np.ndarray:
    """Each column moved up or down by whole rows so that its row ``rows[c]`` lands on ``to_row`` (edge rows
    repeated; a column with a negative row stays)."""
    shift = np.where(rows >= 0, rows - to_row, 0)
    source = np.clip(np.arange(frame.shape[0])[:, None] + shift[None, :], 0, frame.shape[0] - 1)
    return np.take_along_axis(frame, source, axis=0)


def frame_inputs(store, dive: str, t0: float, t1: float, classify, config, pose) -> dict | None:
    """The stacked picker's inputs for the pings of [t0, t1), as the acoustic stage builds them."""
    from crustflow.acoustic import thickness
    from crustflow.io.pings import default_pulse
    from crustflow.stages.acoustic import range_terrain

    pings = store.pings(dive, t0, t1)
    if pings is None or pings.sizes["ping"] == 0:
        return None
    pings, part = pings.load(), store.ping_part(dive, t0)
    fs = float(part.attrs["sample_rate_hz"])
    pulse = part["pulse"].values if "pulse" in part else default_pulse(fs, float(part.attrs["pulse_frequency_hz"]),
                                                                      config.pulse_length_s)
    echoes = thickness.band_filter(pings.amplitude.values, pulse, fs, config)
    region = thickness.signal_region(echoes, ~(echoes.dropped | echoes.empty), fs, float(part.attrs["record_delay_s"]), config)
    feet = thickness.ping_footprints(region, pings.time.values, pings.gimbal_roll.values, pings.gimbal_pitch.values, pose,
                                     range_terrain(store, dive, t0, t1, config), config)
    classes = np.full(pings.sizes["ping"], -1, np.int8)
    at = np.isfinite(feet["hit"][:, 0])
    classes[at] = classify(feet["hit"][at, 0], feet["hit"][at, 1])
    profiles = thickness.depth_profiles(echoes, region, feet["echo"], config)
    spatial, column_ping, trace = thickness.spatial_frame(feet["hit"], feet["echo"], profiles, config, corrected=False)
    return {"time": pings.time.values, "spatial": spatial, "column_ping": column_ping, "trace": trace, "classes": classes,
            "echo": feet["echo"], "cos": feet["cos_refracted"], "profiles": profiles, "fs": fs}


def frame_bound(inputs: dict, truth: dict, lengths: tuple, config) -> dict[str, np.ndarray]:
    """Per crust ping of the frame: its single-ping interface SNR, and its stacked SNR at the true row for each
    alignment and stack length (``(alignment, length)`` keys; -inf where not a peak there)."""
    from crustflow.acoustic import picking

    if len(inputs["column_ping"]) == 0:
        return {}
    ti = np.searchsorted(truth["time"], inputs["time"])
    lead, classes, cp = inputs["profiles"]["lead_rows"], inputs["classes"], inputs["column_ping"]
    depth_m = inputs["profiles"]["depth_m"]
    true_row = lead + (truth["tau1_s"][ti] - truth["tau0_s"][ti]) * inputs["fs"] / config.csd_x_shift   # along the beam
    cos = picking.stacking_cos(classes, inputs["cos"], config)
    col_of = np.clip(np.rint(np.nan_to_num(inputs["trace"]) / config.trace_step_m).astype(np.int64), 0, len(cp) - 1)
    p = np.flatnonzero((truth["class"][ti] == 0) & (classes == 0) & inputs["echo"])
    at_row = {ALIGNMENTS[0]: true_row, ALIGNMENTS[1]: lead + (true_row - lead) * cos, ALIGNMENTS[2]: np.full(len(ti), 60.0)}
    frames = {ALIGNMENTS[0]: inputs["spatial"], ALIGNMENTS[1]: picking.normal_rows(inputs["spatial"], cos[cp], lead),
              ALIGNMENTS[2]: shifted_to(inputs["spatial"], np.rint(np.nan_to_num(true_row[cp], nan=-1)).astype(np.int64), 60)}
    allowed = (depth_m >= config.thickness_min_mm / 1000) & (depth_m <= config.thickness_max_mm / 1000)
    quiet, crust_cols = inputs["profiles"]["quiet"][cp].T, classes[cp] == 0
    out = {"single": truth["interface_counts"][ti][p], "entering": np.isfinite(truth["cos_refracted"][ti][p])}
    for name, frame in frames.items():
        rows = np.rint(np.nan_to_num(at_row[name][p], nan=-1)).astype(np.int64)
        for length in lengths:
            _, snr = picking.stacked_snr(frame, quiet, max(1, int(round(length / config.trace_step_m))), crust_cols)
            at = snr_at_rows(snr, picking.peak_map(snr, allowed, config.prominence_rows), rows, col_of[p])
            out[(name, length)] = np.where(out["entering"], at, -np.inf)     # beyond the critical angle: no echo
    return out


def dive_bound(store, dive: str, truth: dict, classify, lengths: tuple, config) -> dict[str, np.ndarray]:
    """:func:`frame_bound` over every acoustic frame of the dive, concatenated."""
    from crustflow.sections import piece_range
    from crustflow.stages.acoustic import dive_pose, frame_table

    frames, pose, parts = frame_table(store, dive, config), dive_pose(store, dive), []
    for f in range(len(frames.t_start)):
        inputs = frame_inputs(store, dive, *piece_range(frames.t_start, frames.t_end, f), classify, config, pose)
        if inputs is not None:
            parts.append(frame_bound(inputs, truth, lengths, config))
    parts = [q for q in parts if q]
    return {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}


def report(bound: dict, lengths: tuple, noise_counts: float, threshold: float) -> dict:
    """Shares of crust pings whose stacked SNR at the true row reaches ``threshold``, printed."""
    n = len(bound["single"])
    reached = {k: v >= threshold for k, v in bound.items() if isinstance(k, tuple)}
    out = {"crust_pings": n, "beyond_critical": float(1 - bound["entering"].mean())}
    print(f"{n} crust pings with an echo footprint, {100 * out['beyond_critical']:.1f} % beyond the critical angle; "
          f"share with the interface over {threshold:g} sigma at its true depth:")
    for name in ALIGNMENTS:
        best = np.any([reached[(name, L)] for L in lengths], axis=0)
        out[name] = {**{L: float(reached[(name, L)].mean()) for L in lengths}, "any": float(best.mean())}
        print(f"  {name}: " + ", ".join(f"{L:g} m {100 * out[name][L]:.1f} %" for L in lengths) +
              f"; any of them {100 * out[name]['any']:.1f} %")
        single = bound["single"] / noise_counts
        for lo, hi in SNR_BANDS:
            m = (single >= lo) & (single < hi) & bound["entering"]
            if m.any():
                print(f"    one ping's echo {lo:g}-{hi:g} sigma: {m.sum()} pings, any stack {100 * best[m].mean():.0f} %")
    return out


def main(argv=None) -> dict:
    from benchmarks.eval_acoustic import simulated_dive
    from crustflow.simulate import scenario

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="hard")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--lengths", type=float, nargs="+", default=[0.2, 0.5, 1.0, 2.0, 4.0])
    parser.add_argument("--decimate", type=int, default=32)
    parser.add_argument("--threshold", type=float, default=None, help="noise sigmas (default: min_interface_snr)")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="crustflow-detect-bound-"))
    try:
        _, _, acoustics = scenario(args.scenario, seed=args.seed)
        store, classify, truth = simulated_dive(work, scenario=args.scenario, seed=args.seed, minutes=args.minutes,
                                                decimate=args.decimate)
        config = store.config()
        bound = dive_bound(store, "EA-D01", truth, classify, tuple(args.lengths), config)
        threshold = config.min_interface_snr if args.threshold is None else args.threshold
        return report(bound, tuple(args.lengths), acoustics.noise_counts, threshold)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
