"""Experimental variograms (omnidirectional, along and across the transects) and a fitted model (gstools).

The model is isotropic: it is fitted to the omnidirectional variogram, weighted by the pairs in each lag
bin. The directional variograms are shown beside it; with parallel transects the across-transect one has
pairs only at lags of the transect spacing and beyond, which is the lag range the estimate between the
transects depends on, so it is the first thing to compare with the model.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

MODELS = ("exponential", "spherical", "gaussian")
# "auto" leaves the Gaussian model out: without a nugget it makes the field so smooth that a line of data
# predicts it far away (a 40-realisation test block got a total sd of 0.7 %), a known pathology
AUTO_MODELS = ("exponential", "spherical")
MIN_PAIRS = 30          # a lag bin with fewer pairs is not shown nor fitted
ANGLE_TOL_RAD = np.pi / 8


@dataclass
class Experimental:
    """A variogram estimate: bin centres (m), semivariance, pairs per bin; ``direction_deg`` east of north is
    None for the omnidirectional one."""

    lag_m: np.ndarray
    gamma: np.ndarray
    pairs: np.ndarray
    direction_deg: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"direction_deg": self.direction_deg, "lag_m": self.lag_m.tolist(), "gamma": self.gamma.tolist(),
                "pairs": self.pairs.astype(int).tolist()}


@dataclass
class VariogramModel:
    """A fitted nugget + structured model; ``len_scale_m`` is gstools' length scale, ``range_m`` the practical
    range (95 % of the structured sill)."""

    name: str
    nugget: float
    sill: float                    # total sill (nugget included)
    len_scale_m: float
    r2: float
    rmse: float
    fits: dict[str, float] = field(default_factory=dict)   # r2 of every model tried

    def structured(self):
        """The gstools model of the structured part (no nugget): the covariance of the field being estimated."""
        return _gstools_class(self.name)(dim=2, var=max(self.sill - self.nugget, 1e-12), len_scale=self.len_scale_m)

    @property
    def range_m(self) -> float:
        h = np.linspace(0.0, 10.0, 10001)
        cor = _gstools_class(self.name)(dim=2).cor(h)
        return float(self.len_scale_m * h[np.argmax(cor <= 0.05)])

    def gamma(self, lag_m: np.ndarray) -> np.ndarray:
        lag_m = np.asarray(lag_m, float)
        return np.where(lag_m > 0, self.nugget + self.structured().variogram(lag_m), 0.0)

    def as_dict(self) -> dict[str, Any]:
        return {"model": self.name, "nugget": self.nugget, "sill": self.sill, "len_scale_m": self.len_scale_m,
                "range_m": self.range_m, "r2": self.r2, "rmse": self.rmse, "r2_by_model": self.fits}


def transect_direction_deg(x: np.ndarray, y: np.ndarray, group: np.ndarray) -> float | None:
    """Mean direction (degrees east of north, 0-180) of the groups' principal axes, weighted by their data;
    None with no group of at least 3 data."""
    sums = np.zeros(2)
    for g in np.unique(group):
        px, py = x[group == g], y[group == g]
        if len(px) < 3:
            continue
        _, _, vt = np.linalg.svd(np.column_stack([px - px.mean(), py - py.mean()]), full_matrices=False)
        angle = np.arctan2(vt[0, 0], vt[0, 1])            # east of north
        sums += len(px) * np.array([np.cos(2 * angle), np.sin(2 * angle)])   # axial mean
    if not sums.any():
        return None
    return float(np.degrees(0.5 * np.arctan2(sums[1], sums[0])) % 180.0)


def experimental(x: np.ndarray, y: np.ndarray, values: np.ndarray, bin_edges_m: np.ndarray, *,
                 direction_deg: float | None = None) -> Experimental:
    """Matheron estimate over the lag bins (gstools.vario_estimate); bins with fewer than MIN_PAIRS dropped."""
    import gstools as gs

    ok = np.isfinite(values)
    kwargs: dict[str, Any] = {}
    if direction_deg is not None:
        a = np.radians(direction_deg)
        kwargs = {"direction": [[np.sin(a), np.cos(a)]], "angles_tol": ANGLE_TOL_RAD}
    centre, gamma, pairs = gs.vario_estimate((x[ok], y[ok]), values[ok], bin_edges_m, return_counts=True, **kwargs)
    gamma, pairs = np.atleast_2d(gamma)[0], np.atleast_2d(pairs)[0]
    keep = pairs >= MIN_PAIRS
    return Experimental(np.asarray(centre)[keep], gamma[keep], pairs[keep], direction_deg)


def lag_bins(cell_m: float, max_lag_m: float, extent_m: float) -> np.ndarray:
    """Bins one cell wide from half a cell, up to ``max_lag_m`` or half the data extent, at most 40 bins."""
    top = max(min(max_lag_m, extent_m / 2), 3 * cell_m)
    step = max(cell_m, top / 40)
    return np.arange(0.5 * cell_m, top + step / 2, step)


def _gstools_class(name: str):
    import gstools as gs

    return {"exponential": gs.Exponential, "spherical": gs.Spherical, "gaussian": gs.Gaussian}[name]


def _fit_one(name: str, exp: Experimental) -> tuple[np.ndarray, float] | None:
    """(nugget, structured sill, length scale) by weighted least squares on gstools' correlation function
    (``cor(lag / len_scale)``), and the weighted r²; the length scale bounded by twice the longest lag (a
    longer range cannot be told from a trend)."""
    from scipy.optimize import least_squares

    cor = _gstools_class(name)(dim=2).cor
    lag, gamma, w = exp.lag_m, exp.gamma, np.sqrt(exp.pairs)
    lag_max, gamma_max = float(lag.max()), float(gamma.max())

    def residual(p):
        return w * (p[0] + p[1] * (1.0 - cor(lag / p[2])) - gamma)

    start = [0.1 * gamma_max, 0.9 * gamma_max, lag_max / 3]
    fit = least_squares(residual, start, bounds=([0.0, 0.0, 1e-3 * lag_max], [gamma_max, 10 * gamma_max, 2 * lag_max]))
    if not fit.success:
        return None
    mean = np.average(gamma, weights=exp.pairs)
    r2 = 1.0 - float(np.sum(fit.fun ** 2) / np.sum(exp.pairs * (gamma - mean) ** 2))
    return fit.x, r2


def fit_model(exp: Experimental, model: str = "auto") -> VariogramModel | None:
    """Nugget + structured model fitted to ``exp`` (weights: pairs per bin); with ``auto``, the model of the best
    weighted r² among :data:`AUTO_MODELS`. None when fewer than 3 lag bins have enough pairs."""
    if len(exp.lag_m) < 3 or not np.isfinite(exp.gamma).all():
        return None
    fits, best = {}, None
    for name in (AUTO_MODELS if model == "auto" else (model,)):
        result = _fit_one(name, exp)
        if result is None:
            continue
        fits[name] = result[1]
        if best is None or result[1] > best[2]:
            best = (name, result[0], result[1])
    if best is None:
        return None
    name, (nugget, var, len_scale), r2 = best
    out = VariogramModel(name, float(nugget), float(nugget + var), float(len_scale), r2, 0.0, fits)
    out.rmse = float(np.sqrt(np.average((out.gamma(exp.lag_m) - exp.gamma) ** 2, weights=exp.pairs)))
    return out
