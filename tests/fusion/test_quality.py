"""Pick quality in fusion (issues #14, #16): picking sigma per band, weights, drops, the window's sigma, and mass
per horizontal square metre from the vertical column (on the simulator's 0 and 12 degree flanks)."""
import numpy as np
import pytest
import xarray as xr

from crustflow.config import Config
from crustflow.errors import CrustflowError
from crustflow.fusion.estimates import transect_estimate
from crustflow.fusion.maps import fuse, fuse_cells, fuse_section, rasterise
from crustflow.fusion.quality import MAE_TO_SIGMA, picking_sigma_mm


def test_picking_sigma_follows_the_quality_bands_of_the_calibration():
    config = Config()
    plain, weak = np.asarray(config.quality_band_mae_mm), np.asarray(config.quality_band_mae_weak_mm)
    q = np.array([7.0, 15.0, 25.0, 80.0, 3.0, np.nan, 30.0])
    t = np.array([70.0] * 6 + [np.nan])
    sigma = picking_sigma_mm(q, t, config)
    expected = MAE_TO_SIGMA * plain[[0, 1, 2, 3, 0, 0]]                        # below / without quality: worst band
    np.testing.assert_allclose(sigma[:6], expected)
    assert np.isnan(sigma[6])                                                   # no thickness, no sigma
    # a pick under half its frame's median quality takes the weak picks' error of its band
    relative = np.array([0.3, 1.0, 0.45, np.nan, 0.2, 1.0, 0.1])
    mixed = picking_sigma_mm(q, t, config, relative)
    np.testing.assert_allclose(mixed[:6], MAE_TO_SIGMA * np.array([weak[0], plain[1], weak[2], plain[3], weak[0], plain[0]]))
    assert (weak > plain).all()                                                 # the calibration: weak picks err more
    other = picking_sigma_mm(q, t, Config(picker="hough"))                      # uncalibrated quality: the constant
    np.testing.assert_allclose(other[:6], 1.5)
    custom = picking_sigma_mm(q, t, Config(quality_band_edges=(0.0, 20.0), quality_band_mae_mm=(4.0, 1.0),
                                           quality_band_mae_weak_mm=(8.0, 2.0)))
    np.testing.assert_allclose(custom[:4], MAE_TO_SIGMA * np.array([4.0, 4.0, 1.0, 1.0]))


def test_config_rejects_a_calibration_that_does_not_match():
    from crustflow.errors import ConfigError

    with pytest.raises(ConfigError, match="quality_band"):
        Config.from_mapping({"quality_band_edges": [6.0, 10.0], "quality_band_mae_mm": [1.0]})
    with pytest.raises(ConfigError, match="increasing"):
        Config.from_mapping({"quality_band_edges": [10.0, 6.0], "quality_band_mae_mm": [1.0, 2.0],
                             "quality_band_mae_weak_mm": [1.0, 2.0]})
    with pytest.raises(ConfigError, match="quality_band_mae_weak_mm"):
        Config.from_mapping({"quality_band_mae_weak_mm": [1.0, 2.0]})


def _two_picks(config, bad_mm=100.0):
    """A strip of crust cells: a good 70 mm pick (30 sigma) at one cell, a bad one (7 sigma, a quarter of the
    frame's median quality) 3 cells away."""
    ix, iy = np.indices((30, 3)).reshape(2, -1)
    cells = xr.Dataset({"ix": ("cell", ix), "iy": ("cell", iy), "class_code": ("cell", np.zeros(90, np.int8)),
                        "slope_deg": ("cell", np.zeros(90))})
    hx, hy = (np.array([10, 13]) + 0.5) * 0.1, np.array([1.5, 1.5]) * 0.1
    t = np.array([70.0, bad_mm])
    pings = xr.Dataset({"hit_x": ("ping", hx), "hit_y": ("ping", hy), "thickness_mm": ("ping", t),
                        "column_mm": ("ping", t), "quality": ("ping", [30.0, 7.0]),
                        "quality_relative": ("ping", [1.0, 0.25])})
    grid, maps = fuse_cells(cells, pings, config)
    return maps["thickness_mm"][11 - grid.i0 + 0, 1 - grid.j0], maps, grid


