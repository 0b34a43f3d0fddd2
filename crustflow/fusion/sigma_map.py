"""The 1-sigma error of the fused thickness map, cell by cell (issues #14, #16; beyond the thesis).

The fused thickness of a crust cell k is a weighted mean of the measured cells a in its window,
``T_k^ = sum_a alpha_a m_a`` (``alpha`` the normalised cone x quality weights, :mod:`crustflow.fusion.maps`),
and its error against the cell's true thickness ``T_k`` has four parts, whose variances add
(``Config.thickness_sigma_parts`` says which the map holds; all four by default):

* **picking**: ``sum_ab alpha_a alpha_b s_a s_b rho_ab``, the measured cells' picking sigmas ``s`` (from the
  picks' calibrated quality) with their correlation ``rho_ab = picking_error_shared x exp(-d_ab / l)``;
* **interpolation**: the true thickness changes across the window, so the mean of the measured cells is not
  the thickness at k. For a field with semivariogram ``gamma`` the variance of ``sum_a alpha_a (T_a - T_k)``
  is ``2 sum_a alpha_a gamma(d_ak) - sum_ab alpha_a alpha_b gamma(d_ab)`` (the estimation variance of a
  weighted mean with weights summing to 1, as in ordinary kriging). ``gamma`` is the ground's own, fitted on one grid
  (in the stage, the section's batch: README "interpolation"): the semivariogram of the measured cells' thicknesses less what their picking errors add to it
  (:func:`fit_variogram`), fitted as ``sill x (1 - exp(-d / L))``;
* **sound speed**: the thickness comes from the travel time at one crust sound speed
  (``sound_speed_crust_m_s``), whose spread the config records (``sound_speed_crust_sd_m_s``, the thesis's
  6.1 %, 1 sigma), so ``(sd / v x T_k^)^2``. It is one error for all cells a calibration covers (a bias the
  dive's cells share, not a scatter between them): it does not shrink when cells are averaged, and the
  cruise's mean thickness and tonnes carry it as a systematic term (:mod:`crustflow.fusion.thickness_error`);
* **silent pings**: ``(silent_share_sigma_rel x f x T_k^)^2``, ``f`` the cone-weighted share of the window's
  crust pings that gave no thickness. Where the picker is silent around a cell its neighbours' picks are
  biased (on simulator truth: low where a few are silent, the missed crust being the thicker; high where
  nearly all are). An empirical widening, fitted on simulator seeds 11-13 (``benchmarks/eval_sigma_map.py``).

The map therefore claims the error against the true thickness at the reference sound speed;
``benchmarks/eval_sigma_map.py`` measures it against the truth with and without the sound-speed part.
With the thesis's weights (eq. 3.16 as printed, which do not sum to 1) the interpolation part is that of
the same cone normalised: the thesis estimator's own bias is not in it.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ..config import Config

SIGMA_PARTS = ("picking", "interpolation", "sound_speed", "silent")


def _conv(values: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    return ndimage.convolve(values.astype(float), kernel, mode="constant", cval=0.0)


def empirical_variogram(i, j, thickness_mm, variance_mm2, *, cell_size_m: float, max_lag_m: float,
                        correlation: tuple[float, float] = (0.0, 1.0)) -> dict[str, np.ndarray]:
    """The semivariogram of the true thickness from measured cells at grid indices (i, j), in bins one cell
    wide up to ``max_lag_m``: half the mean squared difference of two cells' thicknesses less what their
    picking errors add, ``(s_a^2 + s_b^2 - 2 rho(d) s_a s_b) / 2`` (``correlation`` = (shared, length m) of
    :mod:`crustflow.fusion.maps`). Returns the bins' mean lag (m), gamma (mm^2) and pair counts."""
    t, var = np.asarray(thickness_mm, float), np.asarray(variance_mm2, float)
    xy = np.column_stack([i, j]).astype(float)
    n_bins = int(np.ceil(max_lag_m / cell_size_m))
    empty = {"lag_m": np.full(n_bins, np.nan), "gamma_mm2": np.full(n_bins, np.nan), "pairs": np.zeros(n_bins, int)}
    if len(t) < 2:
        return empty
    pairs = cKDTree(xy).query_pairs(max_lag_m / cell_size_m + 1e-9, output_type="ndarray")
    if len(pairs) == 0:
        return empty
    a, b = pairs[:, 0], pairs[:, 1]
    d_m = np.hypot(*(xy[a] - xy[b]).T) * cell_size_m
    shared, length_m = correlation
    picking = var[a] + var[b] - 2 * shared * np.exp(-d_m / length_m) * np.sqrt(var[a] * var[b])
    half = 0.5 * ((t[a] - t[b]) ** 2 - picking)
    k = np.clip(np.rint(d_m / cell_size_m).astype(int) - 1, 0, n_bins - 1)
    count = np.bincount(k, minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"lag_m": np.bincount(k, d_m, n_bins) / count, "gamma_mm2": np.bincount(k, half, n_bins) / count,
                "pairs": count}


