"""The simulator writes what the readers accept, with physics that match its own truth."""
import hashlib
import json

import numpy as np
import pytest

from crustflow import geometry
from crustflow.stages.ingest import ingest
from crustflow.io.labels import read_labels
from crustflow.io.meta import read_dive_toml
from crustflow.io.nav import read_nav
from crustflow.io.pings import default_pulse, read_pings
from crustflow.io.points import read_tile
from crustflow.io.samples import read_samples
from crustflow.simulate import Scene, simulate_cruise
from crustflow.simulate import _kernels as K
from crustflow.simulate.truth import read_truth_table


def _truth(path):
    """A truth table by its file path (<truth dir>/<dive>_<what>.nc)."""
    dive, what = path.stem.rsplit("_", 1)
    return read_truth_table(path.parent, dive, what)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    root = simulate_cruise(out, "SIMT", dives=3, minutes=1.0, seed=3, decimate=8, labels=True)
    return root


def test_output_passes_the_readers_and_ingests_cleanly(sim, tmp_path):
    [report] = ingest(sim, tmp_path / "s.zarr")
    assert not report.pending and not report.quarantined
    dives = sorted(d.name for d in sim.iterdir() if d.is_dir())
    assert dives == ["SIMT-D01", "SIMT-D02", "SIMT-D03"]
    assert read_dive_toml(sim / "SIMT-D03" / "dive.toml").kind == "rov"
    for dive in dives:
        assert (sim / dive / "COMPLETE").exists()
        read_nav(sim / dive / "nav.csv", "EPSG:32654")
        for tile in (sim / dive / "points").iterdir():
            assert read_tile(tile).time is not None
        for ping_file in (sim / dive / "pings").iterdir():
            read_pings(ping_file)
    assert {p.suffix for p in (sim / "SIMT-D01" / "points").iterdir()} == {".ply"}
    assert len(read_labels(sim / "SIMT-D01" / "labels.geojson").classes) > 0
    assert not (sim / "SIMT-D03" / "labels.geojson").exists()


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    def digest(root):
        return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(root.rglob("*")) if p.is_file()}

    kwargs = dict(dives=1, minutes=0.25, decimate=16)
    a = simulate_cruise(tmp_path / "a", "C", seed=5, **kwargs)
    b = simulate_cruise(tmp_path / "b", "C", seed=5, **kwargs)
    c = simulate_cruise(tmp_path / "c", "C", seed=6, **kwargs)
    assert digest(a) == digest(b) and digest(a.parent / "C-truth") == digest(b.parent / "C-truth")
    assert digest(a)["C-D01/pings/pings_0000.nc"] != digest(c)["C-D01/pings/pings_0000.nc"]


def test_footprints_follow_the_beam_geometry(sim):
    dive = sim / "SIMT-D01"
    nav = read_nav(dive / "nav.csv", "EPSG:32654")
    pings = read_pings(sorted((dive / "pings").iterdir())[0])
    truth = _truth(sim.parent / "SIMT-truth" / "SIMT-D01_pings.nc")
    n = len(pings)
    pose = geometry.interpolate_pose(nav.time, nav.arrays(), pings.time)
    hit = geometry.hit_xyz(pose["x"], pose["y"], pose["depth"], pose["roll"], pose["pitch"], pose["heading"],
                           np.radians(pings.gimbal_roll.astype(float)), np.radians(pings.gimbal_pitch.astype(float)),
                           read_dive_toml(dive / "dive.toml").lever_arm_m, truth["tau0_s"][:n], 1500.0)
    ok = ~truth["dropped"][:n].astype(bool)
    error = np.hypot(hit[ok, 0] - truth["hit_x"][:n][ok], hit[ok, 1] - truth["hit_y"][:n][ok])
    assert np.max(error) < 0.002 and np.max(np.abs(hit[ok, 2] - truth["hit_z"][:n][ok])) < 0.002
    # the gimbal sweep makes the trace of footprints much longer than the track (thesis: 22 m per 8 m)
    trace = np.sum(np.hypot(np.diff(truth["hit_x"]), np.diff(truth["hit_y"])))
    track = np.sum(np.hypot(np.diff(nav.x), np.diff(nav.y)))
    assert trace > 1.5 * track
    assert np.all(np.abs(pings.gimbal_roll) <= 15.0) and np.all(np.abs(pings.gimbal_pitch) <= 45.0)


