"""Issue 14 (s5): a crust footprint at a class boundary keeps a thickness only from its own crust echo."""
import numpy as np

from crustflow.acoustic.footprint import class_boundary
from crustflow.acoustic.thickness import boundary_without_own_echo
from crustflow.config import Config


def _ground(x, y):
    """Crust west of x = 1 m, sediment east of it; north of y = 5 m nothing is known (-1)."""
    return np.where(np.asarray(y) > 5.0, -1, np.where(np.asarray(x) < 1.0, 0, 2))


def test_a_crust_footprint_near_other_ground_is_at_a_class_boundary():
    hit = np.array([[0.98, 1.0, 0.0], [0.90, 1.0, 0.0], [1.02, 1.0, 0.0], [0.5, 4.99, 0.0], [np.nan, np.nan, np.nan]])
    classes = np.array([0, 0, 2, 0, -1])
    # 2 cm from the sediment: at the boundary; 10 cm: not; a sediment ping, a crust ping beside unknown cells and
    # a ping without a footprint are not crust at a class boundary
    assert class_boundary(hit, classes, _ground, 0.035).tolist() == [True, False, False, False, False]
    assert not class_boundary(hit, classes, _ground, 0.0).any()                 # 0: off
    assert class_boundary(hit, classes, _ground, 0.15).tolist() == [True, True, False, False, False]


def test_at_a_boundary_only_a_ping_s_own_crust_echo_keeps_its_thickness():
    config = Config()
    measured = np.array([True, True, True, True, True, False])
    boundary = np.array([True, True, True, False, False, True])
    picks = {"own_snr": np.array([1.2, 3.5, 9.0, 0.5, 9.0, 0.1]),              # the ping's own echo near its pick
             "ratio": np.array([0.05, 0.06, 0.45, 0.05, 0.5, 0.0])}             # against its seafloor echo
    dropped = boundary_without_own_echo(measured, boundary, picks, config)
    # no echo of its own (the neighbours' depth), its own crust echo, a buried layer's strength under sediment;
    # off the boundary nothing is dropped, and an unmeasured ping is not "dropped"
    assert dropped.tolist() == [True, False, True, False, False, False]
    assert config.min_echo_snr == 2.0 and config.buried_min_quality == 0.2      # the thresholds the test stands on


def test_pings_off_the_crust_in_a_crust_cell_get_no_thickness_from_their_neighbours(tmp_path):
    """A classifier that calls the ground within 4 cm of crust crust too (as a 0.1 m cell does at a boundary):
    pings there that lie on nodules or sediment would take the stacked depth of their crust neighbours."""
    from crustflow.simulate import simulate_cruise
    from crustflow.simulate.truth import read_truth_table, truth_classifier
    from crustflow.stages.acoustic import dive_acoustic
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore

    cruise = simulate_cruise(tmp_path / "in", "CB", dives=1, minutes=1, seed=6, decimate=32)
    ingest(cruise, tmp_path / "CB.zarr")
    store, truth_dir = CruiseStore(tmp_path / "CB.zarr"), tmp_path / "in" / "CB-truth"
    exact, truth = truth_classifier(truth_dir, "CB-D01"), read_truth_table(truth_dir, "CB-D01", "pings")

    def widened(x, y):
        near = np.any([exact(x + 0.04 * np.cos(a), y + 0.04 * np.sin(a)) == 0 for a in np.arange(8) * np.pi / 4], axis=0)
        return np.where(near, 0, exact(x, y))

    off_crust = truth["class"] != 0
    counts = {}
    for radius_m in (0.0, 0.05):
        result = dive_acoustic(store, "CB-D01", widened, config=store.config().model_copy(update={"class_boundary_m": radius_m}))
        counts[radius_m] = int(np.isfinite(result.thickness_mm.values[off_crust]).sum())
        crust = truth["class"] == 0
        counts[radius_m, "crust"] = int(np.isfinite(result.thickness_mm.values[crust]).sum())
        if radius_m:
            assert (result.no_thickness_reason.values == 7).sum() > 0
    assert counts[0.0] > 20                                        # without the rule: thicknesses on other ground
    assert counts[0.05] < 0.3 * counts[0.0]
    assert counts[0.05, "crust"] > 0.97 * counts[0.0, "crust"]     # the crust's own picks stay