def fit_exponential(lag_m, gamma_mm2, pairs, min_pairs: int) -> tuple[float, float] | None:
    """(sill mm^2, length m) of ``sill x (1 - exp(-d / length))`` fitted to the bins with at least
    ``min_pairs`` pairs (least squares weighted by the pairs; a grid over the length, the sill in closed
    form, at least 0); None when no bin has that many."""
    use = (np.asarray(pairs) >= min_pairs) & np.isfinite(gamma_mm2)
    if not use.any():
        return None
    d, g, n = np.asarray(lag_m)[use], np.asarray(gamma_mm2)[use], np.asarray(pairs)[use].astype(float)
    best = (np.inf, 0.0, 1.0)
    for length in np.geomspace(0.05, 100.0, 160):
        f = 1.0 - np.exp(-d / length)
        sill = max(0.0, float(np.sum(n * f * g) / np.sum(n * f * f)))
        best = min(best, (float(np.sum(n * (g - sill * f) ** 2)), sill, float(length)))
    return best[1], best[2]


def fit_variogram(measured_mm: np.ndarray, variance_mm2: np.ndarray, config: Config) -> tuple[float, float] | None:
    """The thickness semivariogram (sill mm^2, length m) of the measured cells of a grid (both
    (nx, ny); NaN where unmeasured or the variance is unknown), over lags up to twice d_th (the pairs a
    window holds); None when too few pairs (``variogram_min_pairs`` in every bin)."""
    ok = np.isfinite(measured_mm) & np.isfinite(variance_mm2)
    i, j = np.nonzero(ok)
    table = empirical_variogram(i, j, measured_mm[ok], variance_mm2[ok], cell_size_m=config.cell_size_m,
                                max_lag_m=2 * config.window_of_influence_m,
                                correlation=(config.picking_error_shared, config.picking_error_correlation_m))
    return fit_exponential(table["lag_m"], table["gamma_mm2"], table["pairs"], config.variogram_min_pairs)


