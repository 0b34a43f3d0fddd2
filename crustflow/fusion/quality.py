"""What a pick's quality makes of it in fusion: its picking error and its weight (issues #14, #16).

The stacked picker's ``quality`` is the interface SNR in noise sigmas, and
``quality_relative`` that over the median quality of the frame's picks. On
simulator truth (``benchmarks/calibrate_quality.py``, README "Hard ground": mean
absolute error at V_res per band) the picking error falls with the quality, and
a pick under ``quality_relative_min`` (half) of its frame's median is a doubtful
one on any ground: on the default ground a 6-10 sigma pick is such an outlier
among 20-40 sigma picks, on the hard ground it is the typical, good pick. A
ping's picking sigma is that of its band, ``sqrt(pi / 2) x MAE`` (the sigma of a
normal error with that mean absolute value; the weak picks are heavier-tailed
than that, so it understates their tail), from ``quality_band_mae_weak_mm`` for
the relatively weak ones. A quality under the lowest edge, or none, gets the
lowest band's error; pings without ``quality_relative`` (stores written before
it) take the plain table.
Other pickers' ``quality`` is a different measure that nobody calibrated: their
pings get the constant ``picking_error_mm``. The weak picks' table is not a
calibration either (one dive's MAE of its weak 6-10 sigma picks ranges 2.5-16 mm
on the default ground, s6), so :func:`sigma_calibrated` flags which sigmas are.

In the thickness extrapolation (:func:`crustflow.fusion.maps.fuse`) a pick
weighs ``1 / sigma^2`` (``fusion_quality_weights = "inverse_variance"``), so a
6-10 sigma pick (18 mm on the default scene) barely counts beside a 20 sigma
one (0.9 mm) but still gives a thickness where it is alone; ``"equal"`` is the
thesis. Picks under ``fusion_min_quality`` are left out altogether.
"""
from __future__ import annotations

import numpy as np

from ..config import Config

CALIBRATED_PICKERS = ("stacked",)
MAE_TO_SIGMA = float(np.sqrt(np.pi / 2))


def picking_sigma_mm(quality, thickness_mm, config: Config, quality_relative=None) -> np.ndarray:
    """Per ping: 1-sigma picking error (mm) from its quality band, and for a pick under
    ``quality_relative_min`` of its frame's median quality from the weak picks' table; NaN where the ping has
    no thickness."""
    t = np.asarray(thickness_mm, float)
    if config.picker not in CALIBRATED_PICKERS:
        return np.where(np.isfinite(t), config.picking_error_mm, np.nan)
    q = np.asarray(quality, float)
    band = np.clip(np.searchsorted(np.asarray(config.quality_band_edges), np.nan_to_num(q, nan=-np.inf),
                                   side="right") - 1, 0, None)
    mae = np.asarray(config.quality_band_mae_mm)[band]
    if quality_relative is not None:
        weak = np.nan_to_num(np.asarray(quality_relative, float), nan=np.inf) < config.quality_relative_min
        mae = np.where(weak, np.asarray(config.quality_band_mae_weak_mm)[band], mae)
    return np.where(np.isfinite(t), MAE_TO_SIGMA * mae, np.nan)


def sigma_calibrated(quality, thickness_mm, config: Config, quality_relative=None) -> np.ndarray:
    """Per ping: whether its picking sigma is a calibrated figure. True for a stacked pick at or above
    ``quality_relative_min`` of its frame's median quality; False for the weak ones (their table is a rough
    middle of a wide, seed-dependent range, README "A calibrated quality"), for other pickers (the constant
    ``picking_error_mm``), for pings of stores without ``quality_relative`` and for pings without a thickness."""
    t = np.asarray(thickness_mm, float)
    if config.picker not in CALIBRATED_PICKERS or quality_relative is None:
        return np.zeros(t.shape, bool)
    relative = np.asarray(quality_relative, float)
    return np.isfinite(t) & np.isfinite(relative) & (relative >= config.quality_relative_min)


def kept_picks(quality, thickness_mm, config: Config) -> np.ndarray:
    """Pings whose thickness enters fusion: measured, and (stacked picker) quality >= ``fusion_min_quality``."""
    t = np.asarray(thickness_mm, float)
    if config.picker not in CALIBRATED_PICKERS or config.fusion_min_quality <= 0:
        return np.isfinite(t)
    return np.isfinite(t) & (np.nan_to_num(np.asarray(quality, float), nan=-np.inf) >= config.fusion_min_quality)


def pick_weights(sigma_mm, config: Config) -> np.ndarray:
    """Weight of each pick in the extrapolation, 1 / sigma^2 (only ratios matter), or 1 for ``"equal"``;
    a NaN sigma (no thickness) weighs 0."""
    sigma = np.asarray(sigma_mm, float)
    if config.fusion_quality_weights == "equal":
        return np.where(np.isfinite(sigma), 1.0, 0.0)
    return np.where(np.isfinite(sigma), 1.0 / np.maximum(np.nan_to_num(sigma, nan=1.0), 1e-3) ** 2, 0.0)
