"""Acoustic stage: the CSD kernel against numpy, echo detection, and thickness against the simulator's truth."""
import numpy as np
import pytest

from crustflow.acoustic import _kernels
from crustflow.acoustic.csd import csd_envelope, first_echo, reference_kernel
from crustflow.stages.acoustic import dive_acoustic, section_acoustic
from crustflow.config import Config
from crustflow.stages.ingest import ingest
from crustflow.io.pings import default_pulse
from crustflow.store import CruiseStore
from crustflow.simulate import simulate_cruise
from crustflow.simulate.truth import read_truth_table, truth_classifier
from tests import naive

FS = 2e6


def test_csd_kernel_matches_the_numpy_definition():
    rng = np.random.default_rng(0)
    pulse = default_pulse(FS, 2e5)
    amplitude = rng.normal(0, 100, (4, 600)).astype(np.int16)
    starts = np.array([0, 37, 300, 560])          # the last runs past the record end
    config = Config(roi_samples=80, csd_window_samples=64)
    ours = csd_envelope(amplitude, starts, pulse, config, FS)
    for p in range(4):
        reference = naive.csd_envelope(amplitude[p].astype(float), pulse, starts[p] + 2 * np.arange(40), 64, FS)
        np.testing.assert_allclose(ours[p], reference, rtol=1e-9, atol=1e-6)


def test_csd_resolves_40_mm_of_crust():
    pulse = default_pulse(FS, 2e5)
    gap = 2 * 0.040 / 2932 * FS                      # 54.6 samples
    trace = np.zeros(1000)
    t = np.arange(1000)
    for delay, amp in ((300.0, 1.0), (300.0 + gap, 0.3)):
        s = t - delay
        trace += np.where((s >= 0) & (s < 40), amp * np.exp(-s / 8.0) * np.sin(2 * np.pi * 0.1 * s), 0.0)
    env = csd_envelope((trace * 1000).astype(np.int16)[None, :], np.array([0]), pulse, Config(roi_samples=1000), FS)[0]
    lags = 2 * np.arange(len(env))
    first = lags[np.argmax(env)]
    later = (lags > first + 30)
    second = lags[later][np.argmax(env[later])]
    assert abs(first - 300) <= 2 and abs(second - (300 + gap)) <= 2
    between = env[(lags > first + 10) & (lags < second - 10)]
    assert between.min() < 0.5 * env[lags == second][0]       # two separate peaks, not one smeared echo


def test_reference_kernel_rejects_a_window_shorter_than_the_pulse():
    with pytest.raises(Exception, match="window"):
        reference_kernel(np.ones(50), 32, FS, (7e4, 3e5))


def test_first_echo_ignores_spikes_and_flags_bad_pings():
    rng = np.random.default_rng(1)
    pulse = default_pulse(FS, 2e5)
    a = rng.normal(0, 30, (4, 8192))
    a[:, 4000:4040] += 5000 * pulse
    a[0, 1500] = 25000                                 # shot noise before the echo
    a[1] = 0                                           # dropped
    a[2, 4000:4040] = 32767                            # saturated
    a[3] = rng.normal(0, 30, 8192)                     # empty
    onset, dropped, saturated, empty = first_echo(a.astype(np.int16), 40)
    assert 4000 <= onset[0] <= 4020 and dropped.tolist() == [False, True, False, False]
    assert saturated.tolist() == [False, False, True, False] and empty.tolist() == [False, False, False, True]


def test_viterbi_kernel_matches_the_numpy_reference():
    rng = np.random.default_rng(2)
    score = rng.random((60, 40))
    score[rng.random(score.shape) < 0.5] = 0
    for penalty in (0.0, 0.1, 1.0):
        assert np.array_equal(_kernels.viterbi_track(score, penalty, 5, 50), naive.viterbi(score, penalty, 5, 50))


@pytest.fixture(scope="module")
def dive(tmp_path_factory):
    root = tmp_path_factory.mktemp("acoustic")
    cruise = simulate_cruise(root / "in", "AT", dives=1, minutes=2, seed=2, decimate=16)
    ingest(cruise, root / "AT.zarr")
    truth_dir = root / "in" / "AT-truth"
    return CruiseStore(root / "AT.zarr"), truth_classifier(truth_dir, "AT-D01"), read_truth_table(truth_dir, "AT-D01", "pings")


