"""Issue 14: pose faults per ping, terrain footprints, refraction at the seafloor, despiking, the hard scenario."""
import numpy as np
import pytest

from crustflow.acoustic import _kernels, footprint
from crustflow.acoustic.pose import check_pose
from crustflow.stages.acoustic import dive_acoustic
from crustflow.acoustic.thickness import Pose, section_thickness
from crustflow.config import Config
from crustflow.stages.ingest import ingest
from crustflow.io.meta import read_dive_toml
from crustflow.io.pings import default_pulse, read_pings
from crustflow.store import CruiseStore
from crustflow.io.writers import write_pings_nc
from crustflow.simulate import Acoustics, Scene, simulate_cruise, simulate_pings, simulate_points
from crustflow.simulate.cruise import LEVER_ARM_M, WATER_M_S
from crustflow.simulate.truth import read_truth_table, truth_classifier
from crustflow.simulate.vehicle import plan_track
from tests import naive


def test_gimbal_just_past_its_stop_is_clipped_and_beyond_is_a_bad_pose():
    roll = np.array([0.0, 15.3, -15.5, 15.6, np.nan, -14.0])
    pitch = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 46.0])
    checked = check_pose(roll, pitch, (15.0, 45.0), tolerance_deg=0.5)
    assert checked.pose_clipped.tolist() == [False, True, True, False, False, False]
    assert checked.bad_pose.tolist() == [False, False, False, True, True, True]
    assert checked.gimbal_roll_deg[1] == 15.0 and checked.gimbal_roll_deg[2] == -15.0
    assert np.isnan(checked.gimbal_roll_deg[3]) and checked.gimbal_roll_deg[0] == 0.0


def test_attitude_that_is_not_finite_makes_a_bad_pose():
    checked = check_pose(np.zeros(3), np.zeros(3), (15.0, 45.0), tolerance_deg=0.5,
                         attitude_deg={"roll": np.array([1.0, np.nan, 2.0]), "heading": np.array([0.0, 1.0, np.inf])})
    assert checked.bad_pose.tolist() == [False, True, True]


def test_gimbal_range_comes_from_the_dive_toml(tmp_path):
    path = tmp_path / "dive.toml"
    path.write_text('[dive]\nid = "D1"\ncruise = "C1"\nkind = "auv"\ncrs = "EPSG:32654"\n\n'
                    '[probe]\nlever_arm_m = [0.4, 0.0, 0.35]\ngimbal_roll_range_deg = 20.0\n')
    meta = read_dive_toml(path)
    assert meta.gimbal_range_deg == (20.0, 45.0)
    path.write_text(path.read_text().replace("20.0", "-3"))
    with pytest.raises(Exception, match="gimbal_roll_range_deg"):
        read_dive_toml(path)


@pytest.fixture(scope="module")
def faulty_dive(tmp_path_factory):
    """A 1-minute decimated dive whose ping file has one gimbal reading far past its stop and one just past it."""
    root = tmp_path_factory.mktemp("pose")
    cruise = simulate_cruise(root / "in", "PF", dives=1, minutes=1, seed=3, decimate=32)
    path = next((cruise / "PF-D01" / "pings").glob("*.nc"))
    pings = read_pings(path)
    pings.gimbal_roll[100] = -17.5            # beyond the stop by more than the tolerance
    pings.gimbal_roll[200] = np.float32(np.sign(pings.gimbal_roll[200]) * 15.3)   # a gimbal at its stop, read past it
    write_pings_nc(path, pings, compression=None)
    ingest(cruise, root / "PF.zarr")
    return CruiseStore(root / "PF.zarr"), truth_classifier(root / "in" / "PF-truth", "PF-D01"), len(pings)


def test_a_ping_file_with_one_out_of_range_gimbal_keeps_all_its_other_pings(faulty_dive):
    store, classes, n = faulty_dive
    assert store.pings("PF-D01").sizes["ping"] == n                    # the file is not quarantined
    result = dive_acoustic(store, "PF-D01", classes)
    assert result.sizes["ping"] == n
    assert np.flatnonzero(result.bad_pose.values).tolist() == [100]
    assert result.pose_clipped.values[200]
    assert np.isnan(result.hit_x.values[100]) and np.isnan(result.thickness_mm.values[100])
    assert result.no_thickness_reason.values[100] == 3
    others = np.ones(n, bool)
    others[100] = False
    usable = others & ~result.dropped.values
    assert np.isfinite(result.hit_x.values[usable]).all()               # every other ping keeps its footprint
    assert np.isfinite(result.thickness_mm.values[usable & (result.footprint_class.values == 0)]).mean() > 0.8


