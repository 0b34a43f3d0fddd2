"""The CSD band filter (method.md §3.1) and the search for each ping's first strong echo."""
from __future__ import annotations

import numpy as np

from ..config import Config
from ..errors import CrustflowError
from . import _kernels


def reference_kernel(pulse: np.ndarray, window: int, sample_rate_hz: float, band_hz: tuple[float, float]) -> np.ndarray:
    """Complex taps h (window,) with sum_m x[k+m] h[m] = sum over band bins of X_k(f) P*(f).

    X_k is the DFT of the window starting at k and P the DFT of the pulse
    padded to the window; only positive in-band bins are kept, so the sum is
    the analytic (envelope-ready) band-limited correlation at lag k.
    """
    if len(pulse) > window:
        raise CrustflowError(f"CSD window ({window} samples) must be at least the pulse length ({len(pulse)})")
    spectrum = np.fft.fft(np.asarray(pulse, float), window)
    freqs = np.fft.fftfreq(window, 1.0 / sample_rate_hz)
    spectrum[(freqs < band_hz[0]) | (freqs > band_hz[1])] = 0.0
    return window * np.conj(np.fft.ifft(spectrum))


def first_echo(amplitude: np.ndarray, pulse_samples: int, noise_samples: int = 1000, *, config: Config | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Onset sample of each ping's first strong echo and the dropped / saturated / empty flags.

    The rectified record is despiked (3-sample median: shot noise is one
    sample wide) and averaged over half a pulse; the onset is the first sample
    above a quarter of the strongest level. The first ``record_blank_s`` of the record (transmit ringing,
    reverberation) are skipped; the ``noise_samples`` after them (1000 = 0.375 m of range at 2 MHz) hold
    no echo and set the noise level. A ping with ``saturated_samples`` or more samples at ``saturation_counts``
    or beyond is saturated.
    """
    config = config or Config()
    if amplitude.dtype.kind not in "iu" or amplitude.dtype.itemsize > 2:
        raise CrustflowError(f"first_echo: expected integer ADC counts of at most 16 bits, got {amplitude.dtype}")
    n = len(amplitude)
    # transmit ringing and reverberation fill the first samples of a record: the search starts after them
    blank = min(int(round(config.record_blank_s * config.sample_rate_hz)), max(0, amplitude.shape[1] - 2 * pulse_samples))
    onset = np.empty(n, np.int64)
    peak = np.empty(n)
    noise = np.empty(n)
    a_max, clipped = np.empty(n), np.empty(n, np.int64)
    _kernels.echo_search(amplitude, blank, max(2, pulse_samples // 2), noise_samples, 0.25, float(config.saturation_counts),
                         onset, peak, noise, a_max, clipped)
    dropped = a_max == 0
    saturated = clipped >= config.saturated_samples
    empty = ~dropped & (peak < config.echo_over_noise * (noise + 1e-9))
    return onset, dropped, saturated, empty


def csd_envelope(amplitude: np.ndarray, roi_start: np.ndarray, pulse: np.ndarray, config: Config,
                 sample_rate_hz: float) -> np.ndarray:
    """(ping, row) envelope of the band-limited cross-correlation, every ``csd_x_shift`` samples from ``roi_start``."""
    amplitude = np.ascontiguousarray(amplitude)
    if amplitude.ndim != 2 or len(roi_start) != len(amplitude):
        raise CrustflowError(f"csd_envelope: expected (ping, sample) amplitudes and one roi start per ping, "
                             f"got {amplitude.shape} and {len(roi_start)}")
    kernel = reference_kernel(pulse, config.csd_window_samples, sample_rate_hz, (config.csd_band_low_hz, config.csd_band_high_hz))
    n_out = config.roi_samples // config.csd_x_shift
    out = np.empty((len(amplitude), n_out))
    _kernels.csd_envelope(amplitude, np.asarray(roi_start, np.int64), n_out, config.csd_x_shift,
                          np.ascontiguousarray(kernel.real), np.ascontiguousarray(kernel.imag), out)
    return out