@pytest.mark.parametrize("picker,within_3mm", [("stacked", 0.9), ("viterbi", 0.9), ("hough", 0.75)])   # issue #5: 90 %
def test_thickness_against_truth(dive, picker, within_3mm):
    store, classes, truth = dive
    result = dive_acoustic(store, "AT-D01", classes, picker=picker)
    assert np.array_equal(result.time.values, truth["time"])
    ok = ~(result.dropped.values | result.saturated.values | result.empty.values)
    hit_error = np.hypot(result.hit_x.values - truth["hit_x"], result.hit_y.values - truth["hit_y"])[ok]
    assert np.nanmax(hit_error) < 0.005                                 # hit points from the picked echo time
    crust = (truth["class"] == 0) & ok
    error = result.thickness_mm.values[crust] - truth["thickness_mm"][crust]
    assert np.nanmedian(np.abs(error)) < 1.0
    assert np.mean(np.abs(error) <= 3.0) >= within_3mm
    assert np.all(np.isnan(result.thickness_mm.values[truth["class"] != 0]))   # never on non-crust footprints
    assert (result.footprint_class.values[ok] == truth["class"][ok]).mean() > 0.99


def test_section_without_crust_gives_no_thickness_and_no_error(dive):
    store, _, truth = dive
    pings, frames = section_acoustic(store, "AT-D01", 0, lambda x, y: np.full(len(x), 2, np.int8))
    assert np.isnan(pings.thickness_mm.values).all() and pings.sizes["ping"] > 100
    assert frames.spatial.dims == ("depth", "trace") and frames.csd.shape[1] == pings.sizes["ping"]


def test_buried_crust_is_flagged_and_never_counted(tmp_path):
    cruise = simulate_cruise(tmp_path / "in", "AB", dives=2, minutes=4, seed=4, decimate=32)
    ingest(cruise, tmp_path / "AB.zarr")
    truth_dir = tmp_path / "in" / "AB-truth"
    classes, truth = truth_classifier(truth_dir, "AB-D02"), read_truth_table(truth_dir, "AB-D02", "pings")
    result = dive_acoustic(CruiseStore(tmp_path / "AB.zarr"), "AB-D02", classes)
    buried = truth["buried_crust"].astype(bool)
    other = (truth["class"] != 0) & ~buried
    assert buried.sum() > 500 and other.sum() > 500
    assert result.buried_crust.values[buried].mean() > 0.7
    assert result.buried_crust.values[other].mean() < 0.1
    off_crust = buried & (result.footprint_class.values != 0)
    assert np.isnan(result.thickness_mm.values[off_crust]).all()       # reported, never counted as crust
    assert np.isfinite(result.thickness_mm.values[buried]).mean() < 0.05   # only where the footprint cell is crust


def test_signal_bounds_kernel_matches_numpy():
    rng = np.random.default_rng(3)
    binary = rng.random((80, 30)) < 0.6
    binary[:, 5] = False
    top, bottom = np.empty(30, np.int64), np.empty(30, np.int64)
    _kernels.signal_bounds(binary, np.ones(30, bool), 4, top, bottom)
    ref_top, ref_bottom = naive.signal_bounds(binary, 4)
    assert np.array_equal(top, ref_top) and np.array_equal(bottom, ref_bottom) and top[5] == -1


def test_first_echo_kernel_matches_numpy():
    rng = np.random.default_rng(4)
    amplitude = rng.normal(0, 50, (3, 3000)).astype(np.int16)
    amplitude[:, 1800:1840] += 4000
    amplitude[1, 700] = 30000
    onset, peak, noise = np.empty(3, np.int64), np.empty(3), np.empty(3)
    _kernels.first_echo(amplitude, 20, 1000, 0.25, onset, peak, noise)
    for p in range(3):
        level = naive.first_echo_level(amplitude[p], 20)
        assert peak[p] == pytest.approx(level.max())
        assert onset[p] == np.argmax(level >= 0.25 * level.max())
        assert noise[p] == pytest.approx(level[20:1000].mean())