def _envelope_of_correlation(trace, pulse):
    """Plain numpy matched filter: |analytic signal| of the cross-correlation with the pulse, at each lag."""
    n = len(trace)
    spectrum = np.fft.fft(trace) * np.conj(np.fft.fft(pulse, n))
    freqs = np.fft.fftfreq(n, 1 / 2e6)
    spectrum[(freqs < 70e3) | (freqs > 300e3)] = 0.0     # positive band only: analytic signal
    return np.abs(np.fft.ifft(spectrum))


def test_echo_delays_match_the_truth_thickness(sim):
    dive = sim / "SIMT-D01"
    truth = _truth(sim.parent / "SIMT-truth" / "SIMT-D01_pings.nc")
    amplitude = np.concatenate([read_pings(p).amplitude for p in sorted((dive / "pings").iterdir())]).astype(float)
    crust = (truth["class"] == 0) & ~truth["dropped"].astype(bool) & ~truth["saturated"].astype(bool)
    assert crust.sum() > 100
    # the interface echo comes after the path along the refracted beam, 2 T / (v cos theta_c) (issue 14)
    cos_c = truth["cos_refracted"][crust]
    expected = 2 * truth["thickness_mm"][crust] / 1000 / (truth["v_crust_m_s"][crust] * np.where(np.isfinite(cos_c), cos_c, 1.0))
    assert np.allclose(truth["tau1_s"][crust] - truth["tau0_s"][crust], expected)
    assert 0.8 < np.nanmin(cos_c) and np.nanmedian(cos_c) < 1.0       # the beam is mostly near the normal
    crust &= np.isfinite(truth["cos_refracted"])                   # beyond the critical angle: no interface echo
    pulse = default_pulse(2e6, 2e5)
    first_error, second_found = [], []
    for i in np.flatnonzero(crust)[:300]:
        env = _envelope_of_correlation(amplitude[i], pulse)
        t0, t1 = truth["tau0_s"][i] * 2e6, truth["tau1_s"][i] * 2e6
        window = slice(int(t0) - 20, int(t0) + 20)
        first_error.append(np.argmax(env[window]) + window.start - t0)
        near = env[int(t1) - 4:int(t1) + 5].max()
        inside = env[int(t0) + 30:int(t1) - 8]
        background = np.median(env[int(t1) + 40:int(t1) + 400])
        second_found.append(near > 3 * background and near > np.median(inside))
    assert np.median(np.abs(first_error)) <= 2.0
    assert np.mean(second_found) > 0.7


def test_point_density_and_swath_width(sim):
    tiles = [read_tile(p) for p in sorted((sim / "SIMT-D02" / "points").iterdir())]
    t = np.concatenate([tile.time for tile in tiles])
    seconds = t.max() - t.min()
    assert len(t) / seconds == pytest.approx(16080 / 8, rel=0.05)
    tile = tiles[0]
    frames = np.unique(tile.time)
    widths, centres = [], []
    for f in frames[::50]:
        m = tile.time == f
        xy = np.column_stack([tile.x[m], tile.y[m]])
        widths.append(np.linalg.norm(xy.max(0) - xy.min(0)) if m.sum() > 10 else 0)
        centres.append(xy.mean(0))
    assert np.median(widths) == pytest.approx(1.5, abs=0.05)
    step = np.median(np.linalg.norm(np.diff(centres, axis=0), axis=1)) / 50
    assert step == pytest.approx(0.1 / 15, rel=0.1)                 # 6.7 mm along track
    z_noise = np.std(np.diff(tile.z[tile.time == frames[0]]))       # 3 mm depth noise, sqrt(2) from the difference
    assert 0.003 < z_noise < 0.006


