"""Validation against physical samples that can fail (issue #16; thesis 4.4.1 asks only for the range).

Per sample, the pings with a measured thickness within ``radius_m``
(``sample_radius_m``, 1 m by default; the thesis used 10 m) are averaged per
0.1 m cell (neighbouring pings see the same crust, so a cell is one
observation) and combined with the weights ``1 - d / radius`` of the fusion's
cone. The estimate's standard error holds

* the cells' weighted spread over their effective number (Kish),
* their mean picking error over the same number,
* the crust sound-speed error, relative to the estimate (systematic);

the difference to the sample is judged with ``z = (sample - estimate) /
sqrt(se^2 + sample_sd^2)``, where ``sample_sd`` is the sample's own thickness
error. Verdicts: ``agrees`` (|z| <= 2), ``disagrees`` (|z| > 2), ``too few
pings`` (fewer than ``min_pings`` measured pings within the radius), ``too
far`` (no ping at all within the radius: listed, not used). The cruise-level
bias is the mean difference over the judged samples with a Student-t 95 %
interval. The thesis's check (the sample inside the range of the thicknesses
measured within the radius) is kept as ``inside_range``.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import CrustflowError

VERDICTS = ("agrees", "disagrees", "too few pings", "too far")
EMPTY_ROW: dict[str, Any] = {"nearest_ping_m": None, "n": 0, "cells": 0, "median_mm": None, "estimate_mm": None,
                             "se_mm": None, "n_eff": None, "difference_mm": None, "z": None, "min_mm": None,
                             "mean_mm": None, "max_mm": None, "nearest_m": None, "nearest_mm": None,
                             "inside_range": False}


def _cell_means(x, y, t, sigma, cell_m: float) -> tuple[np.ndarray, ...]:
    """Pings grouped by grid cell: cell-centre distance is computed by the caller; returns per cell the
    mean x, y, thickness and picking sigma."""
    ix, iy = np.floor(x / cell_m).astype(np.int64), np.floor(y / cell_m).astype(np.int64)
    keys, inverse = np.unique(np.column_stack([ix, iy]), axis=0, return_inverse=True)
    inverse = inverse.ravel()
    n = np.bincount(inverse).astype(float)
    mean = lambda v: np.bincount(inverse, weights=v) / n  # noqa: E731
    return mean(x), mean(y), mean(t), np.sqrt(mean(sigma * sigma)), n


def weighted_estimate(distance_m, thickness_mm, sigma_mm, radius_m: float, sound_speed_rel_sd: float
                      ) -> dict[str, float]:
    """Cone-weighted mean of cell thicknesses at distances ``distance_m`` and its standard error."""
    d, t, s = (np.asarray(v, float) for v in (distance_m, thickness_mm, sigma_mm))
    w = np.clip(1.0 - d / radius_m, 0.0, None) + 1e-9          # a cell on the rim still counts, barely
    estimate = float(np.sum(w * t) / np.sum(w))
    n_eff = float(np.sum(w) ** 2 / np.sum(w * w))
    spread2 = float(np.sum(w * (t - estimate) ** 2) / np.sum(w)) * (n_eff / (n_eff - 1) if n_eff > 1 else np.nan)
    random2 = (spread2 if np.isfinite(spread2) else 0.0) / n_eff + float(np.sum(w * s * s) / np.sum(w)) / n_eff
    systematic = sound_speed_rel_sd * estimate
    return {"estimate_mm": estimate, "se_mm": float(np.sqrt(random2 + systematic ** 2)), "n_eff": n_eff,
            "se_random_mm": float(np.sqrt(random2)), "se_systematic_mm": float(systematic)}


def validate_sample(sx: float, sy: float, st: float, ping_x, ping_y, ping_thickness_mm, ping_sigma_mm, *,
                    radius_m: float, sample_sd_mm: float, min_pings: int, sound_speed_rel_sd: float,
                    cell_m: float = 0.1) -> dict[str, Any]:
    """The verdict and figures of one sample (see the module docstring). Positions of every ping (with or
    without a thickness) decide whether the sample is near a transect at all."""
    px, py = np.asarray(ping_x, float), np.asarray(ping_y, float)
    t, sig = np.asarray(ping_thickness_mm, float), np.asarray(ping_sigma_mm, float)
    located = np.isfinite(px) & np.isfinite(py)
    d_all = np.hypot(px[located] - sx, py[located] - sy)
    row = {**EMPTY_ROW, "nearest_ping_m": float(d_all.min()) if len(d_all) else None}
    if not len(d_all) or d_all.min() > radius_m:
        return {**row, "verdict": "too far"}
    measured = located & np.isfinite(t)
    d = np.hypot(px[measured] - sx, py[measured] - sy)
    if len(d):
        k = int(np.argmin(d))
        row.update(nearest_m=float(d[k]), nearest_mm=float(t[measured][k]))
    near = d <= radius_m
    row["n"] = int(near.sum())
    if row["n"] < min_pings:
        return {**row, "verdict": "too few pings"}
    tn = t[measured][near]
    sn = np.where(np.isfinite(sig[measured][near]), sig[measured][near], 0.0)
    row.update(median_mm=float(np.median(tn)), min_mm=float(tn.min()), mean_mm=float(tn.mean()), max_mm=float(tn.max()),
               inside_range=bool(tn.min() <= st <= tn.max()))
    cx, cy, ct, cs, _ = _cell_means(px[measured][near], py[measured][near], tn, sn, cell_m)
    est = weighted_estimate(np.hypot(cx - sx, cy - sy), ct, cs, radius_m, sound_speed_rel_sd)
    z = (st - est["estimate_mm"]) / float(np.hypot(est["se_mm"], sample_sd_mm))
    row.update(cells=int(len(ct)), estimate_mm=est["estimate_mm"], se_mm=est["se_mm"], n_eff=est["n_eff"],
               difference_mm=float(st - est["estimate_mm"]), z=float(z))
    return {**row, "verdict": "agrees" if abs(z) <= 2.0 else "disagrees"}


def validate_samples(sample_id, sample_x, sample_y, sample_thickness_mm, ping_x, ping_y, ping_thickness_mm,
                     ping_sigma_mm=None, *, radius_m: float = 1.0, sample_sd_mm: float = 5.0, min_pings: int = 3,
                     sound_speed_rel_sd: float = 0.061, cell_m: float = 0.1) -> list[dict[str, Any]]:
    """One row per sample: id, position, thickness, the pings near it, estimate, se, difference, z, verdict."""
    if radius_m <= 0 or sample_sd_mm <= 0:
        raise CrustflowError(f"validate_samples: radius and sample error must be positive, got {radius_m!r}, "
                             f"{sample_sd_mm!r}")
    ping_sigma_mm = np.zeros(len(ping_x)) if ping_sigma_mm is None else ping_sigma_mm
    if not (len(ping_x) == len(ping_y) == len(ping_thickness_mm) == len(ping_sigma_mm)):
        raise CrustflowError("validate_samples: ping x, y, thickness and sigma must have one value per ping")
    rows = []
    for sid, sx, sy, st in zip(sample_id, sample_x, sample_y, sample_thickness_mm):
        base = {"sample_id": str(sid), "x": float(sx), "y": float(sy), "thickness_mm": float(st)}
        if not (np.isfinite(sx) and np.isfinite(sy) and np.isfinite(st)):
            rows.append({**base, **EMPTY_ROW, "verdict": "too far", "reason": "sample without position or thickness"})
            continue
        rows.append({**base, **validate_sample(float(sx), float(sy), float(st), ping_x, ping_y, ping_thickness_mm,
                                               ping_sigma_mm, radius_m=radius_m, sample_sd_mm=sample_sd_mm,
                                               min_pings=min_pings, sound_speed_rel_sd=sound_speed_rel_sd,
                                               cell_m=cell_m)})
    return rows


def cruise_bias(rows: list[dict[str, Any]], level: float = 0.95) -> dict[str, Any]:
    """Mean difference (sample - estimate) over the judged samples, with a Student-t interval, and the
    count of each verdict."""
    from scipy.special import stdtrit       # scipy.stats' t.ppf, without importing scipy.stats (#18)

    counts = {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS}
    diffs = np.array([r["difference_mm"] for r in rows if r["verdict"] in ("agrees", "disagrees")], float)
    out: dict[str, Any] = {"verdicts": counts, "n": int(len(diffs)), "level": level}
    if len(diffs) < 2:
        return {**out, "mean_mm": float(diffs.mean()) if len(diffs) else None, "sd_mm": None, "interval_mm": None,
                "note": f"{len(diffs)} sample(s) judged: too few for a cruise-level bias"}
    mean, sd = float(diffs.mean()), float(diffs.std(ddof=1))
    half = float(stdtrit(len(diffs) - 1, 0.5 + level / 2) * sd / np.sqrt(len(diffs)))
    return {**out, "mean_mm": mean, "sd_mm": sd, "interval_mm": [mean - half, mean + half],
            "significant": bool(abs(mean) > half)}