def test_inverse_variance_weights_keep_a_bad_pick_from_the_map_and_a_threshold_drops_it():
    equal, _, _ = _two_picks(Config(fusion_quality_weights="equal"))
    weighted, maps, grid = _two_picks(Config())
    dropped, dmaps, _ = _two_picks(Config(fusion_min_quality=10.0))
    assert equal > 80.0                               # between the picks, the thesis's equal weights mix them
    config = Config()                                 # cones 0.9 and 0.8 times 1 / sigma^2 of each pick's band
    w_good, w_bad = 0.9 / config.quality_band_mae_mm[2] ** 2, 0.8 / config.quality_band_mae_weak_mm[0] ** 2
    assert weighted == pytest.approx((70 * w_good + 100 * w_bad) / (w_good + w_bad))
    assert 0 < weighted - 70.0 < 0.15 * (equal - 70.0)   # the weak pick counts ~19x less than the good one
    assert dropped == pytest.approx(70.0)
    # where the bad pick is alone (beyond d_th of the good one) it still gives a thickness, unless dropped
    alone = 22 - grid.i0, 1 - grid.j0                # 0.9 m from the bad pick, 1.2 m from the good one
    assert maps["thickness_mm"][alone] == pytest.approx(100.0) and np.isnan(dmaps["thickness_mm"][alone])


def test_the_windows_picking_sigma_is_that_of_the_weighted_mean():
    sigma = np.array([2.0, 2.0])
    grid = rasterise(np.arange(41), np.zeros(41, int), np.zeros(41, int), [20, 20], [0, 0], [70.0, 72.0],
                     ping_sigma_mm=sigma, ping_weight=1 / sigma ** 2)
    out = fuse(grid, Config(thickness_sigma_parts=("picking",)))
    assert out["thickness_mm"][20, 0] == pytest.approx(71.0)
    assert out["thickness_sigma_mm"][20, 0] == pytest.approx(2.0 / np.sqrt(2))   # two picks in one cell
    assert out["thickness_sigma_mm"][25, 0] == pytest.approx(2.0 / np.sqrt(2))   # one measured cell: its sigma
    assert np.isnan(out["thickness_sigma_mm"][35, 0])                            # beyond d_th: unknown


def test_windows_and_the_transect_carry_the_ping_sigma_and_leave_dropped_picks_out():
    config = Config(fusion_min_quality=10.0)
    ix, iy = np.indices((30, 3)).reshape(2, -1)
    cells = xr.Dataset({"ix": ("cell", ix), "iy": ("cell", iy), "class_code": ("cell", np.zeros(90, np.int8)),
                        "slope_deg": ("cell", np.zeros(90)), "along_track_m": ("cell", ix * 0.1)})
    n = 3
    pings = xr.Dataset({"hit_x": ("ping", [1.05, 1.35, 2.05]), "hit_y": ("ping", [0.15] * n),
                        "hit_z": ("ping", [-1500.0] * n), "footprint_class": ("ping", np.zeros(n, np.int8)),
                        "thickness_mm": ("ping", [70.0, 100.0, np.nan]), "column_mm": ("ping", [71.0, 101.0, np.nan]),
                        "quality": ("ping", [30.0, 7.0, np.nan])}, coords={"time": ("ping", [0.0, 0.05, 0.1])})
    fused, windows = fuse_section(cells, pings, cells, pings, config)
    assert {"ping_sigma_mm", "ping_weight", "ping_column_mm", "quality", "thickness_sigma_mm"} <= set(windows)
    plain = Config().quality_band_mae_mm                                    # no quality_relative: the plain table
    np.testing.assert_allclose(windows.ping_sigma_mm.values[:2], MAE_TO_SIGMA * np.array([plain[2], plain[0]]))
    assert windows.ping_weight.values.tolist()[1:] == [0.0, 0.0] and windows.ping_weight.values[0] > 0
    estimate = transect_estimate("D", fused, windows, 3.0, config)
    assert estimate["row"]["pings_with_thickness"] == 1                     # the dropped pick is not a measurement
    np.testing.assert_allclose(estimate["ping_sigma"], [MAE_TO_SIGMA * plain[2], np.nan, np.nan])
    assert windows.ping_sigma_calibrated.values.tolist() == [0, 0, 0]     # without quality_relative: not known
    relative = pings.assign(quality_relative=("ping", [1.1, 0.3, np.nan]))
    _, windows = fuse_section(cells, relative, cells, relative, config)
    # a plain pick's sigma is calibrated, a weak one's (under half its frame's median) is flagged as not
    assert windows.ping_sigma_calibrated.values.tolist() == [1, 0, 0]
    fused, windows = fuse_section(cells, relative, cells, relative, Config())         # both picks kept
    row = transect_estimate("D", fused, windows, 3.0, Config())["row"]
    assert row["pings_with_thickness"] == 2 and row["pings_sigma_uncalibrated"] == 1   # the summary counts it
    assert transect_estimate("D", fused, windows.drop_vars("ping_sigma_calibrated"), 3.0, Config())["row"][
        "pings_sigma_uncalibrated"] is None                                            # results from before
    _, windows = fuse_section(cells, relative, cells, relative, config.model_copy(update={"picker": "hough"}))
    assert windows.ping_sigma_calibrated.values.tolist() == [0, 0, 0]     # another picker: the constant sigma