def _offset_tables(r: int, config: Config, variogram: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """rho and gamma over cell offsets up to 2 r (the pairs of one window)."""
    offset = np.arange(-2 * r, 2 * r + 1)
    d_m = np.hypot(offset[:, None], offset[None, :]) * config.cell_size_m
    rho = config.picking_error_shared * np.exp(-d_m / config.picking_error_correlation_m)
    rho[2 * r, 2 * r] = 1.0
    sill, length_m = variogram if variogram is not None else (0.0, 1.0)
    return rho, sill * (1.0 - np.exp(-d_m / length_m))


def variance_parts(measured_mm: np.ndarray, variance_mm2: np.ndarray, weight: np.ndarray, crust: np.ndarray,
                   thickness_mm: np.ndarray, config: Config, weights: str, disc: np.ndarray, cone: np.ndarray,
                   variogram: tuple[float, float] | None, pings: np.ndarray | None = None,
                   silent_pings: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per crust cell the variance (mm^2) of each part of the fused thickness's error (module doc; NaN where
    no measured cell is near, or the part is unknown: a measured cell's picking variance, or no
    ``variogram``); 0 off the crust. ``weight`` is the measured cells' quality weight (``"normalised"``);
    ``pings`` and ``silent_pings`` count the pings over each crust cell and those without a thickness (None:
    none). One kernel pass (:func:`crustflow.fusion._kernels.window_sums`) gives every sum over the windows."""
    from ._kernels import N_SUMS, window_sums

    measured = np.isfinite(measured_mm)
    v = np.where(measured, weight if weights == "normalised" else 1.0, 0.0)
    s2 = np.where(measured, variance_mm2, 0.0)
    rho, gamma = _offset_tables(cone.shape[0] // 2, config, variogram)
    sums = np.empty((N_SUMS, *v.shape))
    counts = [np.zeros(v.shape) if c is None else np.ascontiguousarray(c, float) for c in (pings, silent_pings)]
    window_sums(np.ascontiguousarray(v * np.sqrt(s2)), np.ascontiguousarray(v), np.where(measured, measured_mm, 0.0),
                np.ascontiguousarray(s2), *counts, np.ascontiguousarray(cone, float), rho, gamma,
                np.ascontiguousarray(crust, bool), sums)
    pair_rho, pair_gamma, den_v = sums[0], sums[1], sums[2]
    den_u = den_v if weights == "normalised" else _conv(measured, disc) * crust   # eq. 3.16 as printed: the count
    with np.errstate(invalid="ignore", divide="ignore"):
        picking, model = pair_rho / den_v ** 2, pair_gamma / den_v ** 2        # with the weights normalised
        interpolation = np.maximum(2 * sums[3] / den_v - model, 0.0) * local_scale(sums, picking, model,
                                                                                    config.variogram_local_prior)
        if variogram is None:
            interpolation = np.full(v.shape, np.nan)
        rel_sd = config.sound_speed_crust_sd_m_s / config.sound_speed_crust_m_s
        silent_share = np.where(sums[8] > 0, sums[9] / sums[8], 0.0)
        parts = {"picking": pair_rho / den_u ** 2, "interpolation": interpolation,
                 "sound_speed": (rel_sd * thickness_mm) ** 2,
                 "silent": (config.silent_share_sigma_rel * silent_share * thickness_mm) ** 2}
    near = crust & (den_u > 0)
    return {name: np.where(near, p, np.where(crust, np.nan, 0.0)) for name, p in parts.items()}


def local_scale(sums: np.ndarray, picking_mm2: np.ndarray, model_mm2: np.ndarray, prior: float) -> np.ndarray:
    """How much more (or less) the thickness varies in each window than the grid's variogram says: the
    weighted spread of the window's measured thicknesses, ``sum_a alpha_a m_a^2 - (sum_a alpha_a m_a)^2``
    (= ``sum_ab alpha_a alpha_b (m_a - m_b)^2 / 2``), less what their picking errors give it
    (``sum_a alpha_a s_a^2 - picking_mm2``), over what the variogram gives it (``model_mm2``,
    ``sum_ab alpha_a alpha_b gamma_ab``); shrunk towards 1 as ``(n lambda + prior) / (n + prior)`` with n the
    window's effective number of measured cells (1 / sum alpha^2), ``prior`` = ``Config.variogram_local_prior``
    (1 where the window holds one measured cell). ``sums`` are :func:`crustflow.fusion._kernels.window_sums`'."""
    if not np.isfinite(prior):
        return np.ones(sums.shape[1:])
    den = sums[2]
    mean = sums[4] / den
    spread = sums[5] / den - mean ** 2
    from_picks = sums[6] / den - picking_mm2
    observed = np.where(model_mm2 > 0, np.maximum(spread - from_picks, 0.0) / model_mm2, 1.0)
    n = den ** 2 / sums[7]
    return (n * observed + prior) / (n + prior)


def thickness_sigma_mm(parts: dict[str, np.ndarray], config: Config) -> np.ndarray:
    """The map's 1 sigma: the root of the sum of the variances of ``Config.thickness_sigma_parts``."""
    return np.sqrt(sum(parts[name] for name in config.thickness_sigma_parts))
