"""Would a phase-coherent stack reach the detection target (issue 14)? An upper bound on a simulated dive.

``eval_detect_bound`` shows that no envelope (incoherent) stack lifts the hard scenario's weak interface over the
stacked picker's threshold on 90 % of the crust pings. A coherent stack adds the pings' complex matched-filter
outputs, phase-referenced to each ping's own seafloor echo, so noise falls as 1/sqrt(n) and a weak echo is not
squared away. It needs each ping's interface delay to a fraction of the 200 kHz period (0.5 us at 2 MHz). This
benchmark measures, for each crust ping (every ``--stride``-th), the coherent stack's SNR over ``--lengths`` of
track at the interface, with the delays of the stack's pings taken

- from each ping's true delay (the oracle: what the information allows),
- from the centre ping's true normal delay and the simulator's true refraction cosines,
- from the centre ping's true normal delay and the acoustic stage's refraction cosines (what crustflow knows),

and the envelope stack at the last delays, for comparison. Each is a bound: the true centre delay spares the
search over depths that a picker must make (and pay for in false alarms).

The simulator's interface is a mirror: its echo keeps one phase against the seafloor echo from ping to ping. A
real crust/substrate interface is rough at the 15 mm wavelength in crust; ``--roughness-rad`` multiplies each ping's
interface term by exp(i phi), phi a Gaussian field along the track with that rms (rad) and a correlation length of
``--roughness-m`` (a footprint), to show how fast the coherent gain goes (noise is circular, so rotating a ping's
whole output rotates only its echo in distribution).

    python -m benchmarks.eval_coherent_bound [--scenario hard] [--seed 5] [--minutes 10] [--lengths 0.5 1 2]
        [--roughness-rad 0 0.5 1 2] [--roughness-m 0.03] [--stride 5]
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import numpy as np

WINDOW_SAMPLES = 700        # from 200 samples before the seafloor onset: 350 us, 240 mm of crust at normal incidence
LEAD_SAMPLES = 200
NOISE_SAMPLES = (700, 250)  # the noise reference: from 700 to 250 samples before the onset


def analytic_outputs(amplitude: np.ndarray, onset: np.ndarray, pulse: np.ndarray, fs: float, f0: float):
    """Per ping, the analytic matched filter's baseband output over the window after ``onset - LEAD_SAMPLES``
    (ping, sample), and the noise power of the same filter before the onset."""
    from scipy.signal import fftconvolve, hilbert

    start = np.rint(onset).astype(int) - LEAD_SAMPLES
    take = start[:, None] + np.arange(WINDOW_SAMPLES)[None, :]
    first, last = NOISE_SAMPLES
    noise = start[:, None] + LEAD_SAMPLES - first + np.arange(first - last)[None, :]
    rows = np.arange(len(amplitude))[:, None]
    seg = amplitude[rows, np.clip(take, 0, amplitude.shape[1] - 1)].astype(float)
    quiet = amplitude[rows, np.clip(noise, 0, amplitude.shape[1] - 1)].astype(float)
    analytic_pulse = hilbert(np.r_[pulse, np.zeros(24)])[:len(pulse)]
    h = np.conj(analytic_pulse)[::-1][None, :]
    n = WINDOW_SAMPLES - len(pulse)
    y = fftconvolve(seg, h, mode="full", axes=1)[:, len(pulse) - 1:len(pulse) - 1 + n]
    yn = fftconvolve(quiet, h, mode="full", axes=1)[:, len(pulse) - 1:len(pulse) - 1 - len(pulse) + quiet.shape[1]]
    baseband = y * np.exp(-2j * np.pi * f0 / fs * np.arange(n))[None, :]
    return baseband, float(np.mean(np.abs(yn) ** 2)), start


def at(z: np.ndarray, rows: np.ndarray, position: np.ndarray) -> np.ndarray:
    """``z[rows[i]]`` linearly interpolated at the fractional sample ``position[i]``."""
    i = np.clip(np.floor(position).astype(int), 0, z.shape[1] - 2)
    fraction = position - i
    return z[rows, i] * (1 - fraction) + z[rows, i + 1] * fraction


def seafloor_peaks(z: np.ndarray) -> np.ndarray:
    """Each ping's seafloor peak (fractional sample) within +-15 samples of the window's onset, parabolic."""
    rows = np.arange(len(z))
    k = LEAD_SAMPLES - 15 + np.abs(z[:, LEAD_SAMPLES - 15:LEAD_SAMPLES + 16]).argmax(1)
    a, b, c = (np.abs(z[rows, np.clip(k + o, 0, z.shape[1] - 1)]) for o in (-1, 0, 1))
    den = a - 2 * b + c
    return k + np.where(den < 0, 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)


def rough_phase(along_m: np.ndarray, rms_rad: float, length_m: float, rng: np.random.Generator) -> np.ndarray:
    """A Gaussian phase field along the track with rms ``rms_rad`` and correlation length ``length_m``."""
    from scipy.ndimage import gaussian_filter1d

    if rms_rad == 0:
        return np.zeros(len(along_m))
    spacing = max(float(np.median(np.diff(along_m))), 1e-6)
    field = gaussian_filter1d(rng.standard_normal(len(along_m)), max(length_m / spacing, 0.5))
    return rms_rad * field / field.std()


def stack_snr(terms: np.ndarray, power: float) -> tuple[float, float]:
    """(coherent, envelope) SNR in noise sigmas of the mean of ``terms`` (complex, unit-phase-referenced)."""
    n = len(terms)
    if n == 0:                      # no ping of the stack has a delay (the stage puts them beyond the critical angle)
        return -np.inf, -np.inf
    s = np.sqrt(power / (2 * n))
    coherent = (np.abs(terms.mean()) - s * np.sqrt(np.pi / 2)) / (s * np.sqrt((4 - np.pi) / 2))
    mu, sd = np.sqrt(np.pi * power / 4), np.sqrt((4 - np.pi) * power / 4)
    envelope = (np.abs(terms).mean() - mu) / (sd / np.sqrt(n))
    return float(coherent), float(envelope)


def dive_bound(inputs: dict, lengths: tuple, roughness: tuple, roughness_m: float, stride: int, seed: int) -> dict:
    """Per stack length and roughness, the share of the centres whose stack reaches each SNR, by delay source."""
    z, power, k0, u0 = inputs["z"], inputs["power"], inputs["k0"], inputs["u0"]
    along, delay, cos_true, cos_stage = inputs["along"], inputs["delay"], inputs["cos_true"], inputs["cos_stage"]
    normal = delay * cos_true
    rng = np.random.default_rng(seed)
    centres = np.flatnonzero(np.isfinite(delay))[::stride]
    out = {}
    for rms in roughness:
        phase = np.exp(1j * rough_phase(along, rms, roughness_m, rng))
        for L in lengths:
            lo = np.searchsorted(along, along - L / 2)
            hi = np.searchsorted(along, along + L / 2, side="right")
            snr = {k: [] for k in ("oracle", "true cos", "stage cos", "envelope, stage cos")}
            for j in centres:
                rows = np.arange(lo[j], hi[j])
                for name, d in (("oracle", np.nan_to_num(delay[rows], nan=delay[j])),
                                ("true cos", normal[j] / np.nan_to_num(cos_true[rows], nan=cos_true[j])),
                                ("stage cos", normal[j] / np.nan_to_num(cos_stage[rows], nan=np.nanmedian(cos_stage[rows])))):
                    use = np.isfinite(d) & np.isfinite(k0[rows])
                    r, d = rows[use], d[use]
                    terms = at(z, r, k0[r] + d) * np.conj(u0[r]) * np.exp(2j * np.pi * inputs["f0_fs"] * d) * phase[r]
                    coherent, envelope = stack_snr(terms, power)
                    snr[name].append(coherent)
                    if name == "stage cos":
                        snr["envelope, stage cos"].append(envelope)
            out[(rms, L)] = {k: np.asarray(v) for k, v in snr.items()}
    return out


def dive_inputs(store, dive: str, truth: dict, classify, config) -> dict:
    """The raw pings of the dive's crust pings as matched-filter outputs, with the truth's delays and cosines and
    the acoustic stage's refraction cosines."""
    from crustflow.acoustic import _kernels
    from crustflow.io.pings import default_pulse
    from crustflow.stages.acoustic import dive_acoustic

    result = dive_acoustic(store, dive, classify, config=config)
    pings, part = store.pings(dive).load(), store.ping_part(dive)
    fs, f0 = float(part.attrs["sample_rate_hz"]), float(part.attrs["pulse_frequency_hz"])
    assert np.allclose(pings.time.values, truth["time"]) and np.allclose(result.time.values, truth["time"])
    crust = ((truth["class"] == 0) & ~truth["dropped"].astype(bool) & ~truth["saturated"].astype(bool)
             & (classify(truth["hit_x"], truth["hit_y"]) == 0))
    idx = np.flatnonzero(crust)
    raw = np.ascontiguousarray(pings.amplitude.values[idx])
    clean = np.empty(raw.shape)
    _kernels.despike(raw, config.despike_ratio, config.despike_floor_counts, clean)    # the stage's spike removal
    z, power, start = analytic_outputs(clean, truth["tau0_s"][idx] * fs,
                                       default_pulse(fs, f0, config.pulse_length_s).astype(float), fs, f0)
    k0 = seafloor_peaks(z)
    z0 = at(z, np.arange(len(z)), k0)
    cos_w = result.cos_incidence.values[idx]
    sin_c = config.sound_speed_crust_m_s / config.sound_speed_water_m_s * np.sqrt(np.clip(1 - cos_w ** 2, 0, 1))
    cos_stage = np.where(sin_c < 1, np.sqrt(np.clip(1 - sin_c ** 2, 0, 1)), np.nan)
    hx, hy = truth["hit_x"][idx], truth["hit_y"][idx]
    return {"z": z, "power": power, "k0": k0, "u0": z0 / np.abs(z0), "f0_fs": f0 / fs,
            "along": np.r_[0.0, np.cumsum(np.hypot(np.diff(hx), np.diff(hy)))],
            "delay": (truth["tau1_s"][idx] - truth["tau0_s"][idx]) * fs, "cos_true": truth["cos_refracted"][idx],
            "cos_stage": cos_stage, "crust_pings": len(idx)}


