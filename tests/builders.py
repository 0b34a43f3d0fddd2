"""Build small cruise folders by hand, in the formats of docs/formats.md."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from crustflow.io.labels import Labels
from crustflow.io.nav import Nav
from crustflow.io.pings import PingFile, default_pulse
from crustflow.io.points import PointTile
from crustflow.io.writers import (write_cruise_toml, write_dive_toml, write_las, write_labels, write_nav_csv,
                                  write_pings_nc, write_ply, write_samples_csv)

CRS = "EPSG:32654"
T0 = 1.5e9
X0, Y0 = 500000.0, 3500000.0
DIVE_SPACING_S = 86400.0       # the k-th dive of a built cruise starts k days after T0: one vehicle, one dive a day


def dive_start(k: int) -> float:
    """Start time of the k-th dive (0-based) of :func:`build_cruise`: two dives of one vehicle never share a time."""
    return T0 + k * DIVE_SPACING_S


def make_nav(seconds: float = 300.0, rate_hz: float = 10.0, speed_m_s: float = 0.1, *, t0: float = T0) -> Nav:
    t = t0 + np.arange(int(seconds * rate_hz)) / rate_hz
    s = (t - t0) * speed_m_s
    n = len(t)
    return Nav(time=t, x=X0 + s, y=Y0 + 0.2 * np.sin(s / 5), depth=np.full(n, 1450.0), altitude=np.full(n, 1.5),
               roll=np.zeros(n), pitch=np.zeros(n), heading=np.full(n, 90.0))


def make_tile(nav: Nav, t0: float, t1: float, n: int, *, with_time: bool = True, seed: int = 0) -> PointTile:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(t0, t1, n))
    x = np.interp(t, nav.time, nav.x)
    y = np.interp(t, nav.time, nav.y) + rng.uniform(-0.75, 0.75, n)
    z = -1451.5 + rng.normal(0, 0.003, n)
    colour = rng.integers(0, 256, (3, n)).astype(np.uint8)
    return PointTile(x, y, z, *colour, time=t if with_time else None)


def make_pings(t0: float, n: int = 20, seed: int = 0, rate_hz: float = 2e6) -> PingFile:
    rng = np.random.default_rng(seed)
    amplitude = rng.normal(0, 50, (n, 8192)).astype(np.int16)
    pulse = default_pulse(rate_hz, 2e5)
    amplitude[:, 2000:2000 + len(pulse)] += (3000 * pulse).astype(np.int16)
    return PingFile(time=t0 + np.arange(n) / 20.0, amplitude=amplitude, gimbal_roll=np.zeros(n, np.float32),
                    gimbal_pitch=np.zeros(n, np.float32), sample_rate_hz=rate_hz, record_delay_s=0.0,
                    pulse_frequency_hz=2e5)


def square(x0, y0, size):
    return np.array([[x0, y0], [x0 + size, y0], [x0 + size, y0 + size], [x0, y0 + size], [x0, y0]])


def age(folder: Path, seconds: float = 60.0) -> None:
    """Make every file look settled (modified ``seconds`` ago)."""
    old = __import__("time").time() - seconds
    for path in Path(folder).rglob("*"):
        if path.is_file():
            os.utime(path, (old, old))


def settled_one_dive_cruise(root: Path, cruise: str, seed: int) -> Path:
    """A simulated cruise of one labelled 1-minute dive (points decimated by 8), every file settled."""
    from crustflow.simulate import simulate_cruise

    folder = simulate_cruise(Path(root) / "in", cruise, dives=1, minutes=1, seed=seed, decimate=8, labels=True)
    age(folder)
    return folder


def build_cruise(root: Path, *, cruise: str = "TEST01", dives=("D01",), complete: bool = True,
                 seconds: float = 300.0, points_per_tile: int = 4000, ping_files: int = 2,
                 constants: dict | None = None) -> Path:
    """A cruise folder: cruise.toml, samples.csv and, per dive, dive.toml, nav, a PLY with time, a PLY without,
    a LAS tile, ping files and labels. The dives follow the same track, each a day after the one before
    (:func:`dive_start`). Its ping files hold 1 s of pings each (at 0 s and 10 s) over a 300 s track: gaps in
    the pings are not what these cruises test, so ``ping_gap_min_s`` is a day unless ``constants`` say otherwise."""
    folder = Path(root) / cruise
    folder.mkdir(parents=True)
    write_cruise_toml(folder / "cruise.toml", cruise, CRS,
                      {"section_length_m": 10.0, "ping_gap_min_s": 86400.0, **(constants or {})})
    for k, dive in enumerate(dives):
        d = folder / dive
        (d / "points").mkdir(parents=True)
        (d / "pings").mkdir()
        write_dive_toml(d / "dive.toml", dive, cruise, crs=CRS)
        t0 = dive_start(k)
        nav = make_nav(seconds, t0=t0)
        write_nav_csv(d / "nav.csv", nav)
        third = seconds / 3
        write_ply(d / "points" / "tile_000.ply", make_tile(nav, t0, t0 + third, points_per_tile, seed=1 + k))
        write_ply(d / "points" / "tile_001.ply", make_tile(nav, t0 + third, t0 + 2 * third, points_per_tile,
                                                           with_time=False, seed=2 + k))
        write_las(d / "points" / "tile_002.las", make_tile(nav, t0 + 2 * third, t0 + seconds - 1, points_per_tile, seed=3 + k))
        for f in range(ping_files):
            write_pings_nc(d / "pings" / f"pings_{f:03d}.nc", make_pings(t0 + 10 * f, seed=f))
        write_labels(d / "labels.geojson", Labels([[square(X0, Y0 - 1, 10)], [square(X0 + 10, Y0 - 1, 10)]],
                                                  np.array([0, 2], np.int8)))
        if complete:
            (d / "COMPLETE").touch()
    write_samples_csv(folder / "samples.csv", ["S1", "S2"], [X0 + 3, X0 + 12], [Y0, Y0 + 1], [1450, 1451], [65.0, 80.0])
    age(folder)
    return folder


def quick_model(store, dive: str, name: str, *, n: int = 1500, seed: int = 0) -> Path:
    """A poly-2 SVM on the ζ9 features of a labelled dive, without the model search (seconds, not minutes);
    saved in the store's models/ and returned as its path."""
    from crustflow.visual.classifier import fit_svm
    from crustflow.visual.features import ZETA9, feature_matrix
    from crustflow.stages.visual import labelled_cells

    cells, labels = labelled_cells(store, dive)
    x = feature_matrix(cells, ZETA9)
    ok = np.flatnonzero(cells.valid.values & (labels >= 0) & np.isfinite(x).all(1))
    pick = np.random.default_rng(seed).choice(ok, min(n, len(ok)), replace=False)
    model = fit_svm(x[pick], labels[pick], ZETA9, kernel="poly", C=2.0, metadata={"name": name})
    return model.save(store.model_path(name))


def synthetic_model(path: Path, name: str = "synthetic") -> Path:
    """A poly-2 SVM on made-up, separable ζ9 features: enough to run the chain (the watcher is under test,
    not the classifier), in a second instead of a labelled dive and a search."""
    from crustflow.visual.classifier import fit_svm
    from crustflow.visual.features import ZETA9

    y = np.repeat(np.arange(3), 60).astype(np.int8)
    x = np.random.default_rng(0).normal(size=(len(y), len(ZETA9))) + y[:, None]
    return fit_svm(x, y, ZETA9, kernel="poly", C=2.0, metadata={"name": name}).save(path)