def test_beam_meets_a_tilted_plane_where_geometry_says():
    slope = np.tan(np.radians(12.0))
    x, y = np.meshgrid(np.arange(-1, 1, 0.004), np.arange(-1, 1, 0.004), indexing="ij")
    z = -1500.0 + slope * x.ravel()
    terrain = footprint.terrain_from_points(x.ravel() + 500000.0, y.ravel(), z, 0.1)
    probe = np.array([[500000.0, 0.0, -1498.5], [500000.3, 0.2, -1498.4]])
    beam = np.array([[0.0, 0.0, -1.0], [np.sin(0.2), 0.0, -np.cos(0.2)]])
    hit = footprint.beam_terrain_hit(probe, beam, terrain)
    expected_z = -1500.0 + slope * (hit[:, 0] - 500000.0)
    np.testing.assert_allclose(hit[:, 2], expected_z, atol=2e-3)
    np.testing.assert_allclose(np.cross(hit - probe, beam), 0.0, atol=1e-6)        # on the beam
    normal = footprint.seafloor_normal(terrain, hit[:, 0], hit[:, 1])
    np.testing.assert_allclose(np.degrees(np.arccos(normal[:, 2])), 12.0, atol=0.2)   # cells hold 24-26 points
    assert np.isnan(footprint.beam_terrain_hit(probe, np.array([[0.0, 0.0, 1.0]] * 2), terrain)).all()   # looking up


def test_snell_refraction_and_columns():
    normal = np.array([[0.0, 0.0, 1.0]] * 3)
    beam = np.array([[0.0, 0.0, -1.0], [np.sin(np.radians(10)), 0.0, -np.cos(np.radians(10))], [0.6, 0.0, -0.8]])
    cos_w, cos_c = footprint.refracted_cosines(beam, normal, 1500.0, 2932.0)
    sin_c = 2932.0 / 1500.0 * np.sin(np.radians(10))
    np.testing.assert_allclose(cos_c[:2], [1.0, np.sqrt(1 - sin_c ** 2)])
    assert np.isnan(cos_c[2])                                      # 36.9 deg: beyond the critical angle (30.8)
    tilted = np.array([[-np.sin(np.radians(12)), 0.0, np.cos(np.radians(12))]])
    assert footprint.vertical_column(np.array([100.0]), tilted)[0] == pytest.approx(100.0 / np.cos(np.radians(12)))


def _plane_section(slope_deg: float, refraction: bool):
    """Thickness on a plain crust flank of ``slope_deg`` across the track (simulator: uniform 80 mm crust)."""
    scene = Scene(seed=11, gradient_x=0.0, gradient_y=np.tan(np.radians(slope_deg)), relief_m=0.0, meso_m=0.0,
                  ledge_height_m=0.0, ridge_height_m=0.0, crust_threshold=-50.0, cover_threshold=50.0,
                  thickness_mean_m=0.08, thickness_sd_m=0.0, v_crust_rel_sd=0.0)
    rng = np.random.default_rng(0)
    track = plan_track(scene, 3, "auv", 0.5, 1.5e9, rng)                 # dive 4 heads 16 deg from north
    t0, t1 = track.time[0], track.time[0] + 20.0
    pings, truth = simulate_pings(scene, track, t0, t1, rng, Acoustics(), scatter_seed=1)
    tile = simulate_points(scene, track, t0 - 5, t1 + 5, decimate=8)
    terrain = footprint.terrain_from_points(tile.x, tile.y, tile.z, 0.1)
    nav = {k: getattr(track, k) for k in ("x", "y", "depth", "roll", "pitch", "heading")}
    pose = Pose(track.time, nav, LEVER_ARM_M, WATER_M_S)
    result, _ = section_thickness(pings.amplitude, pings.time, pings.gimbal_roll, pings.gimbal_pitch,
                                  default_pulse(2e6, 2e5), 2e6, 0.0, pose, lambda x, y: np.zeros(len(x), np.int8),
                                  Config(refraction=refraction), terrain=terrain)
    return result, truth


@pytest.mark.parametrize("slope_deg", [0.0, 12.0])
def test_thickness_normal_to_the_seafloor_on_flat_and_12_degree_ground(slope_deg):
    result, truth = _plane_section(slope_deg, refraction=True)
    entering = np.isfinite(truth["cos_refracted"])
    error = result.thickness_mm.values - truth["thickness_mm"]
    assert np.isfinite(error[entering]).mean() > 0.9
    assert abs(np.nanmedian(error[entering])) < 0.6 and np.nanmean(np.abs(error[entering]) <= 3.0) > 0.95
    slope = np.degrees(np.arccos(np.nanmedian(np.abs(result.thickness_mm.values / result.column_mm.values))))
    assert slope == pytest.approx(slope_deg, abs=1.0)                # the vertical column follows the slope
    # without the correction the thickness is the path along the refracted beam, T / cos(theta_c)
    plain, _ = _plane_section(slope_deg, refraction=False)
    longer = np.nanmedian((truth["thickness_mm"] / truth["cos_refracted"] - truth["thickness_mm"])[entering])
    correction = np.nanmedian((plain.thickness_mm.values - result.thickness_mm.values)[entering])
    assert longer > 0.5 and correction == pytest.approx(longer, abs=0.3)


