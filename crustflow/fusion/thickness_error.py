"""Thickness uncertainty per ping, and what it makes of a window's and the cruise's mean (issue #16).

A ping's thickness is ``v_crust * two-way time / 2`` (times the cosine of the
path through the crust where a refraction/slope correction applies), so its
1-sigma error combines in quadrature

* the picking error of the secondary reflection (``picking_sigma_mm``, per ping:
  from the pick's quality as calibrated on simulator truth by the acoustic stage,
  or the constant ``picking_error_mm`` where the pings carry none),
* the spread of the crust sound speed, ``t * sd(v) / v`` (thesis 3.5: 6.1 %),
* the slope used by the refraction correction, ``t * tan(slope) * sd(slope)``
  (the derivative of ``t / cos(slope)``); zero on flat ground.

Averaging over pings shrinks the picking part (by the effective number of
independent pings, not their count: neighbouring picks share an interface
track) but not the sound-speed part, which is one calibration for the cruise.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import CrustflowError


def ping_thickness_sigma_mm(thickness_mm, picking_sigma_mm, *, sound_speed_rel_sd: float,
                            slope_deg=None, slope_sigma_deg: float = 0.0) -> dict[str, np.ndarray]:
    """Per ping: the random (picking), systematic (sound speed) and slope parts and their quadrature
    sum ``total`` (mm); NaN where the ping has no thickness."""
    t = np.asarray(thickness_mm, float)
    pick = np.broadcast_to(np.asarray(picking_sigma_mm, float), t.shape)
    if (pick[np.isfinite(pick)] < 0).any() or sound_speed_rel_sd < 0 or slope_sigma_deg < 0:
        raise CrustflowError("ping_thickness_sigma_mm: errors must be >= 0")
    slope = np.zeros_like(t) if slope_deg is None else np.broadcast_to(np.asarray(slope_deg, float), t.shape)
    if (np.abs(slope[np.isfinite(slope)]) >= 90).any():
        raise CrustflowError("ping_thickness_sigma_mm: slope must be within (-90, 90) degrees")
    speed = sound_speed_rel_sd * t
    slope_part = t * np.abs(np.tan(np.radians(np.nan_to_num(slope)))) * np.radians(slope_sigma_deg)
    total = np.sqrt(pick ** 2 + speed ** 2 + slope_part ** 2)
    missing = ~np.isfinite(t)
    return {name: np.where(missing, np.nan, v) for name, v in
            (("picking", pick), ("sound_speed", speed), ("slope", slope_part), ("total", total))}


def effective_count(n: int, correlation_steps: float) -> float:
    """Independent observations among ``n`` consecutive ones correlated over ``correlation_steps`` of them
    (an AR(1)-like series: n / (1 + 2 L), at least 1)."""
    if n <= 0:
        return 0.0
    return float(max(1.0, n / (1.0 + 2.0 * max(0.0, correlation_steps))))


def mean_thickness_uncertainty(thickness_mm, random_sigma_mm, *, sound_speed_rel_sd: float,
                               slope_sigma_mm=None, n_eff: float | None = None) -> dict[str, Any]:
    """1-sigma error of the mean of the pings' thickness: the random parts (picking, slope) over the
    effective number of pings, the sound-speed part on the mean (it does not average out); their rss."""
    t = np.asarray(thickness_mm, float)
    ok = np.isfinite(t)
    n = int(ok.sum())
    if n == 0:
        nan = float("nan")
        return {"mean_mm": nan, "random_mm": nan, "systematic_mm": nan, "total_mm": nan, "relative_pct": nan,
                "n": 0, "n_eff": 0.0}
    n_eff = float(n if n_eff is None else min(n, max(1.0, n_eff)))
    r = np.broadcast_to(np.asarray(random_sigma_mm, float), t.shape)[ok]
    s = np.zeros(n) if slope_sigma_mm is None else np.broadcast_to(np.asarray(slope_sigma_mm, float), t.shape)[ok]
    mean = float(t[ok].mean())
    random = float(np.sqrt(np.nanmean(r ** 2 + s ** 2) / n_eff))
    systematic = sound_speed_rel_sd * mean
    total = float(np.hypot(random, systematic))
    return {"mean_mm": mean, "random_mm": random, "systematic_mm": float(systematic), "total_mm": total,
            "relative_pct": 100.0 * total / mean if mean > 0 else float("nan"), "n": n, "n_eff": n_eff}
