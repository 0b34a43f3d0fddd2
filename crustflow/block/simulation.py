"""Conditional Gaussian simulation of the block by kriging of residuals, and the distribution of its tonnes.

Unconditional fields of the structured covariance come from circulant embedding on the block grid (an exact
stationary Gaussian field from one FFT per two realisations; gstools' randomisation method took 3.3 s per
40,000-cell realisation here, 200 of them eleven minutes). Each is conditioned to the data by ordinary
kriging of its residuals at the data cells (with the nugget added there as data error, as in the kriging):
``Z = Z*_ok + S - S*_ok``. Its mean over realisations is the kriged map and its variance the kriging
variance (tested). The Gaussian model knows no bound: a realisation may hold cells below 0 kg/m². They are
kept, because setting them to 0 biases every total upwards (by 4 % on a simulated block, where the truth
then fell below P10); their share is reported, and a warning says when it is large.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import fft

from .kriging import CHUNK, OrdinaryKriging
from .support import BlockGrid


@dataclass
class Totals:
    """Per realisation: the block total and the totals of each class (tonnes), and the share of cell values below 0."""

    total_t: np.ndarray                 # (realisation,)
    by_class_t: np.ndarray              # (realisation, class)
    negative_cell_pct: float
    negative_eigen_pct: float


def circulant_fields(model, nx: int, ny: int, cell_m: float, count: int, rng: np.random.Generator,
                     ) -> tuple[np.ndarray, float]:
    """``count`` unconditional (nx, ny) fields of the gstools ``model`` (float32), and the share (%) of the
    embedding's spectrum that was negative and set to 0 (0 for the exponential and spherical models)."""
    reach = int(np.ceil(2 * getattr(model, "len_scale", 0.0) / cell_m))
    mx, my = fft.next_fast_len(2 * nx + reach), fft.next_fast_len(2 * ny + reach)
    dx = np.minimum(np.arange(mx), mx - np.arange(mx)) * cell_m
    dy = np.minimum(np.arange(my), my - np.arange(my)) * cell_m
    cov = model.covariance(np.hypot(dx[:, None], dy[None, :]))
    spectrum = fft.fft2(cov).real
    negative = float(-spectrum[spectrum < 0].sum() / np.abs(spectrum).sum() * 100)
    amplitude = np.sqrt(np.maximum(spectrum, 0.0) / (mx * my))
    fields = np.empty((count, nx, ny), np.float32)
    for k in range(0, count, 2):
        noise = rng.standard_normal((mx, my)) + 1j * rng.standard_normal((mx, my))
        field = fft.fft2(amplitude * noise)
        fields[k] = field.real[:nx, :ny]
        if k + 1 < count:
            fields[k + 1] = field.imag[:nx, :ny]
    return fields, negative


def _data_cells(kriging: OrdinaryKriging, grid: BlockGrid) -> tuple[np.ndarray, np.ndarray]:
    i, j = grid.index(kriging.xy[:, 0], kriging.xy[:, 1])
    nx, ny = grid.shape
    if (i < 0).any() or (j < 0).any() or (i >= nx).any() or (j >= ny).any():
        raise ValueError("every datum must lie on the simulation grid (block_grid(..., extra_xy=data))")
    return i, j


def conditional_chunks(kriging: OrdinaryKriging, grid: BlockGrid, cells: tuple[np.ndarray, np.ndarray], count: int,
                       seed: int):
    """Yield (slice into ``cells``, (m, count) conditional values) chunk by chunk, for grid cells ``cells``
    (index arrays), with the spectrum's negative share as the generator's ``negative_eigen_pct`` attribute."""
    rng = np.random.default_rng(seed)
    nx, ny = grid.shape
    fields, negative = circulant_fields(kriging.model.structured(), nx, ny, grid.cell_m, count, rng)
    di, dj = _data_cells(kriging, grid)
    # the simulated data carry the nugget as error, like the real ones
    residual_data = (fields[:, di, dj].T.astype(float)
                     + rng.normal(0.0, np.sqrt(kriging.model.nugget), (len(di), count)))
    ci, cj = cells
    yield negative
    for s in range(0, len(ci), CHUNK):
        part = slice(s, s + CHUNK)
        tx, ty = grid.x[ci[part]], grid.y[cj[part]]
        weights, _ = kriging.weights(tx, ty)
        estimate = weights.T @ kriging.values
        sim = fields[:, ci[part], cj[part]].T.astype(float)
        yield part, estimate[:, None] + sim - weights.T @ residual_data


def simulate_totals(kriging: OrdinaryKriging, grid: BlockGrid, classes: np.ndarray, count: int, seed: int, *,
                    n_classes: int = 3, nugget_in_cells: bool = True) -> Totals:
    """Block totals (t) of ``count`` conditional realisations of mass per unit area (kg/m²) over the cells
    inside the polygon (weighted by their share inside), in total and per class code ``classes`` (nx, ny).

    With ``nugget_in_cells`` each cell also gets independent noise of the nugget's variance: the nugget of
    block data is mostly real variability between neighbouring cells (the patches have sharp edges), which
    a transect's strip samples only in part; without it, the spread of the total counts the smooth field only.
    """
    ci, cj = np.nonzero(grid.inside)
    area_m2 = grid.fraction[ci, cj] * grid.cell_m ** 2
    codes = classes[ci, cj]
    total = np.zeros(count)
    by_class = np.zeros((count, n_classes))
    negative = 0
    chunks = conditional_chunks(kriging, grid, (ci, cj), count, seed)
    negative_eigen = next(chunks)
    noise = np.random.default_rng([seed, 1])
    for part, values in chunks:
        if nugget_in_cells:
            values = values + noise.normal(0.0, np.sqrt(kriging.model.nugget), values.shape)
        negative += int((values < 0).sum())
        tonnes = values * area_m2[part, None] / 1000.0
        total += tonnes.sum(axis=0)
        for c in range(n_classes):
            by_class[:, c] += tonnes[codes[part] == c].sum(axis=0)
    return Totals(total, by_class, 100.0 * negative / max(1, len(ci) * count), negative_eigen)


def distribution(totals_t: np.ndarray) -> dict[str, float]:
    """P10 / P50 / P90, mean and sd of the realisations' totals."""
    p10, p50, p90 = np.percentile(totals_t, [10, 50, 90])
    return {"p10_t": float(p10), "p50_t": float(p50), "p90_t": float(p90), "mean_t": float(np.mean(totals_t)),
            "sd_t": float(np.std(totals_t, ddof=1)), "realisations": int(len(totals_t))}


def with_relative_error(totals_t: np.ndarray, relative_pct: float, seed: int) -> np.ndarray:
    """The realisations' totals each scaled by (1 + e), e ~ N(0, relative_pct / 100): an error common to the
    whole block, such as the survey's cover, thickness and density errors (the mass budget of ``summary.json``),
    which the geostatistics cannot see because every datum carries it."""
    e = np.random.default_rng([seed, 2]).normal(0.0, relative_pct / 100.0, len(totals_t))
    return totals_t * (1.0 + e)