@pytest.mark.parametrize("column_from", ["pings", "cells"])
@pytest.mark.parametrize("slope_deg", [0.0, 12.0])
def test_mass_per_horizontal_square_metre_uses_the_vertical_column(slope_deg, column_from):
    """Simulated uniform crust on a plain flank: the thickness map stays normal to the seafloor (the truth T),
    the mass is density x T / cos(slope) (a slab of normal thickness T over a horizontal m2 holds T / cos of it)."""
    from tests.acoustic.test_hard_ground import _plane_section

    pings, truth = _plane_section(slope_deg, refraction=True)
    true_mm = float(np.nanmedian(truth["thickness_mm"]))             # the scene's crust thickens with the slope
    ok = np.isfinite(pings.hit_x.values)
    ix = np.floor(pings.hit_x.values[ok] / 0.1).astype(int)
    iy = np.floor(pings.hit_y.values[ok] / 0.1).astype(int)
    gi, gj = np.meshgrid(np.arange(ix.min(), ix.max() + 1), np.arange(iy.min(), iy.max() + 1), indexing="ij")
    cells = xr.Dataset({"ix": ("cell", gi.ravel()), "iy": ("cell", gj.ravel()),
                        "class_code": ("cell", np.zeros(gi.size, np.int8)),
                        "slope_deg": ("cell", np.full(gi.size, slope_deg))})      # f1 of a plane's cells
    config = Config(column_from=column_from)
    grid, maps = fuse_cells(cells, pings, config)
    seen = np.isfinite(grid.measured_mm)
    thickness, mass = np.median(maps["thickness_mm"][seen]), np.median(maps["mass_kg_m2"][seen])
    cos = np.cos(np.radians(slope_deg))
    assert thickness == pytest.approx(true_mm, abs=0.8)                        # normal to the seafloor
    assert mass == pytest.approx(config.density_kg_m3 * true_mm / 1000 / cos, rel=0.01)
    ratio = np.median(maps["mass_kg_m2"][seen] / (config.density_kg_m3 * maps["thickness_mm"][seen] / 1000))
    assert ratio == pytest.approx(1 / cos, abs=0.005)                          # 1.022 at 12 degrees, 1 on the flat


