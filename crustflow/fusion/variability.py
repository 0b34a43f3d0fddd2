"""The "variability" columns of thesis Table 4.3 with their uncertainties (issue #16).

The thesis gives each variability (the 1-sigma spread over window positions,
or over samples) an uncertainty, "the error in measurements on the mean and
variability values": the spread carries the same relative error as its mean
(cover 39.0 +- 3.90 at 10 %, thickness 18.7 +- 1.14 at 6.1 %, mass per unit area
59.7 +- 10.7 at 18 %). For the samples, the mass variability is the spread of
thickness times the density times the spread of cover (29.5 mm x 1920 kg/m3 x
39.0 % = 22.1 kg/m2) with the samples' statistical error plus the thickness and
density errors (37.8 + 6.1 + 1.9 = 45.8 %, +-10.1): this is the combination that
reproduces the printed 22.1 +- 10.1, and it is what crustflow computes.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import CrustflowError


def variability_column(cover_sd_pct: float, thickness_sd_mm: float, mass_sd_kg_m2: float,
                       budget: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """Each spread with its uncertainty: the spread times the relative error of its row of ``budget``
    (an :func:`~crustflow.fusion.uncertainty.error_budget` result)."""
    out = {}
    for name, sd in (("cover_pct", cover_sd_pct), ("thickness_mm", thickness_sd_mm), ("mass_kg_m2", mass_sd_kg_m2)):
        pct = budget[name]["relative_pct"]
        value = float(sd) if sd is not None else float("nan")
        out[name] = {"sd": value, "uncertainty": value * pct / 100.0, "relative_pct": float(pct)}
    return out


def sample_mass_variability(thickness_sd_mm: float, cover_sd_pct: float, n_samples: int, *, density_kg_m3: float,
                            thickness_error_pct: float, density_error_pct: float) -> dict[str, Any]:
    """The samples' mass-per-unit-area variability (kg/m2) and its uncertainty, as thesis Table 4.3."""
    if n_samples < 2:
        raise CrustflowError(f"sample_mass_variability: needs at least 2 samples, got {n_samples}")
    for name, v in (("thickness sd", thickness_sd_mm), ("cover sd", cover_sd_pct)):
        if not np.isfinite(v) or v < 0:
            raise CrustflowError(f"sample_mass_variability: {name} must be finite and >= 0, got {v!r}")
    value = thickness_sd_mm / 1000.0 * density_kg_m3 * cover_sd_pct / 100.0
    pct = 100.0 / math.sqrt(n_samples) + thickness_error_pct + density_error_pct
    return {"value_kg_m2": float(value), "uncertainty_kg_m2": float(value * pct / 100.0), "relative_pct": float(pct)}