def test_edge_cells_look_darker_than_centre_cells(sim):
    """The colour-correction residual at the swath edges: a naive luminosity threshold would misread edges."""
    tile = read_tile(sorted((sim / "SIMT-D01" / "points").iterdir())[0])
    lum = 0.21 * tile.red + 0.72 * tile.green + 0.07 * tile.blue
    edge, centre = [], []
    for f in np.unique(tile.time)[::10]:
        m = np.flatnonzero(tile.time == f)
        k = len(m)
        edge.append(np.r_[lum[m[: k // 20]], lum[m[-k // 20:]]].mean())
        centre.append(lum[m[k // 2 - k // 20: k // 2 + k // 20]].mean())
    assert np.mean(edge) < 0.85 * np.mean(centre)


def test_scene_statistics():
    scene = Scene(seed=11)
    rng = np.random.default_rng(0)
    x = scene.origin_x + rng.uniform(-150, 150, 20000)
    y = scene.origin_y + rng.uniform(-150, 150, 20000)
    cls, thickness, speed = scene.truth(x, y)
    fractions = np.bincount(cls, minlength=4) / len(cls)
    assert np.all(fractions > 0.05), fractions                 # crust, nodules, sediment and buried crust all present
    crust = cls == K.CRUST
    assert 0.040 <= thickness[crust].min() and thickness[crust].max() <= 0.114
    assert 0.060 < thickness[crust].mean() < 0.080
    assert np.all(np.abs(speed / 2932 - 1) <= 0.065) and np.std(speed / 2932) > 0.01
    depth = -scene.elevation(x, y, large=True)
    assert 1350 < depth.min() and depth.max() < 1600
    gx, gy = np.gradient(scene.elevation(*np.meshgrid(np.arange(-20, 20, 0.1) + scene.origin_x,
                                                       np.arange(-20, 20, 0.1) + scene.origin_y), large=True), 0.1)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    assert np.percentile(slope, 5) < 8 and 30 < np.percentile(slope, 99.9)   # flat ground, and steep ledges


def test_expert_labels_mostly_agree_with_truth(sim):
    labels = read_labels(sim / "SIMT-D01" / "labels.geojson")
    cells = _truth(sim.parent / "SIMT-truth" / "SIMT-D01_cells.nc")
    cx, cy = (cells["ix"] + 0.5) * 0.1, (cells["iy"] + 0.5) * 0.1
    label = labels.label_points(cx, cy)
    labelled = label >= 0
    assert 0.2 < labelled.mean() < 0.98                          # outlines, not every cell
    assert np.mean(label[labelled] == cells["class"][labelled]) > 0.9


def test_samples_near_transects(sim):
    samples = read_samples(sim / "samples.csv", None)
    assert 7 <= len(samples) <= 30
    track_xy = np.concatenate([np.column_stack([n.x, n.y]) for n in
                               (read_nav(sim / d / "nav.csv", "EPSG:32654") for d in ("SIMT-D01", "SIMT-D02", "SIMT-D03"))])
    distance = np.min(np.hypot(track_xy[:, None, 0] - samples.x, track_xy[:, None, 1] - samples.y), axis=0)
    assert np.all(distance < 10.0)
    truth = json.loads((sim.parent / "SIMT-truth" / "samples_truth.json").read_text())
    assert np.std(samples.thickness_mm - truth["thickness_mm_true"]) < 10


def test_add_pulse_kernel_matches_numpy():
    trace = np.zeros(200)
    K.add_pulse(trace, 50.3, 2.0, 0.1, 8.0, 40.0)
    t = np.arange(200) - 50.3
    reference = np.where((t >= 0) & (t < 40), 2.0 * np.exp(-t / 8.0) * np.sin(2 * np.pi * 0.1 * t), 0.0)
    assert np.allclose(trace, reference)


def test_noise_is_smooth_and_bounded():
    x = np.linspace(0, 10, 2001)
    values = np.array([K.vnoise(v, 0.37, 1) for v in x])
    assert values.min() >= -1 and values.max() <= 1 and np.max(np.abs(np.diff(values))) < 0.05