def report(bound: dict, n: int, threshold: float) -> dict:
    """Shares of the centres over ``threshold``, printed (centres beyond the critical angle are not centres: the
    share of all crust pings is lower by that fraction)."""
    out = {}
    print(f"{n} crust pings; share of the centres (crust pings below the critical angle) over {threshold:g} sigma:")
    for (rms, L), snr in bound.items():
        out[(rms, L)] = {k: float(np.mean(v >= threshold)) for k, v in snr.items()}
        print(f"  roughness {rms:g} rad, {L:g} m: " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in out[(rms, L)].items()))
    return out


def main(argv=None) -> dict:
    from benchmarks.eval_acoustic import simulated_dive

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="hard")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--lengths", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    parser.add_argument("--roughness-rad", type=float, nargs="+", default=[0.0, 0.5, 1.0, 2.0])
    parser.add_argument("--roughness-m", type=float, default=0.03)
    parser.add_argument("--stride", type=int, default=5)
    parser.add_argument("--decimate", type=int, default=32)
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="crustflow-coherent-bound-"))
    try:
        store, classify, truth = simulated_dive(work, scenario=args.scenario, seed=args.seed, minutes=args.minutes,
                                                decimate=args.decimate)
        config = store.config()
        inputs = dive_inputs(store, "EA-D01", truth, classify, config)
        bound = dive_bound(inputs, tuple(args.lengths), tuple(args.roughness_rad), args.roughness_m, args.stride, args.seed)
        return report(bound, inputs["crust_pings"], config.min_interface_snr)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
