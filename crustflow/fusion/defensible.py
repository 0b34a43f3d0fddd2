"""The summary's estimates a resource geologist can defend (issue #16), from arrays and the thesis budget.

:func:`defensible_estimates` takes what the summary already computed (the
cruise means and sds, the linear and rss budgets, the per-transect totals)
with the transects' series, the classifier's held-out confusion matrix and the
samples, and returns the keys the summary adds:

* ``mass_t`` and ``mass_kg_m2`` with the rss uncertainty of the *same* value
  beside the linear one, and the bootstrap interval of the total;
* ``variability``: the sd column of Table 4.3 with its uncertainties;
* ``cover_corrected``, ``bootstrap``, ``total_corrected``, ``thickness_error``
  (:mod:`crustflow.fusion.intervals`);
* ``samples`` (the validation rows that can fail, :mod:`crustflow.fusion.validation`)
  and ``sample_bias``; ``samples_estimate.mass_variability``;
* ``crossings``: the per-transect totals' sum against the cruise total (a cell
  seen by two transects counts once in the cruise area).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..config import Config
from .intervals import Transect, cruise_intervals
from .validation import cruise_bias, validate_samples
from .variability import sample_mass_variability, variability_column


def _with_rss(block: dict[str, Any], rss_pct: float) -> dict[str, Any]:
    value = block.get("value", block.get("mean"))
    return {**block, "uncertainty_rss": value * rss_pct / 100.0 if value is not None and np.isfinite(value) else None}


def validation_rows(samples: dict[str, np.ndarray] | None, transects: Sequence[Transect], config: Config
                    ) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """Per-sample validation and the cruise-level bias (None without samples)."""
    if samples is None or not len(samples["sample_id"]):
        return [], None
    px = np.concatenate([t.x for t in transects]) if transects else np.empty(0)
    py = np.concatenate([t.y for t in transects]) if transects else np.empty(0)
    pt = np.concatenate([t.thickness_mm for t in transects]) if transects else np.empty(0)
    ps = np.concatenate([np.full(len(t.x), config.picking_error_mm) if t.picking_sigma_mm is None
                         else t.picking_sigma_mm for t in transects]) if transects else np.empty(0)
    rows = validate_samples(samples["sample_id"], samples["x"], samples["y"], samples["thickness_mm"], px, py, pt, ps,
                            radius_m=config.sample_radius_m, sample_sd_mm=config.sample_thickness_sd_mm,
                            min_pings=config.sample_min_pings,
                            sound_speed_rel_sd=config.sound_speed_crust_sd_m_s / config.sound_speed_crust_m_s,
                            cell_m=config.cell_size_m)
    return rows, cruise_bias(rows, level=config.sample_bias_level)


def defensible_estimates(summary: dict[str, Any], transects: Sequence[Transect],
                         confusion: Sequence[Sequence[float]] | None, samples: dict[str, np.ndarray] | None,
                         config: Config) -> dict[str, Any]:
    """The keys to merge into the summary (see the module docstring)."""
    lin, rss = summary["budget_linear"], summary["budget_rss"]
    out: dict[str, Any] = {"window_centres": config.window_centres}
    out.update(cruise_intervals(transects, summary["area_m2"]["mean"], summary["cover_pct"]["mean"], confusion, config))
    boot = out["bootstrap"]
    mass_t = _with_rss(summary["mass_t"], rss["total_t"]["relative_pct"])
    mass_t["interval_90_bootstrap"] = boot.get("interval_t")
    out["mass_t"] = mass_t
    out["mass_kg_m2"] = _with_rss(summary["mass_kg_m2"], rss["mass_kg_m2"]["relative_pct"])
    out["variability"] = variability_column(summary["cover_pct"]["sd"], summary["thickness_mm"]["sd"],
                                            summary["mass_kg_m2"]["sd"], lin)
    transect_sum = float(np.nansum([r["total_t"] for r in summary["transects"]]))
    out["crossings"] = {"transect_sum_t": transect_sum, "cruise_t": mass_t["value"],
                        "overlap_t": transect_sum - mass_t["value"],
                        "rule": "a cell seen by two transects counts once in the cruise area; each transect's "
                                "total counts all of its own cells"}
    rows, bias = validation_rows(samples, transects, config)
    if samples is not None:
        out["samples"], out["sample_bias"] = rows, bias
    estimate = summary.get("samples_estimate")
    if estimate and np.isfinite(summary["cover_pct"]["sd"] or np.nan):
        out["samples_estimate"] = {**estimate, "mass_variability": sample_mass_variability(
            estimate["thickness_sd_mm"], summary["cover_pct"]["sd"], estimate["n"], density_kg_m3=config.density_kg_m3,
            thickness_error_pct=config.thickness_error_pct, density_error_pct=config.density_error_pct)}
    return out
