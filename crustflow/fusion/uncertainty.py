"""The uncertainty budget of the thesis (3.5, Table 4.3) and the estimate from physical samples (method.md §5)."""
from __future__ import annotations

import math
from typing import Literal

import numpy as np

from ..config import Config
from ..errors import CrustflowError

ERROR_KEYS = ("area_pct", "cover_pct", "thickness_pct", "density_pct")


def _errors(errors: dict | None, config: Config | None) -> dict[str, float]:
    config = config or Config()
    out = {"area_pct": config.area_error_pct, "cover_pct": config.cover_error_pct,
           "thickness_pct": config.thickness_error_pct, "density_pct": config.density_error_pct}
    for key, value in (errors or {}).items():
        if key not in out:
            raise CrustflowError(f"errors: unknown key {key!r}; expected some of {ERROR_KEYS}")
        if not 0 <= float(value) <= 100:
            raise CrustflowError(f"errors: {key} must be a percentage in 0-100, got {value!r}")
        out[key] = float(value)
    return out


def _combine(parts_pct: list[float], combine: str) -> float:
    if combine == "linear":
        return float(sum(parts_pct))                      # the thesis adds relative errors linearly
    if combine == "rss":
        return float(math.sqrt(sum(p * p for p in parts_pct)))
    raise CrustflowError(f"combine must be 'linear' or 'rss', got {combine!r}")


def error_budget(area_m2: float, cover_pct: float, thickness_mm: float, *, density_kg_m3: float | None = None,
                 errors: dict | None = None, combine: Literal["linear", "rss"] = "linear",
                 config: Config | None = None) -> dict[str, dict[str, float]]:
    """The rows of thesis Table 4.3 for a surveyed area: value and 1-sigma uncertainty of each.

    Mass per unit area = density x thickness x cover (the area error does not
    enter it); total mass = mass per unit area x area.  Relative errors
    (defaults: area 9.17 %, cover 10 %, thickness 6.1 %, density 1.9 %) add
    linearly, as in the thesis, or in quadrature with ``combine="rss"``.

    Returns ``{row: {"value", "uncertainty", "relative_pct", "unit"}}`` for
    area_m2, cover_pct, thickness_mm, mass_kg_m2 and total_t.
    """
    config = config or Config()
    density = config.density_kg_m3 if density_kg_m3 is None else float(density_kg_m3)
    for name, value in (("area_m2", area_m2), ("cover_pct", cover_pct), ("thickness_mm", thickness_mm), ("density_kg_m3", density)):
        if not np.isfinite(value) or value < 0:
            raise CrustflowError(f"error_budget: {name} must be a finite value >= 0, got {value!r}")
    e = _errors(errors, config)
    mass_kg_m2 = density * thickness_mm / 1000.0 * cover_pct / 100.0
    mass_pct = _combine([e["thickness_pct"], e["cover_pct"], e["density_pct"]], combine)
    total_pct = _combine([e["thickness_pct"], e["cover_pct"], e["density_pct"], e["area_pct"]], combine)
    total_t = mass_kg_m2 * area_m2 / 1000.0

    def row(value, pct, unit):
        return {"value": float(value), "uncertainty": float(value * pct / 100.0), "relative_pct": float(pct), "unit": unit}

    return {"area_m2": row(area_m2, e["area_pct"], "m2"), "cover_pct": row(cover_pct, e["cover_pct"], "%"),
            "thickness_mm": row(thickness_mm, e["thickness_pct"], "mm"),
            "mass_kg_m2": row(mass_kg_m2, mass_pct, "kg/m2"), "total_t": row(total_t, total_pct, "t"),
            "combine": combine}


def samples_needed(target_pct: float) -> int:
    """Smallest N whose statistical error 1/sqrt(N) is below ``target_pct`` (method.md §5)."""
    if target_pct <= 0:
        raise CrustflowError("samples_needed: the target error must be positive")
    n = math.ceil((100.0 / target_pct) ** 2)
    while 100.0 / math.sqrt(n) >= target_pct:
        n += 1
    while n > 1 and 100.0 / math.sqrt(n - 1) < target_pct:
        n -= 1
    return n


def sample_estimate(thickness_mm, cover_pct: float, area_m2: float, *, density_kg_m3: float | None = None,
                    errors: dict | None = None, config: Config | None = None) -> dict[str, float]:
    """The sample-based column of thesis Table 4.3.

    From N physical samples: mean and sd of thickness, each with statistical
    error 1/sqrt(N); mass per unit area = mean thickness x density x mean cover
    (the cover from the survey), error 1/sqrt(N) + cover + density; total = that
    x area, plus the area error; and the number of samples that would bring the
    statistical error below the thickness error.
    """
    config = config or Config()
    t = np.asarray(thickness_mm, float)
    t = t[np.isfinite(t)]
    if len(t) < 2:
        raise CrustflowError(f"sample_estimate: needs at least 2 finite sample thicknesses, got {len(t)}")
    density = config.density_kg_m3 if density_kg_m3 is None else float(density_kg_m3)
    e = _errors(errors, config)
    n = len(t)
    stat_pct = 100.0 / math.sqrt(n)
    mean, sd = float(t.mean()), float(t.std(ddof=1))
    mass = mean / 1000.0 * density * cover_pct / 100.0
    mass_pct = stat_pct + e["cover_pct"] + e["density_pct"]
    total = mass * area_m2 / 1000.0
    total_pct = mass_pct + e["area_pct"]
    return {"n": n, "thickness_mean_mm": mean, "thickness_mean_uncertainty_mm": mean * stat_pct / 100,
            "thickness_sd_mm": sd, "thickness_sd_uncertainty_mm": sd * stat_pct / 100, "statistical_error_pct": stat_pct,
            "mass_kg_m2": mass, "mass_uncertainty_kg_m2": mass * mass_pct / 100, "mass_relative_pct": mass_pct,
            "total_t": total, "total_uncertainty_t": total * total_pct / 100, "total_relative_pct": total_pct,
            "samples_needed": samples_needed(e["thickness_pct"])}