def test_a_steep_face_without_pings_holds_its_column_when_the_cells_give_the_slope():
    ix, iy = np.indices((30, 3)).reshape(2, -1)
    slope = np.where(ix >= 15, 60.0, 0.0)                          # a 60 degree face beyond the critical angle
    cells = xr.Dataset({"ix": ("cell", ix), "iy": ("cell", iy), "class_code": ("cell", np.zeros(90, np.int8)),
                        "slope_deg": ("cell", slope)})
    pings = xr.Dataset({"hit_x": ("ping", [1.05, 1.15]), "hit_y": ("ping", [0.15, 0.15]),
                        "thickness_mm": ("ping", [70.0, 70.0]), "column_mm": ("ping", [70.0, 70.0]),
                        "quality": ("ping", [30.0, 30.0])})                # measured on the flat only
    by_cells, by_pings = (fuse_cells(cells, pings, Config(column_from=c)) for c in ("cells", "pings"))
    grid = by_cells[0]
    face = 18 - grid.i0, 1 - grid.j0                                     # 0.7 m from the pings, on the face
    assert by_cells[1]["thickness_mm"][face] == pytest.approx(70.0) == by_pings[1]["thickness_mm"][face]
    rho = Config().density_kg_m3
    assert by_pings[1]["mass_kg_m2"][face] == pytest.approx(rho * 0.070)
    gi, gj = np.indices(grid.valid.shape)
    window = np.hypot(gi - face[0], gj - face[1]) * 0.1 <= 1.0 + 1e-9
    known = window & grid.valid & np.isfinite(by_cells[1]["thickness_mm"])
    factor = np.where(gi + grid.i0 >= 15, 2.0, 1.0)                      # 1 / cos 60 = 2 on the face's cells
    assert by_cells[1]["mass_kg_m2"][face] == pytest.approx(rho * 0.070 * factor[known].mean())
    assert by_cells[1]["mass_kg_m2"][face] > 1.3 * by_pings[1]["mass_kg_m2"][face]
    with pytest.raises(CrustflowError, match="slope_deg"):                # never the flat ground in silence
        fuse_cells(cells.drop_vars("slope_deg"), pings, Config())


def test_picks_that_share_a_stack_share_their_error_in_the_sigma_map():
    """Two picks in one cell, and a 2 m line of picks: with the measured correlation of the picking errors
    (``picking_error_shared`` at short range, falling by e over ``picking_error_correlation_m``) the window's
    sigma does not shrink as 1 / sqrt(count)."""
    config = Config(thickness_sigma_parts=("picking",))
    c = config.picking_error_shared
    sigma = np.full(2, 2.0)
    cell = rasterise(np.arange(41), np.zeros(41, int), np.zeros(41, int), [20, 20], [0, 0], [70.0, 72.0],
                     ping_sigma_mm=sigma, ping_weight=1 / sigma ** 2, shared=c)
    # (1 - c) sum(a^2 s^2) + c (sum(a s))^2 with a = 1/2, s = 2
    assert np.sqrt(cell.variance_mm2[20, 0]) == pytest.approx(np.sqrt((1 - c) * 2.0 + c * 4.0))
    line = np.arange(10, 31)                                   # 21 measured cells, 0.1 m apart
    kwargs = dict(ping_sigma_mm=np.full(21, 2.0), ping_weight=np.full(21, 0.25))
    grid = rasterise(np.arange(41), np.zeros(41, int), np.zeros(41, int), line, np.zeros(21, int), np.full(21, 70.0),
                     **kwargs)
    independent = fuse(grid, config.model_copy(update={"picking_error_shared": 0.0}))["thickness_sigma_mm"][20, 0]
    correlated = fuse(grid, config)["thickness_sigma_mm"][20, 0]
    assert independent < 0.6                                   # 2 mm over ~sqrt(15) effective picks
    assert 1.3 * independent < correlated < 2.0                # shared errors: more of one pick's sigma stays
    # the correlation is that of every pair of cells in the window (the neighbour search of tests/naive.py)
    from tests import naive

    exact = naive.fuse(grid.valid, grid.crust, grid.measured_mm, weight=grid.weight, variance_mm2=grid.variance_mm2,
                       shared=c, correlation_m=config.picking_error_correlation_m)["thickness_sigma_mm"][20, 0]
    assert correlated == pytest.approx(exact)


def test_nan_mean_is_nanmean_without_its_warning():
    import warnings

    from crustflow.fusion.estimates import nan_mean

    values = np.array([1.0, np.nan, 4.0])
    assert nan_mean(values) == np.nanmean(values) == 2.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")                  # np.nanmean would warn "Mean of empty slice"
        assert np.isnan(nan_mean(np.array([np.nan, np.nan])))
        assert np.isnan(nan_mean(np.array([])))
