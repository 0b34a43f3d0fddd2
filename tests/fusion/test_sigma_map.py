"""The thickness sigma map's parts (crustflow/fusion/sigma_map.py): the dive's variogram, and coverage of the truth
on a synthetic field sampled along a track."""
import numpy as np
import pytest

from crustflow.config import Config
from crustflow.fusion.maps import fuse, rasterise
from crustflow.fusion.sigma_map import empirical_variogram, fit_exponential, fit_variogram


def _field(nx, ny, sill, length_m, draws, seed=0):
    """Draws of a Gaussian field with the covariance sill exp(-d / length) on an (nx, ny) grid of 0.1 m cells."""
    ij = np.indices((nx, ny)).reshape(2, -1).T
    d = np.hypot(*(ij[:, None, :] - ij[None, :, :]).transpose(2, 0, 1)) * 0.1
    chol = np.linalg.cholesky(sill * np.exp(-d / length_m) + 1e-9 * np.eye(len(ij)))
    return [(chol @ np.random.default_rng([seed, k]).standard_normal(len(ij))).reshape(nx, ny) for k in range(draws)]


def test_the_variogram_of_measured_cells_is_the_field_s_less_the_picking_noise():
    sill, length_m, noise_mm = 16.0, 0.5, 2.0
    field = _field(36, 36, sill, length_m, 1)[0]
    i, j = np.indices(field.shape).reshape(2, -1)
    measured = 80.0 + field.ravel() + noise_mm * np.random.default_rng(9).standard_normal(len(i))
    table = empirical_variogram(i, j, measured, np.full(len(i), noise_mm ** 2), cell_size_m=0.1, max_lag_m=2.0)
    assert table["pairs"].min() > 1000 and 0.1 <= table["lag_m"][0] < 0.15
    fitted_sill, fitted_length = fit_exponential(table["lag_m"], table["gamma_mm2"], table["pairs"], 30)
    assert fitted_sill == pytest.approx(sill, rel=0.4) and fitted_length == pytest.approx(length_m, rel=0.5)
    # without the picking variance taken off, the noise would read as thickness changing within 0.1 m
    raw = empirical_variogram(i, j, measured, np.zeros(len(i)), cell_size_m=0.1, max_lag_m=2.0)
    assert raw["gamma_mm2"][0] - table["gamma_mm2"][0] == pytest.approx(noise_mm ** 2, rel=1e-9)
    assert fit_exponential(table["lag_m"], table["gamma_mm2"], np.zeros(20), 30) is None     # too few pairs


def test_the_sigma_map_covers_a_field_sampled_along_a_track():
    """A 6 m x 2 m strip of crust whose thickness is a Gaussian field, picked (sigma 1 mm, independent) along a
    wandering line: the fused thickness's error against the truth lies within 1 sigma of the map for about
    68 % of the cells and within 2 sigma for about 95 %, near the track and off it."""
    nx, ny = 60, 20
    config = Config(picking_error_shared=0.0, thickness_sigma_parts=("picking", "interpolation"))
    ix, iy = np.indices((nx, ny)).reshape(2, -1)
    track = np.arange(nx)
    line = np.clip(np.rint(10 + 3 * np.sin(track / 7.0)), 0, ny - 1).astype(int)
    z, distance = [], []
    for k, field in enumerate(_field(nx, ny, 9.0, 1.0, 6)):
        true = 70.0 + field
        picked = true[track, line] + np.random.default_rng([5, k]).standard_normal(nx)
        grid = rasterise(ix, iy, np.zeros(nx * ny, int), track, line, picked, ping_sigma_mm=np.ones(nx),
                         ping_weight=np.ones(nx))
        out = fuse(grid, config)
        z.append(((out["thickness_mm"] - true) / out["thickness_sigma_mm"]).ravel())
        distance.append(np.abs(iy - line[ix]).ravel())
    z, distance = np.abs(np.concatenate(z)), np.concatenate(distance)
    assert np.isfinite(z).mean() > 0.85                 # the rest lies beyond d_th of the track: unknown
    z, distance = z[np.isfinite(z)], distance[np.isfinite(z)]
    for cells in (distance <= 3, distance > 3, np.ones(len(z), bool)):
        assert 0.55 < np.mean(z[cells] <= 1) < 0.82 and np.mean(z[cells] <= 2) > 0.88
    # the picking part alone (s5's map) claims far less than the error
    alone = fuse(grid, config.model_copy(update={"thickness_sigma_parts": ("picking",)}))["thickness_sigma_mm"]
    assert np.nanmedian(alone) < 0.5 * np.nanmedian(out["thickness_sigma_mm"])


def test_the_sound_speed_part_is_the_configured_spread_and_no_variogram_leaves_the_interpolation_unknown():
    grid = rasterise(np.arange(41), np.zeros(41, int), np.zeros(41, int), [20], [0], [70.0], ping_sigma_mm=[2.0],
                     ping_weight=[0.25])
    config = Config()
    speed = fuse(grid, Config(thickness_sigma_parts=("sound_speed",)))["thickness_sigma_mm"]
    rel = config.sound_speed_crust_sd_m_s / config.sound_speed_crust_m_s
    assert speed[20, 0] == pytest.approx(70.0 * rel) and rel == pytest.approx(0.061, abs=0.001)
    both = fuse(grid, Config(thickness_sigma_parts=("picking", "sound_speed")))["thickness_sigma_mm"]
    assert both[25, 0] == pytest.approx(np.hypot(2.0, 70.0 * rel))
    assert fit_variogram(grid.measured_mm, grid.variance_mm2, config) is None        # one measured cell
    assert np.isnan(fuse(grid, config)["thickness_sigma_mm"][20, 0])                 # unknown, not small


def test_the_silent_pings_part_grows_with_the_share_of_crust_pings_without_a_thickness():
    """A line of crust cells, one pick on each of cells 10-30 and, on cells 20-30, also a ping that found no
    interface: the part is silent_share_sigma_rel x (the cone-weighted share of silent pings) x the thickness."""
    cells = np.arange(41)
    ping_cells = np.r_[np.arange(10, 31), np.arange(20, 31)]
    thickness = np.r_[np.full(21, 70.0), np.full(11, np.nan)]
    grid = rasterise(cells, np.zeros(41, int), np.zeros(41, int), ping_cells, np.zeros(len(ping_cells), int),
                     thickness, ping_sigma_mm=np.ones(len(thickness)), ping_weight=np.ones(len(thickness)))
    config = Config(thickness_sigma_parts=("silent",))
    sigma = fuse(grid, config)["thickness_sigma_mm"]
    for k in (5, 12, 20, 25, 30):                       # the share by neighbour search over the cone
        cone = np.clip(1 - np.abs(ping_cells - k) * 0.1 / 1.0, 0, None)
        share = cone[21:].sum() / cone.sum()
        assert sigma[k, 0] == pytest.approx(config.silent_share_sigma_rel * share * 70.0)
    assert sigma[5, 0] == 0.0 and sigma[30, 0] > sigma[25, 0] > sigma[20, 0] > 0
    assert fuse(grid, config.model_copy(update={"silent_share_sigma_rel": 0.0}))["thickness_sigma_mm"][25, 0] == 0.0
