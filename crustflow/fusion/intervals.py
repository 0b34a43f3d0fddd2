"""The cruise's uncertainty from the data, assembled for the summary (issue #16).

One call takes the window series and ping thicknesses of each transect (arrays,
in ping order), the mapped area and the classifier's held-out confusion matrix,
and returns the blocks the summary publishes beside the thesis's budgets:

* ``cover_corrected``: the cover corrected for the classifier, with its interval
  (:mod:`crustflow.fusion.cover`);
* ``bootstrap``: the along-track correlation of the mass series, the block
  length and the 90 % interval of the total (:mod:`crustflow.fusion.bootstrap`),
  with the sound-speed and density errors drawn in;
* ``total_corrected``: the total with the cover correction and its interval
  (the bootstrap replicates times the correction's draws);
* ``thickness_error``: the mean thickness's error from the per-ping errors
  (:mod:`crustflow.fusion.thickness_error`), the picking part shrinking with the
  effective number of pings along track.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..config import Config
from .bootstrap import along_track_m, block_bootstrap_total, block_length_m, correlation_length
from .cover import corrected_cover
from .thickness_error import effective_count, mean_thickness_uncertainty, ping_thickness_sigma_mm


@dataclass
class Transect:
    """One transect's series in ping order: window positions and values, and the pings' thicknesses."""

    x: np.ndarray
    y: np.ndarray
    mass_kg_m2: np.ndarray
    thickness_mm: np.ndarray                      # NaN where a ping has none
    picking_sigma_mm: np.ndarray | None = None    # per ping, from the acoustic stage; None: config.picking_error_mm
    smooth_pings: int = 200                        # footprints averaged over 10 s at 20 Hz: the vehicle's track

    def along_track(self) -> np.ndarray:
        return along_track_m(self.x, self.y, smooth=self.smooth_pings)


def _public(cover: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cover.items() if k != "factor_draws"}


def _thickness_error(transects: Sequence[Transect], config: Config, scale_m: float) -> dict[str, Any]:
    thickness = np.concatenate([t.thickness_mm for t in transects]) if transects else np.empty(0)
    picks = np.concatenate([np.full(len(t.thickness_mm), config.picking_error_mm) if t.picking_sigma_mm is None
                            else np.asarray(t.picking_sigma_mm, float) for t in transects]) if transects else np.empty(0)
    rel = config.sound_speed_crust_sd_m_s / config.sound_speed_crust_m_s
    per_ping = ping_thickness_sigma_mm(thickness, picks, sound_speed_rel_sd=rel)
    measured = np.isfinite(thickness)
    # independent pings: the measured track length over twice the thickness series' length scale
    length = sum(float(np.sum(np.diff(t.along_track())[np.isfinite(t.thickness_mm[1:])])) for t in transects)
    n_eff = effective_count(int(measured.sum()), 0.0) if not np.isfinite(scale_m) else max(1.0, length / (2 * scale_m))
    out = mean_thickness_uncertainty(thickness, per_ping["picking"], sound_speed_rel_sd=rel, n_eff=n_eff)
    out["ping_sigma_mm_median"] = float(np.nanmedian(per_ping["total"])) if measured.any() else float("nan")
    out["picking_from"] = "pings" if any(t.picking_sigma_mm is not None for t in transects) else "config.picking_error_mm"
    out["len_scale_m"] = scale_m
    return out


def cruise_intervals(transects: Sequence[Transect], area_m2: float, raw_cover_pct: float,
                     confusion: Sequence[Sequence[float]] | None, config: Config, *, seed: int = 0
                     ) -> dict[str, Any]:
    """The summary's data-driven uncertainty blocks (see the module docstring)."""
    s_m = [t.along_track() for t in transects]
    mass = [np.asarray(t.mass_kg_m2, float) for t in transects]
    out: dict[str, Any] = {}
    cover = None
    if confusion is not None and config.cover_correction == "confusion" and np.isfinite(raw_cover_pct):
        cover = corrected_cover(raw_cover_pct, confusion, draws=config.cover_draws, seed=seed)
        out["cover_corrected"] = _public(cover)
    else:
        out["cover_corrected"] = {"correctable": False, "note": "no held-out confusion matrix" if confusion is None
                                  else "cover_correction = 'none'" if config.cover_correction == "none"
                                  else "no cover"}
    has_mass = any(np.isfinite(m).any() for m in mass)
    corr = correlation_length(s_m, mass, step_m=config.cell_size_m)
    thick_corr = correlation_length(s_m, [t.thickness_mm for t in transects], step_m=config.cell_size_m)
    out["thickness_error"] = _thickness_error(transects, config, thick_corr["len_scale_m"])
    if not has_mass:
        out["bootstrap"] = {"note": "no window with a mass per unit area"}
        return out
    longest = max(float(s[-1]) if len(s) else 0.0 for s in s_m)
    block = block_length_m(corr, factor=config.bootstrap_block_factor, minimum_m=config.bootstrap_min_block_m,
                           longest_m=longest)
    systematic = (config.sound_speed_crust_sd_m_s / config.sound_speed_crust_m_s,
                  config.density_sd_kg_m3 / config.density_kg_m3)
    kwargs = dict(block_m=block, resamples=config.bootstrap_resamples, level=0.90, seed=seed,
                  systematic_rel_sd=systematic, len_scale_m=corr["len_scale_m"], alpha=corr.get("alpha", 1.0))
    boot = block_bootstrap_total(s_m, mass, area_m2, **kwargs)
    boot["correlation"] = {k: corr.get(k) for k in ("len_scale_m", "practical_range_m", "alpha", "sill", "nugget",
                                                    "fitted", "step_m")}
    boot["systematic_rel_sd"] = list(systematic)
    out["bootstrap"] = boot
    if cover is not None and cover["correctable"]:
        corrected = block_bootstrap_total(s_m, mass, area_m2, extra_factors=cover["factor_draws"], **kwargs)
        out["total_corrected"] = {"total_t": boot["total_t"] * cover["factor"], "interval_t": corrected["interval_t"],
                                  "sd_t": corrected["sd_t"], "factor": cover["factor"], "level": 0.90}
    return out
