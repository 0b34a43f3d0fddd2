import numpy as np
import pytest

from crustflow.config import Config
from crustflow.fusion.maps import coarse, fuse, rasterise, window_kernels
from crustflow.fusion.sigma_map import fit_variogram
from tests import naive


@pytest.mark.parametrize("weights", ["normalised", "thesis"])
def test_convolution_fusion_matches_the_neighbour_search(weights):
    rng = np.random.default_rng(0)
    nx, ny = 30, 18
    ix, iy = np.meshgrid(np.arange(nx) + 5000, np.arange(ny) - 40, indexing="ij")
    codes = rng.choice([-1, 0, 0, 0, 1, 2], size=(nx, ny))
    pick = (codes == 0) & (rng.random((nx, ny)) < 0.15)
    n = pick.sum()
    pi, pj = np.repeat(ix[pick], 2), np.repeat(iy[pick], 2)          # two picks per measured cell, unlike sigmas
    t = rng.uniform(40, 110, 2 * n)
    sigma = rng.uniform(0.5, 20.0, 2 * n)
    grid = rasterise(ix.ravel(), iy.ravel(), codes.ravel(), pi, pj, t, ping_column_mm=t * rng.uniform(1, 1.1, 2 * n),
                     ping_sigma_mm=sigma, ping_weight=1 / sigma ** 2)
    picking = ("picking",)                                          # the sigma's picking part alone
    ours = fuse(grid, Config(picking_error_shared=0.0, thickness_sigma_parts=picking), weights=weights)   # independent
    reference = naive.fuse(grid.valid, grid.crust, grid.measured_mm, weights=weights, column_mm=grid.measured_column_mm,
                           weight=grid.weight, variance_mm2=grid.variance_mm2)
    assert np.isfinite(ours["thickness_sigma_mm"][grid.crust]).mean() > 0.5
    for key in ours:
        np.testing.assert_allclose(ours[key], reference[key], rtol=1e-9, atol=1e-9, equal_nan=True, err_msg=key)
    # correlated errors (the default): the kernel sums every pair as the neighbour search does
    correlated = fuse(grid, Config(thickness_sigma_parts=picking), weights=weights)["thickness_sigma_mm"]
    exact = naive.fuse(grid.valid, grid.crust, grid.measured_mm, weights=weights, column_mm=grid.measured_column_mm,
                       weight=grid.weight, variance_mm2=grid.variance_mm2, shared=Config().picking_error_shared,
                       correlation_m=Config().picking_error_correlation_m)["thickness_sigma_mm"]
    known = np.isfinite(exact) & grid.crust
    assert known.sum() > 100 and np.array_equal(known, np.isfinite(correlated) & grid.crust)
    np.testing.assert_allclose(correlated[known], exact[known], rtol=1e-9)
    independent = ours["thickness_sigma_mm"][known]               # positive correlations: never below it
    assert (correlated[known] >= independent - 1e-9).all() and np.median(correlated[known] / independent) > 1.05
    # the whole sigma (the default): picking, interpolation from the grid's own variogram and the sound speed
    config = Config()
    variogram = fit_variogram(grid.measured_mm, grid.variance_mm2, config)
    assert variogram is not None and variogram[0] > 10.0
    whole = fuse(grid, config, weights=weights)["thickness_sigma_mm"]
    exact = naive.fuse(grid.valid, grid.crust, grid.measured_mm, weights=weights, column_mm=grid.measured_column_mm,
                       weight=grid.weight, variance_mm2=grid.variance_mm2, shared=config.picking_error_shared,
                       correlation_m=config.picking_error_correlation_m, variogram=variogram,
                       sound_speed_rel_sd=config.sound_speed_crust_sd_m_s / config.sound_speed_crust_m_s,
                       local_prior=config.variogram_local_prior)
    known = np.isfinite(exact["thickness_sigma_mm"]) & grid.crust
    assert known.sum() > 100 and np.array_equal(known, np.isfinite(whole) & grid.crust)
    np.testing.assert_allclose(whole[known], exact["thickness_sigma_mm"][known], rtol=1e-9)
    assert (whole[known] > correlated[known]).all()


def test_thesis_weights_bias_thickness_low():
    grid = rasterise(*np.indices((21, 21)).reshape(2, -1), np.zeros(441, int), [10, 12], [10, 10], [70.0, 70.0])
    normal, thesis = fuse(grid)["thickness_mm"], fuse(grid, weights="thesis")["thickness_mm"]
    assert np.nanmax(np.abs(normal[np.isfinite(normal)] - 70.0)) < 1e-9
    known = np.isfinite(thesis)
    assert known.sum() > 100 and np.all(thesis[known] < 70.0)     # every extrapolated cell is biased low


def test_window_kernels_and_coarse_maps():
    disc, cone = window_kernels(1.0, 0.1)
    assert disc.shape == (21, 21) and disc.sum() == pytest.approx(317) and cone.max() == 1.0 and cone[0, 10] == 0.0
    fine = np.arange(100.0).reshape(10, 10)
    fine[0, 0] = np.nan
    assert coarse(fine, 5)[0, 0] == pytest.approx(np.nanmean(fine[:5, :5]))


def test_thesis_weights_give_zero_where_no_measurement_is_near():
    ix, iy = np.indices((40, 5)).reshape(2, -1)
    grid = rasterise(ix, iy, np.zeros(200, int), [2], [2], [70.0])       # one measurement at one end
    normal, thesis = fuse(grid)["thickness_mm"], fuse(grid, weights="thesis")["thickness_mm"]
    far = (ix.reshape(40, 5) > 20)
    assert np.isnan(normal[far]).all()                                   # crustflow: unknown
    assert (thesis[far] == 0.0).all()                                    # eq. 3.16: 0 otherwise
    assert np.isfinite(fuse(grid, weights="thesis")["mass_kg_m2"][far]).all()


def test_crust_of_unknown_thickness_takes_its_windows_known_crust_and_a_window_of_none_has_no_mass():
    """Eq. 3.19 with unknown crust (session 10): before, a window's unknown crust left both of its sums, so a
    window of unknown crust and some sediment read 0 kg/m2 (a hard dive's tonnes came out at 40 %)."""
    config = Config()
    nx, ny = 60, 15
    ix, iy = np.indices((nx, ny)).reshape(2, -1)
    codes = np.where((iy % 5 == 0), 2, 0)                    # crust with a sediment stripe every 0.5 m: 80 % cover
    on = (ix < 15) & (iy == 7)                               # picks along the first 1.5 m only
    grid = rasterise(ix, iy, codes, ix[on], iy[on], np.full(on.sum(), 80.0))
    maps = fuse(grid, config)
    mass = maps["mass_kg_m2"].reshape(nx, ny) if maps["mass_kg_m2"].ndim == 1 else maps["mass_kg_m2"]
    cover = maps["cover_pct"]
    far = np.zeros((nx, ny), bool)
    far[40:, :] = True                                       # more than d_th from every pick: crust, none known
    assert (cover[far] > 50).all() and np.isnan(mass[far]).all()
    near = np.zeros((nx, ny), bool)
    near[:5, 5:10] = True                                    # every crust cell of these windows is known
    expected = config.density_kg_m3 * cover[near] / 100 * 0.080
    np.testing.assert_allclose(mass[near], expected, rtol=1e-9)
    edge = np.isfinite(mass) & ~near & (cover > 0)           # partly known crust: the known part's mean column
    assert edge.any() and np.allclose(mass[edge], config.density_kg_m3 * cover[edge] / 100 * 0.080, rtol=1e-9)