def test_despike_kernel_matches_numpy():
    rng = np.random.default_rng(5)
    a = rng.normal(0, 100, (3, 500))
    a[0, 100] = 20000
    a[1, 7] = -9000
    a[2, 200:240] = 8000 * default_pulse(2e6, 2e5)                      # an echo stays
    a = a.astype(np.int16)
    out = np.empty(a.shape, np.float32)
    _kernels.despike(a, 4.0, 1000.0, out)
    np.testing.assert_allclose(out, naive.despike(a, 4.0, 1000.0), atol=1e-3)
    assert abs(out[0, 100]) < 1000 and abs(out[1, 7]) < 1000
    np.testing.assert_array_equal(out[2, 200:240], a[2, 200:240])


@pytest.fixture(scope="module")
def hard_dive(tmp_path_factory):
    root = tmp_path_factory.mktemp("hard")
    cruise = simulate_cruise(root / "in", "HS", dives=1, minutes=1.5, seed=5, decimate=32, scenario="hard")
    ingest(cruise, root / "HS.zarr")
    truth_dir = root / "in" / "HS-truth"
    return CruiseStore(root / "HS.zarr"), truth_classifier(truth_dir, "HS-D01"), read_truth_table(truth_dir, "HS-D01", "pings")


def test_hard_scenario_rides_the_gimbal_stops_and_glitches_once_per_file(hard_dive):
    store, _, truth = hard_dive
    pings = store.pings("HS-D01").load()
    roll = np.abs(pings.gimbal_roll.values)
    assert ((roll > 15.0) & (roll <= 15.5)).sum() > 20                  # readings a fraction of a degree past the stop
    assert truth["gimbal_glitch"].sum() == 2                            # one per ping file (two files)
    assert np.nanstd(truth["v_crust_m_s"]) > 0                          # the sound speed varies
    early = np.abs(pings.amplitude.values[:, :200].astype(float)).mean()
    assert early > 10 * np.abs(pings.amplitude.values[:, 1000:1200].astype(float)).mean()   # ringing at the start


def test_hard_scenario_thickness_is_right_or_silent(hard_dive):
    store, classes, truth = hard_dive
    result = dive_acoustic(store, "HS-D01", classes)
    assert result.sizes["ping"] == len(truth["time"])                   # pose faults lose no ping file
    assert result.bad_pose.values[truth["gimbal_glitch"].astype(bool)].all()
    ok = ~(result.dropped.values | result.saturated.values | result.bad_pose.values)
    assert np.isfinite(result.hit_x.values[ok]).mean() > 0.99           # a footprint for every ping with a pose
    crust = (truth["class"] == 0) & ok
    nominal = truth["thickness_mm"] * 2932.0 / truth["v_crust_m_s"]     # what the travel time says at V_res
    error = result.thickness_mm.values[crust] - nominal[crust]
    reported = np.isfinite(error)
    assert reported.mean() > 0.4
    assert np.mean(np.abs(error[reported]) <= 3.0) > 0.8 and np.mean(np.abs(error[reported])) < 2.5
    silent = crust & np.isnan(result.thickness_mm.values)
    assert (result.no_thickness_reason.values[silent] > 0).all()         # every missing thickness says why
    assert np.isnan(result.thickness_mm.values[(truth["class"] != 0)]).all()


@pytest.mark.parametrize("n_columns", [3, 10, 200])
def test_track_support_matches_a_plain_count_also_on_frames_shorter_than_its_window(n_columns):
    """A frame of 1 m of trace (10 columns) is shorter than the 5 m support window; the share of picked crust
    columns within the window must still come out one per column (it failed to broadcast, issue 20's watch test)."""
    from crustflow.acoustic.picking import track_support

    config = Config()
    rng = np.random.default_rng(n_columns)
    rows = np.where(rng.random(n_columns) < 0.6, rng.integers(0, 50, n_columns), -1)
    crust = rng.random(n_columns) < 0.8
    half = max(1, int(round(config.track_support_m / config.trace_step_m / 2)))
    expected = np.zeros(n_columns)
    for c in range(n_columns):
        near = slice(max(c - half, 0), c + half + 1)
        expected[c] = ((rows[near] >= 0) & crust[near]).sum() / max(crust[near].sum(), 1)
    assert np.allclose(track_support(rows, crust, config), expected)
