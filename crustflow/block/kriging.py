"""Ordinary kriging with the nugget as data error, solved with numpy on the whole data set.

The equations are gstools' ``krige.Ordinary(model, ..., exact=False, cond_err="nugget")`` (a test checks both
agree; gstools' variance adds the nugget, that of a new datum); crustflow solves them itself because gstools' compiled loop builds the weights point by point
(O(targets x data²) without BLAS: 9.5 s for 1,000 targets on 1,000 data on this machine), while one LU
factorisation and matrix products do a 40,000-cell block in about a second.

The nugget is treated as error of the data: the estimate and its variance are those of the structured
field, the smooth mean of the block cell, not of a new measurement there.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor, lu_solve
from scipy.spatial.distance import cdist

from ..errors import CrustflowError
from .variogram import VariogramModel

CHUNK = 4096


class OrdinaryKriging:
    """Kriging system of ``values`` at (``x``, ``y``) under ``model``, factorised once.

    With ``drift="linear"`` it is universal kriging with a mean linear in x and y (on a block of a
    seamount flank the depth is close to a plane, so this is kriging with depth as external drift without
    needing a bathymetry grid under the unsurveyed cells); the model is then applied to the residuals as
    fitted to the raw variogram, an approximation.
    """

    def __init__(self, model: VariogramModel, x: np.ndarray, y: np.ndarray, values: np.ndarray, *,
                 drift: str = "none"):
        ok = np.isfinite(values)
        if ok.sum() < 3:
            raise CrustflowError(f"kriging needs at least 3 data, got {int(ok.sum())}")
        self.model = model
        self.cov = model.structured().covariance
        self.xy = np.column_stack([x[ok], y[ok]])
        self.values = np.asarray(values, float)[ok]
        self._centre, self._scale = self.xy.mean(axis=0), max(float(np.ptp(self.xy)), 1.0)
        self._k = 1 if drift == "none" else 3
        n, k = len(self.values), self._k
        system = np.zeros((n + k, n + k))
        system[:n, :n] = self.cov(cdist(self.xy, self.xy)) + model.nugget * np.eye(n)
        f = self._drift(self.xy[:, 0], self.xy[:, 1])
        system[:n, n:], system[n:, :n] = f.T, f
        self._lu = lu_factor(system)
        self.c0 = float(self.cov(0.0))

    def _drift(self, tx: np.ndarray, ty: np.ndarray) -> np.ndarray:
        """(k, m) drift functions at the targets: 1, and with a linear drift the scaled x and y."""
        ones = np.ones((1, len(tx)))
        if self._k == 1:
            return ones
        return np.vstack([ones, (np.asarray(tx) - self._centre[0]) / self._scale,
                          (np.asarray(ty) - self._centre[1]) / self._scale])

    def _rhs(self, tx: np.ndarray, ty: np.ndarray) -> np.ndarray:
        n = len(self.values)
        rhs = np.empty((n + self._k, len(tx)))
        rhs[:n] = self.cov(cdist(self.xy, np.column_stack([tx, ty])))
        rhs[n:] = self._drift(tx, ty)
        return rhs

    def weights(self, tx: np.ndarray, ty: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, m) data weights and the (k, m) Lagrange multipliers for m targets."""
        rhs = self._rhs(tx, ty)
        solution = lu_solve(self._lu, rhs)
        n = len(self.values)
        return solution[:n], solution[n:]

    def predict(self, tx: np.ndarray, ty: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Estimate and kriging variance at the targets (in chunks of CHUNK)."""
        est, var = np.empty(len(tx)), np.empty(len(tx))
        for s in range(0, len(tx), CHUNK):
            part = slice(s, s + CHUNK)
            rhs = self._rhs(tx[part], ty[part])
            solution = lu_solve(self._lu, rhs)
            est[part] = solution[:len(self.values)].T @ self.values
            var[part] = self.c0 - np.einsum("ij,ij->j", solution, rhs)
        return est, np.maximum(var, 0.0)

    def total_weights(self, tx: np.ndarray, ty: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(n,) data weights ``a`` with ``a @ values`` = Σ w·estimate over the targets (one solve)."""
        rhs = np.zeros(len(self.values) + self._k)
        for s in range(0, len(tx), CHUNK):
            part = slice(s, s + CHUNK)
            rhs += self._rhs(tx[part], ty[part]) @ w[part]
        return lu_solve(self._lu, rhs)[:len(self.values)]


def leave_group_out(model: VariogramModel, x: np.ndarray, y: np.ndarray, values: np.ndarray,
                    group: np.ndarray, *, drift: str = "none") -> tuple[np.ndarray, np.ndarray]:
    """Cross-validation by group (one transect at a time): each datum predicted from the other groups' data.
    Returns the predictions and their kriging variances (NaN where a datum is NaN or too few data remain)."""
    pred, var = np.full(len(x), np.nan), np.full(len(x), np.nan)
    ok = np.isfinite(values)
    for g in np.unique(group):
        held = (group == g) & ok
        train = (group != g) & ok
        if train.sum() < 3 or not held.any():
            continue
        kriging = OrdinaryKriging(model, x[train], y[train], values[train], drift=drift)
        pred[held], var[held] = kriging.predict(x[held], y[held])
    return pred, var
