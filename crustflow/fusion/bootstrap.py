"""A tonnage interval from the data: spatial block bootstrap of the window series along the transects (#16).

Neighbouring windows share most of their cells and the crust comes in patches,
so the window series of mass per unit area is strongly correlated along track
and a bootstrap of single windows would be far too narrow. The series is cut
into blocks of along-track length longer than its correlation length, and the
blocks are resampled with replacement within each transect (a stratified
moving-block bootstrap without overlap, Kunsch 1989). The correlation length
comes from the series' empirical semivariogram along track, fitted with a
stable model (gstools); its practical range (correlation down to 5 %) times
``bootstrap_block_factor`` is the block length; a range longer than a transect
makes the transect one block.

A replicate total is the pooled mean of the resampled windows times the mapped
area, as the estimate itself, times independent draws of the systematic
factors that no resampling can see (the crust sound speed for thickness, the
density); the interval is the percentile interval of the replicates.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..errors import CrustflowError


def along_track_m(x, y, *, smooth: int = 1) -> np.ndarray:
    """Cumulative along-track distance (m) of positions in ping order; a position without x/y keeps the
    distance of the previous one. ``smooth`` > 1 first takes the running mean of that many positions: the
    gimbal sweeps the footprints across the track, and their zigzag is 2-3 times longer than the track."""
    from scipy.ndimage import uniform_filter1d

    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    step = np.zeros(len(x))
    idx = np.flatnonzero(ok)
    if len(idx) > 1:
        px, py = x[idx], y[idx]
        if smooth > 1:
            px, py = uniform_filter1d(px, smooth, mode="nearest"), uniform_filter1d(py, smooth, mode="nearest")
        step[idx[1:]] = np.hypot(np.diff(px), np.diff(py))
    return np.cumsum(step)


def thin_series(s_m, values, step_m: float) -> np.ndarray:
    """Mean of the finite values in consecutive ``step_m`` bins of along-track distance (NaN where none)."""
    s_m, values = np.asarray(s_m, float), np.asarray(values, float)
    if len(s_m) == 0:
        return np.empty(0)
    b = np.floor((s_m - s_m[0]) / step_m).astype(np.int64)
    ok = np.isfinite(values)
    total = np.bincount(b[ok], weights=values[ok], minlength=b[-1] + 1)
    count = np.bincount(b[ok], minlength=b[-1] + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


def semivariogram(series: Sequence[np.ndarray], step_m: float, max_lag_m: float) -> tuple[np.ndarray, ...]:
    """Empirical semivariogram pooled over transects of regularly thinned series: lags (m), gamma, pairs.
    Pairs never span two transects."""
    lags = np.arange(1, max(2, int(max_lag_m / step_m) + 1))
    gamma, pairs = np.zeros(len(lags)), np.zeros(len(lags))
    for z in series:
        for k, h in enumerate(lags):
            if h >= len(z):
                break
            d = z[h:] - z[:-h]
            d = d[np.isfinite(d)]
            gamma[k] += 0.5 * np.sum(d * d)
            pairs[k] += len(d)
    keep = pairs > 0
    return lags[keep] * step_m, gamma[keep] / pairs[keep], pairs[keep]


def correlation_length(series_s_m: Sequence[np.ndarray], series_values: Sequence[np.ndarray], *,
                       step_m: float = 0.1, max_lag_m: float | None = None) -> dict[str, Any]:
    """Fit a stable semivariogram model (with nugget; exponential at alpha = 1, Gaussian at 2: the window
    series are 1 m averages, smooth at the origin) to the along-track series. Returns the integral scale
    (``len_scale_m``), the practical range (correlation down to 5 %), sill, nugget and the empirical points."""
    thinned = [thin_series(s, v, step_m) for s, v in zip(series_s_m, series_values)]
    longest = max((len(z) for z in thinned), default=0) * step_m
    max_lag_m = max_lag_m or max(3 * step_m, longest / 3)       # beyond a third of a transect, few pairs
    lags, gamma, pairs = semivariogram(thinned, step_m, max_lag_m)
    out: dict[str, Any] = {"step_m": step_m, "max_lag_m": float(max_lag_m), "lags_m": lags.tolist(),
                           "gamma": gamma.tolist(), "pairs": pairs.astype(int).tolist()}
    nan = float("nan")
    failed = {**out, "len_scale_m": nan, "practical_range_m": nan, "sill": nan, "nugget": nan, "fitted": False}
    if len(lags) < 3 or not np.isfinite(gamma).all() or gamma.max() <= 0:
        return failed
    import gstools as gs            # here, not above: importing it costs ~0.5 s CPU, the fit ~30 ms (#18)

    # fitted on lags and gamma scaled to at most 1: in mm² and m the optimiser crawled through ~23,000
    # evaluations (a minute per summary) to about the same model; the scales are put back afterwards
    lag_unit, gamma_unit = lags.max(), gamma.max()
    unit = gs.Stable(dim=1)
    for weights in (pairs / pairs.max(), None):          # lags with more pairs count more; unweighted if that fails
        try:
            unit.fit_variogram(lags / lag_unit, gamma / gamma_unit, nugget=True, weights=weights, max_eval=2000)
        except (RuntimeError, ValueError):
            continue
        model = gs.Stable(dim=1, var=unit.var * gamma_unit, len_scale=unit.len_scale * lag_unit,
                          nugget=unit.nugget * gamma_unit, alpha=unit.alpha)
        if np.isfinite(model.len_scale) and model.len_scale > 0:
            return {**out, "len_scale_m": float(model.integral_scale),
                    "practical_range_m": float(model.percentile_scale(0.95)), "sill": float(model.var + model.nugget),
                    "nugget": float(model.nugget), "alpha": float(model.alpha), "fitted": True}
    return failed                                        # the caller falls back to one block per transect


def block_index(s_m, block_m: float) -> np.ndarray:
    """Block number of each position: consecutive ``block_m`` pieces of along-track distance from the start."""
    s_m = np.asarray(s_m, float)
    if block_m <= 0:
        raise CrustflowError(f"block_index: block length must be positive, got {block_m!r}")
    return np.floor((s_m - (s_m[0] if len(s_m) else 0.0)) / block_m).astype(np.int64)


def _block_sums(s_m, values, block_m) -> tuple[np.ndarray, np.ndarray]:
    values = np.asarray(values, float)
    b = block_index(s_m, block_m)
    ok = np.isfinite(values)
    if not ok.any():
        return np.empty(0), np.empty(0)
    sums = np.bincount(b[ok], weights=values[ok])
    counts = np.bincount(b[ok]).astype(float)
    keep = counts > 0
    return sums[keep], counts[keep]


def block_bootstrap_total(series_s_m: Sequence[np.ndarray], series_mass_kg_m2: Sequence[np.ndarray], area_m2: float,
                          *, block_m: float, resamples: int = 2000, level: float = 0.90, seed: int = 0,
                          systematic_rel_sd: Sequence[float] = (), extra_factors: np.ndarray | None = None,
                          len_scale_m: float | None = None, alpha: float = 1.0) -> dict[str, Any]:
    """Replicates of the total mass (t) = pooled mean mass per unit area of block-resampled windows x area x
    systematic factors ~ N(1, sd) for each of ``systematic_rel_sd`` (x ``extra_factors`` drawn with
    replacement, e.g. the cover correction's draws); the percentile interval at ``level``. The resampled
    part is widened by :func:`small_sample_expansion` (``len_scale_m``: the fitted integral scale, ``alpha``
    the stable model's shape). ``interval_sampling_t`` is the interval of the widened resampled part alone,
    before the systematic factors: what the blocks say (the simulator has no systematic error to cover)."""
    if not 0 < level < 1:
        raise CrustflowError(f"block_bootstrap_total: level must be in (0, 1), got {level!r}")
    if not np.isfinite(area_m2) or area_m2 < 0:
        raise CrustflowError(f"block_bootstrap_total: area must be finite and >= 0, got {area_m2!r}")
    rng = np.random.default_rng(seed)
    blocks = [_block_sums(s, m, block_m) for s, m in zip(series_s_m, series_mass_kg_m2)]
    blocks = [(s, c) for s, c in blocks if len(s)]
    if not blocks:
        raise CrustflowError("block_bootstrap_total: no window with a mass per unit area")
    # stratified, each transect keeping its number of blocks; a transect of one block has nothing to resample,
    # so then the blocks of all transects are pooled (between-transect spread counts, the interval widens)
    stratified = all(len(sums) >= 2 for sums, _ in blocks)
    if not stratified:
        blocks = [(np.concatenate([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks]))]
    total_sum, total_count = np.zeros(resamples), np.zeros(resamples)
    for sums, counts in blocks:
        pick = rng.integers(0, len(sums), size=(resamples, len(sums)))
        total_sum += sums[pick].sum(axis=1)
        total_count += counts[pick].sum(axis=1)
    point = sum(s.sum() for s, _ in blocks) / sum(c.sum() for _, c in blocks) * area_m2 / 1000.0
    n_blocks = int(sum(len(s) for s, _ in blocks))
    transect_m = float(np.median([len(sums) for sums, _ in blocks])) * block_m if stratified else block_m
    expansion = small_sample_expansion(n_blocks, len(blocks), level, block_m=block_m, len_scale_m=len_scale_m,
                                       alpha=alpha, transect_m=transect_m)
    resampled = total_sum / total_count * area_m2 / 1000.0
    replicate = point + expansion * (resampled - point)
    tail = (1 - level) / 2 * 100
    sampling = np.percentile(np.clip(replicate, 0.0, None), [tail, 100 - tail])
    for sd in systematic_rel_sd:
        replicate = replicate * rng.normal(1.0, sd, resamples)
    if extra_factors is not None:
        factors = np.asarray(extra_factors, float)
        factors = factors[np.isfinite(factors)]
        if len(factors) == 0:
            raise CrustflowError("block_bootstrap_total: extra_factors holds no finite value")
        replicate = replicate * rng.choice(factors, size=resamples, replace=True)
    replicate = np.clip(replicate, 0.0, None)           # widened deviations must not make a negative tonnage
    return {"total_t": float(point), "median_t": float(np.median(replicate)), "sd_t": float(np.std(replicate, ddof=1)),
            "interval_t": [float(np.percentile(replicate, tail)), float(np.percentile(replicate, 100 - tail))],
            "level": level, "block_m": float(block_m), "blocks": n_blocks, "resamples": int(resamples),
            "few_blocks": n_blocks < 10, "expansion": float(expansion), "stratified": stratified,
            "resampled_sd_t": float(np.std(resampled, ddof=1)), "interval_sampling_t": [float(v) for v in sampling]}


def small_sample_expansion(n_blocks: int, strata: int, level: float, *, block_m: float,
                           len_scale_m: float | None = None, alpha: float = 1.0,
                           transect_m: float | None = None) -> float:
    """Factor on the bootstrap deviations for what a few blocks cannot show.

    * Few blocks: the bootstrap variance of a mean of B blocks in S strata is (B - S) / B of the usual
      estimate and its quantiles are normal ones; the factor ``t_{B-S} / z * sqrt(B / (B - S))`` gives the
      Student-t interval instead.
    * Cut correlation: resampled blocks lose the covariance across their ends. For a correlation rho(h)
      the variance of the mean over a length a is proportional to g(a) / a, g(a) = int_0^a (1 - h/a) rho(h) dh,
      so blocks of length b drawn independently along a transect of length L have (g(b) / b) / (g(L) / L)
      of the true variance of its mean; the deviations are scaled by ``sqrt(g(L) / g(b))``, integrated
      from the fitted stable model rho(h) = exp(-(h / l0)^alpha) (l0 from the integral scale ``len_scale_m``).
    Both are 1 for many long blocks. These corrections are crustflow's; a plain percentile interval of
    the blocks undercovers on short transects (measured in ``tests/fusion/test_bootstrap.py``).
    """
    # scipy.special's quantiles are what scipy.stats' t.ppf and norm.ppf compute (to the bit, tested), without
    # importing scipy.stats (~0.7 s CPU per run of the summary, #18)
    from scipy.special import ndtri, stdtrit

    df = max(1, n_blocks - strata)
    q = 0.5 + level / 2
    factor = float(stdtrit(df, q) / ndtri(q) * np.sqrt(n_blocks / df))
    return factor * cut_correlation_factor(block_m, transect_m or block_m, len_scale_m, alpha)


def cut_correlation_factor(block_m: float, transect_m: float, len_scale_m: float | None, alpha: float = 1.0) -> float:
    """``sqrt(g(L) / g(b))`` of :func:`small_sample_expansion` (1 without a fitted scale or for L <= b).

    Until s3 this factor was ``1 / sqrt(1 - l / b)`` (the exponential model's, with l / b capped at 1/2).
    The window series are 1 m averages, smooth at the origin (alpha near 2), and for such a series that
    formula overstates the lost covariance: at b = the practical range it gave 1.41 where the fitted
    model's integral gives about 1.2."""
    from scipy.special import gamma

    if len_scale_m is None or not np.isfinite(len_scale_m) or len_scale_m <= 0 or transect_m <= block_m:
        return 1.0
    a = float(np.clip(alpha if np.isfinite(alpha) else 1.0, 0.1, 2.0))
    l0 = len_scale_m / gamma(1.0 + 1.0 / a)          # stable model: integral scale = l0 Gamma(1 + 1/alpha)

    def g(length: float) -> float:
        h = np.linspace(0.0, length, 4001)
        return float(np.trapezoid((1.0 - h / length) * np.exp(-(h / l0) ** a), h))

    return float(np.sqrt(g(transect_m) / g(block_m)))


def block_length_m(correlation: dict[str, Any], *, factor: float, minimum_m: float, longest_m: float) -> float:
    """``factor`` x the practical range, at least ``minimum_m``; the longest transect when no fit."""
    rng_m = correlation.get("practical_range_m", float("nan"))
    if not np.isfinite(rng_m):
        return float(max(minimum_m, longest_m))
    return float(max(minimum_m, factor * rng_m))
