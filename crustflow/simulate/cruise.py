"""Write a simulated cruise folder (docs/formats.md) and its ground truth beside it."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable

import numpy as np

from .. import geometry
from ..errors import InputError
from ..io.labels import Labels
from ..io.meta import check_id
from ..io.nav import Nav
from ..io.pings import PingFile
from ..io.points import PointTile
from ..io.segy import parse_mapping, write_segy_pings
from ..io.writers import (write_cruise_toml, write_dive_toml, write_las, write_labels, write_nav_csv, write_pings_nc,
                          write_ply, write_samples_csv)
from . import _kernels as K
from .block import BlockPlan, block_track, write_block_truth
from .scenario import Acoustics, scenario as named_scenario
from .scene import Scene
from .systematic import draw_systematic, with_systematic
from .vehicle import Track, gimbal_angles, plan_track

CRUISE_START = 1500508800.0        # 2017-07-20T00:00:00Z
LEVER_ARM_M = (0.40, 0.0, 0.35)
WATER_M_S = 1500.0
FPS = 15.0
LINE_POINTS = 1072                 # 1.5 m at 1.4 mm
LINE_SPACING_M = 1.5 / (LINE_POINTS - 1)
CAMERA_BASELINE_M = 0.6
DEPTH_NOISE_M = 0.003
TILE_S = 60.0                      # one tile and one ping file per minute
PING_RATE_HZ = 20.0
SAMPLE_RATE_HZ = 2.0e6
N_SAMPLES = 8192
PULSE_HZ = 2.0e5
ATTENUATION_DB_CM = 1.266
GIMBAL_STEP_DEG = 1e-4             # the gimbal encoders' resolution, as recorded (fits a SEG-Y header field)
# where the simulator's SEG-Y ping files keep each ping field (written into dive.toml [pings.segy])
SEGY_MAPPING = {"time_fraction": {"byte": 225, "scale": 1e-6}, "sample_interval": {"byte": 117, "scale": 1e-9},
                "gimbal_roll": {"byte": 233, "scale": GIMBAL_STEP_DEG}, "gimbal_pitch": {"byte": 237, "scale": GIMBAL_STEP_DEG},
                "pulse_frequency_hz": PULSE_HZ}
PING_FORMATS = ("netcdf", "segy")
Progress = Callable[[str], None]


def _tile_times(start: float, stop: float, rate: float) -> np.ndarray:
    return start + np.arange(int(math.floor((stop - start) * rate))) / rate


def simulate_points(scene: Scene, track: Track, t0: float, t1: float, *, decimate: int = 1, frame0: int = 0) -> PointTile:
    """Laser-line points of the frames in [t0, t1): the cloud georeferenced with the logged navigation."""
    times = _tile_times(t0, t1, FPS)
    true = track.pose(times)
    logged = track.pose(times, logged=True)
    lx, ly = scene.to_local(true["x"], true["y"])
    vz = -true["depth"]
    n_out = LINE_POINTS // decimate
    xyz = np.empty((len(times), n_out, 3))
    rgb = np.empty((len(times), n_out, 3))
    valid = np.empty((len(times), n_out), np.bool_)
    frames = frame0 + np.arange(len(times), dtype=np.int64)
    # the colour correction assumes 1.5 m altitude: brightness follows (1.5 / altitude)^2 only partly
    altitude = vz - scene.elevation(true["x"], true["y"], large=True)
    exposure = (1.5 / np.clip(altitude, 0.5, 3.0)) ** 1.2 * (1.0 + 0.08 * np.sin(2 * np.pi * times / 97.0))
    K.laser_frames(frames, lx, ly, vz, true["heading"], true["roll"], logged["x"] - true["x"], logged["y"] - true["y"], exposure,
                   LINE_POINTS, LINE_SPACING_M, decimate, CAMERA_BASELINE_M, DEPTH_NOISE_M, scene.palette_array(),
                   scene.params(), xyz, rgb, valid)
    keep = valid.ravel()
    pts = xyz.reshape(-1, 3)[keep]
    colour = np.rint(rgb.reshape(-1, 3)[keep]).astype(np.uint8)
    t = np.repeat(times, n_out)[keep]
    return PointTile(pts[:, 0] + scene.origin_x, pts[:, 1] + scene.origin_y, pts[:, 2],
                     colour[:, 0].copy(), colour[:, 1].copy(), colour[:, 2].copy(), time=t)


def simulate_pings(scene: Scene, track: Track, t0: float, t1: float, rng: np.random.Generator, acoustics: Acoustics,
                   scatter_seed: int, *, gimbal_sweep_deg: float = 9.0) -> tuple[PingFile, dict[str, np.ndarray]]:
    """Pings transmitted in [t0, t1) and their per-ping truth."""
    times = _tile_times(t0, t1, PING_RATE_HZ)
    n = len(times)
    pose = track.pose(times)
    gimbal_roll, gimbal_pitch = gimbal_angles(scene, pose, LEVER_ARM_M, times - track.time[0], rng, sweep_deg=gimbal_sweep_deg)
    gimbal_roll, gimbal_pitch = gimbal_roll.astype(np.float32), gimbal_pitch.astype(np.float32)   # as recorded
    gr, gp = gimbal_roll.astype(float), gimbal_pitch.astype(float)
    probe = geometry.probe_ned(pose["x"], pose["y"], pose["depth"], pose["roll"], pose["pitch"], pose["heading"], LEVER_ARM_M)
    beam = geometry.beam_ned(pose["roll"], pose["pitch"], pose["heading"], gr, gp)
    px, py = scene.to_local(probe[:, 1], probe[:, 0])
    ranges = np.empty(n)
    K.beam_ranges(np.ascontiguousarray(px), np.ascontiguousarray(py), -probe[:, 2], beam[:, 1].copy(), beam[:, 0].copy(),
                  -beam[:, 2], scene.params(), 0.3, 3.0, 0.01, ranges)
    missing = ~np.isfinite(ranges)
    ranges[missing] = 3.0
    hit = geometry.hit_xyz(pose["x"], pose["y"], pose["depth"], pose["roll"], pose["pitch"], pose["heading"], gr, gp,
                           LEVER_ARM_M, 2 * ranges / WATER_M_S, WATER_M_S)
    surf = scene.surface(hit[:, 0], hit[:, 1])
    cls, thickness, v_crust = scene.truth(hit[:, 0], hit[:, 1])
    on_nodule = surf[:, 3] > 0
    # incidence: angle between the beam and the normal of the terrain at the hit (smoothed over 5 cm)
    h = 0.05
    z = scene.elevation(np.concatenate([hit[:, 0] + h, hit[:, 0] - h, hit[:, 0], hit[:, 0]]),
                        np.concatenate([hit[:, 1], hit[:, 1], hit[:, 1] + h, hit[:, 1] - h]))
    zx1, zx0, zy1, zy0 = np.split(z, 4)
    up = np.stack([-(zx1 - zx0) / (2 * h), -(zy1 - zy0) / (2 * h), np.ones(n)], -1)
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    cos_inc = np.clip(np.abs(beam[:, 1] * up[:, 0] + beam[:, 0] * up[:, 1] - beam[:, 2] * up[:, 2]), 0.05, 1.0)
    reflectivity = np.select([cls == K.CRUST, (cls == K.NODULES) & on_nodule, cls == K.BURIED], [1.0, 0.7, 0.32], 0.35)
    amp0 = acoustics.gain_counts * reflectivity * cos_inc ** 2 * rng.lognormal(0.0, 0.15, n)
    tau0 = 2 * ranges / WATER_M_S
    cover = np.empty(n)
    K.sediment_cover(hit[:, 0] - scene.origin_x, hit[:, 1] - scene.origin_y, scene.params(), *scene.sediment_cover_m, cover)
    sediment_m = np.where(cls == K.BURIED, cover, 0.0)        # a smooth layer: neighbouring pings agree
    # the wave enters the crust refracted (Snell) against the seafloor's normal: the interface
    # echo comes 2 T / (v cos theta_c) after the seafloor's, with T the thickness normal to the seafloor
    cos_c = _refracted_cosine(scene, hit, beam, v_crust)
    crust_delay = 2 * thickness / (v_crust * np.where(np.isfinite(cos_c), cos_c, 1.0))
    tau1 = np.where(cls == K.CRUST, tau0 + crust_delay, np.where(cls == K.BURIED, tau0 + 2 * sediment_m / scene.v_sediment_m_s, np.nan))
    attenuation = 10 ** (-2 * ATTENUATION_DB_CM * thickness * 100 / 20)     # two-way, 1.266 dB/cm
    strength = np.ones(n)
    if acoustics.interface_min < 1.0:       # a smooth field of interface reflectivity, down to interface_min
        K.smooth_field(hit[:, 0] - scene.origin_x, hit[:, 1] - scene.origin_y, scene.params(), 12.0, 71, strength)
        strength = acoustics.interface_min + (1.0 - acoustics.interface_min) * strength
    strength = np.where(np.isfinite(cos_c), strength, 0.0)          # beyond the critical angle: no interface echo
    amp1 = np.where(cls == K.CRUST, amp0 * 0.35 * strength * rng.lognormal(0.0, 0.2, n) * attenuation,
                    np.where(cls == K.BURIED, amp0 * 0.45 * rng.lognormal(0.0, 0.2, n), 0.0))
    dropped = rng.random(n) < acoustics.drop_rate
    saturated = ~dropped & (rng.random(n) < acoustics.saturate_rate)
    amp0 = np.where(dropped | missing, 0.0, amp0) * np.where(saturated, 8.0, 1.0)
    amp1 = amp1 * np.where(saturated, 8.0, 1.0)
    traces = np.empty((n, N_SAMPLES), np.float32)
    fs = SAMPLE_RATE_HZ
    K.echo_traces(tau0 * fs, np.nan_to_num(tau1 * fs, nan=0.0), cls.astype(np.int64), thickness, amp0, amp1,
                  hit[:, 0] - scene.origin_x, hit[:, 1] - scene.origin_y, scatter_seed,
                  PULSE_HZ / fs, 4e-6 * fs, 20e-6 * fs, acoustics.inclusion_gain, acoustics.inclusion_attenuated, traces)
    traces += rng.normal(0.0, acoustics.noise_counts, traces.shape).astype(np.float32)
    _add_ringing(traces, acoustics, rng)
    spikes = rng.poisson(acoustics.spike_rate, n)
    rows = np.repeat(np.arange(n), spikes)
    traces[rows, rng.integers(0, N_SAMPLES, len(rows))] += rng.choice([-1, 1], len(rows)) * rng.uniform(3000, 20000, len(rows))
    traces[dropped] = 0.0
    amplitude = np.clip(np.rint(traces), -32768, 32767).astype(np.int16)
    read_roll, read_pitch, glitch = _gimbal_readings(np.degrees(gr), np.degrees(gp), acoustics, rng)
    pings = PingFile(time=times, amplitude=amplitude, gimbal_roll=_encoder(read_roll),
                     gimbal_pitch=_encoder(read_pitch), sample_rate_hz=fs, record_delay_s=0.0,
                     pulse_frequency_hz=PULSE_HZ)
    visual_class = np.where(cls == K.BURIED, K.SEDIMENT, cls).astype(np.int8)
    truth = {"time": times, "hit_x": hit[:, 0], "hit_y": hit[:, 1], "hit_z": hit[:, 2], "class": visual_class,
             "buried_crust": cls == K.BURIED, "thickness_mm": np.where(cls == K.CRUST, thickness * 1000, np.nan),
             "buried_depth_mm": np.where(cls == K.BURIED, sediment_m * 1000, np.nan),
             "v_crust_m_s": v_crust, "tau0_s": tau0, "tau1_s": tau1, "dropped": dropped | missing, "saturated": saturated,
             "range_m": ranges, "gimbal_glitch": glitch, "interface_strength": np.where(cls == K.CRUST, strength, np.nan),
             "cos_refracted": cos_c, "interface_counts": np.where(cls == K.CRUST, amp1, np.nan)}
    return pings, truth


def _refracted_cosine(scene: Scene, hit: np.ndarray, beam_ned: np.ndarray, v_crust: np.ndarray) -> np.ndarray:
    """cos of the refracted angle in crust against the seafloor normal at the hits, over +-0.15 m (slabs and
    ledges included, cm-scale roughness averaged out); NaN beyond the critical angle."""
    h = 0.15
    z = scene.elevation(np.concatenate([hit[:, 0] + h, hit[:, 0] - h, hit[:, 0], hit[:, 0]]),
                        np.concatenate([hit[:, 1], hit[:, 1], hit[:, 1] + h, hit[:, 1] - h]))
    zx1, zx0, zy1, zy0 = np.split(z, 4)
    up = np.stack([-(zx1 - zx0) / (2 * h), -(zy1 - zy0) / (2 * h), np.ones(len(hit))], -1)
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    cos_w = np.clip(np.abs(beam_ned[:, 1] * up[:, 0] + beam_ned[:, 0] * up[:, 1] - beam_ned[:, 2] * up[:, 2]), 0.0, 1.0)
    sin_c = v_crust / WATER_M_S * np.sqrt(1.0 - cos_w ** 2)
    return np.where(sin_c < 1.0, np.sqrt(1.0 - np.minimum(sin_c, 1.0) ** 2), np.nan)


def _add_ringing(traces: np.ndarray, acoustics: Acoustics, rng: np.random.Generator) -> None:
    """Transmit ringing (the transducer's decaying 200 kHz tail) and reverberation at the start of each record."""
    if acoustics.ringing_counts <= 0 and acoustics.reverb_counts <= 0:
        return
    n = len(traces)
    k = np.arange(1200)
    ring = np.exp(-k / 200.0) * np.sin(2 * np.pi * PULSE_HZ / SAMPLE_RATE_HZ * k)     # ~100 us decay
    traces[:, :len(k)] += (acoustics.ringing_counts * rng.uniform(0.7, 1.3, n))[:, None] * ring[None, :]
    envelope = np.exp(-k / 400.0)
    traces[:, :len(k)] += (acoustics.reverb_counts * envelope[None, :] * rng.standard_normal((n, len(k)))).astype(np.float32)


def _gimbal_readings(roll_deg: np.ndarray, pitch_deg: np.ndarray, acoustics: Acoustics, rng: np.random.Generator):
    """What the encoders record: the true angles plus a reading error (so a gimbal at its stop reads a
    fraction of a degree past it), and ``gimbal_glitches_per_file`` readings far out of range or NaN."""
    read_roll = roll_deg + acoustics.gimbal_read_sd_deg * rng.standard_normal(len(roll_deg))
    read_pitch = pitch_deg + acoustics.gimbal_read_sd_deg * rng.standard_normal(len(pitch_deg))
    glitch = np.zeros(len(roll_deg), bool)
    if acoustics.gimbal_glitches_per_file and len(roll_deg):
        where = rng.choice(len(roll_deg), min(len(roll_deg), acoustics.gimbal_glitches_per_file), replace=False)
        glitch[where] = True
        read_roll[where[::2]] = -(15.0 + rng.uniform(1.0, 5.0, len(where[::2])))
        read_pitch[where[1::2]] = np.nan
    return read_roll, read_pitch, glitch


def _encoder(angle_deg: np.ndarray) -> np.ndarray:
    """A gimbal angle as recorded: degrees at the encoder's resolution, float32 (NaN stays NaN)."""
    return (np.rint(angle_deg / GIMBAL_STEP_DEG) * GIMBAL_STEP_DEG).astype(np.float32)


def swath_cells(scene: Scene, track: Track, cell_size_m: float = 0.1) -> dict[str, np.ndarray]:
    """True class and thickness of every 0.1 m cell the swath covers (global grid, floor(x / 0.1))."""
    step = np.linspace(track.time[0], track.time[-1], max(2, int(len(track.time) / 2)))
    pose = track.pose(step)
    sh, ch = np.sin(pose["heading"]), np.cos(pose["heading"])
    across = np.arange(-0.75, 0.75 + 1e-9, cell_size_m / 2)
    x = (pose["x"][:, None] + across[None, :] * ch[:, None]).ravel()
    y = (pose["y"][:, None] - across[None, :] * sh[:, None]).ravel()
    ix, iy = np.floor(x / cell_size_m).astype(np.int64), np.floor(y / cell_size_m).astype(np.int64)
    key = np.unique(np.stack([ix, iy], 1), axis=0)
    cx, cy = (key[:, 0] + 0.5) * cell_size_m, (key[:, 1] + 0.5) * cell_size_m
    cls, thickness, speed = scene.truth(cx, cy)
    visual = np.where(cls == K.BURIED, K.SEDIMENT, cls).astype(np.int8)
    return {"ix": key[:, 0].astype(np.int32), "iy": key[:, 1].astype(np.int32), "class": visual,
            "buried_crust": cls == K.BURIED,
            "thickness_mm": np.where(cls == K.CRUST, thickness * 1000, np.nan).astype(np.float32),
            "v_crust_m_s": speed.astype(np.float32)}


def expert_labels(cells: dict[str, np.ndarray], cell_size_m: float = 0.1, tolerance_m: float = 0.4) -> Labels:
    """Polygons as an expert draws them: smoothed, simplified outlines of the larger patches.

    Like an expert's, they are coarse: small pockets of another type inside a
    patch are drawn over, outlines cut corners, and the narrow band of a
    transition is left out (about a tenth of the labelled cells then carry
    another true class, as hand labels do).
    """
    from scipy import ndimage
    from skimage.measure import approximate_polygon, find_contours

    ix, iy = cells["ix"] - cells["ix"].min() + 2, cells["iy"] - cells["iy"].min() + 2
    shape = (ix.max() + 3, iy.max() + 3)
    polygons, classes = [], []
    for code in (K.SEDIMENT, K.NODULES, K.CRUST):       # later polygons win where they overlap
        mask = np.zeros(shape, bool)
        mask[ix[cells["class"] == code], iy[cells["class"] == code]] = True
        smooth = ndimage.gaussian_filter(mask.astype(float), 3.0)   # the expert sees patches, not cells
        components, count = ndimage.label(smooth > 0.5)
        for k in range(1, count + 1):
            part = components == k
            if part.sum() < 100:                            # below 1 m2: not worth drawing
                continue
            contours = find_contours(np.pad(part, 1).astype(float), 0.5)
            ring = max(contours, key=len) - 1.0
            ring = approximate_polygon(ring, tolerance_m / cell_size_m)
            if len(ring) < 4:
                continue
            xy = (ring + [cells["ix"].min() - 2 + 0.5, cells["iy"].min() - 2 + 0.5]) * cell_size_m
            if not np.allclose(xy[0], xy[-1]):
                xy = np.vstack([xy, xy[:1]])
            polygons.append([xy])
            classes.append(code)
    return Labels(polygons, np.asarray(classes, np.int8))


def _write_netcdf(path: Path, arrays: dict[str, np.ndarray], dim: str, attrs: dict | None = None) -> None:
    import h5netcdf

    with h5netcdf.File(path, "w") as nc:
        nc.dimensions = {dim: len(next(iter(arrays.values())))}
        for name, values in arrays.items():
            values = np.asarray(values)
            nc.create_variable(name, (dim,), data=values.astype(np.int8) if values.dtype == bool else values)
        for key, value in (attrs or {}).items():
            nc.attrs[key] = value


def simulate_cruise(out: str | Path, cruise: str, *, dives: int = 2, minutes: float = 5.0, seed: int = 0,
                    decimate: int = 1, labels: bool = False, drift_m_per_h: float = 0.0, las_every: int = 4,
                    acoustics: Acoustics | None = None, scene: Scene | None = None, scenario: str = "default",
                    progress: Progress | None = None, block: BlockPlan | None = None,
                    ping_format: str = "netcdf", systematic_errors: bool = False) -> Path:
    """Write ``out/<cruise>/`` (the ship's delivery) and ``out/<cruise>-truth/`` (ground truth).

    Dives alternate AUV transects (all crossing the scene centre) with, every
    third dive, an ROV following the crust ridge.  With ``labels``, the first
    two dives (training dive A and cross-validation dive B) get expert labels.
    Deterministic for a seed. With ``block`` (:class:`crustflow.simulate.block.BlockPlan`) every dive is an
    AUV transect of the block's parallel lines, and the block's polygon and truth are written too.
    ``scenario`` (``default`` or ``hard``, see :mod:`.scenario`) sets the scene, the attitude and the
    acoustics; ``acoustics`` and ``scene``, when given, replace the scenario's.
    ``ping_format`` ``"segy"`` writes the ping files as SEG-Y (with the ``[pings.segy]`` table in
    ``dive.toml``) instead of NetCDF; the pings are the same.
    ``systematic_errors`` draws the cruise's true mean crust sound speed and density from the method's
    spreads (:mod:`.systematic`): the echoes carry the drawn speed, and ``scene.json`` records the draw
    (``systematic``) for the truth's tonnes. Off: no draw, and the output is as without the option.
    """
    check_id(cruise, "--cruise", "cruise id")
    if ping_format not in PING_FORMATS:
        raise InputError("--ping-format", "value", f"expected one of {list(PING_FORMATS)}, got {ping_format!r}")
    progress = progress or (lambda message: None)
    chosen, scenario_scene, scenario_acoustics = named_scenario(scenario, seed=seed)
    scene = scene or scenario_scene
    acoustics = acoustics or scenario_acoustics
    draw = draw_systematic(seed) if systematic_errors else None
    if draw is not None:
        scene = with_systematic(scene, draw)
    root = Path(out) / cruise
    truth_dir = Path(out) / f"{cruise}-truth"
    root.mkdir(parents=True, exist_ok=True)
    truth_dir.mkdir(parents=True, exist_ok=True)
    write_cruise_toml(root / "cruise.toml", cruise, scene.crs)
    (truth_dir / "scene.json").write_text(json.dumps({"scene": scene.as_dict(), "acoustics": acoustics.__dict__,
                                                      "dives": dives, "minutes": minutes, "decimate": decimate,
                                                      "scenario": chosen.name, "drift_m_per_h": drift_m_per_h,
                                                      **({"block": block.__dict__} if block else {}),
                                                      **({"systematic": draw.as_dict()} if draw else {})}, indent=1))
    sample_rng = np.random.default_rng([seed, 999])
    tracks = []
    for d in range(dives):
        dive = f"{cruise}-D{d + 1:02d}"
        kind = "rov" if d % 3 == 2 and block is None else "auv"
        rng = np.random.default_rng([seed, d])
        if block is not None:
            track = block_track(scene, block, d, minutes, CRUISE_START + d * 86400.0, rng, drift_m_per_h=drift_m_per_h)
        else:
            track = plan_track(scene, d, kind, minutes, CRUISE_START + d * 86400.0, rng, drift_m_per_h=drift_m_per_h,
                               roll_scale=chosen.roll_scale)
        tracks.append(track)
        folder = root / dive
        (folder / "points").mkdir(parents=True, exist_ok=True)
        (folder / "pings").mkdir(exist_ok=True)
        write_dive_toml(folder / "dive.toml", dive, cruise, crs=scene.crs, kind=kind,
                        vehicle="Boss-A" if kind == "auv" else "Hyper-Dolphin", lever_arm_m=LEVER_ARM_M, water_m_s=WATER_M_S,
                        segy=SEGY_MAPPING if ping_format == "segy" else None)
        write_nav_csv(folder / "nav.csv", Nav(track.time, track.x_logged, track.y_logged, track.depth, track.altitude,
                                              track.roll, track.pitch, track.heading))
        starts = np.arange(track.time[0], track.time[-1], TILE_S)
        ping_truth = []
        for k, t0 in enumerate(starts):
            t1 = min(t0 + TILE_S, track.time[-1])
            tile = simulate_points(scene, track, t0, t1, decimate=decimate, frame0=int(round((t0 - track.time[0]) * FPS)))
            if len(tile):
                if las_every and k % las_every == las_every - 1:
                    write_las(folder / "points" / f"tile_{k:04d}.las", tile)
                else:
                    write_ply(folder / "points" / f"tile_{k:04d}.ply", tile)
            pings, truth = simulate_pings(scene, track, t0, t1, np.random.default_rng([seed, d, k]), acoustics,
                                          scatter_seed=seed * 7919 + d * 104729 + k, gimbal_sweep_deg=chosen.gimbal_sweep_deg)
            if len(pings):
                if ping_format == "segy":
                    write_segy_pings(folder / "pings" / f"pings_{k:04d}.sgy", pings, parse_mapping(SEGY_MAPPING, "simulator"))
                else:
                    write_pings_nc(folder / "pings" / f"pings_{k:04d}.nc", pings, compression=None)
                ping_truth.append(truth)
            progress(f"{dive}: minute {k + 1}/{len(starts)}: {len(tile):,} points, {len(pings):,} pings")
        cells = swath_cells(scene, track)
        if labels and d < 2:
            write_labels(folder / "labels.geojson", expert_labels(cells))
        _write_netcdf(truth_dir / f"{dive}_cells.nc", cells, "cell", {"cell_size_m": 0.1})
        _write_netcdf(truth_dir / f"{dive}_pings.nc", {k: np.concatenate([t[k] for t in ping_truth]) for k in ping_truth[0]},
                      "ping")
        _write_netcdf(truth_dir / f"{dive}_track.nc", {"time": track.time, "x": track.x, "y": track.y, "depth": track.depth,
                                                       "roll": track.roll, "pitch": track.pitch, "heading": track.heading},
                      "fix")
        (folder / "COMPLETE").touch()
    _write_samples(root / "samples.csv", truth_dir / "samples_truth.json", scene, tracks, sample_rng)
    if block is not None:
        progress("block truth: polygon, 0.5 m maps and tonnes")
        write_block_truth(truth_dir, scene, block, minutes,
                          **({"density_kg_m3": draw.density_kg_m3} if draw else {}))
    return root


def _write_samples(path: Path, truth_path: Path, scene: Scene, tracks: list[Track], rng: np.random.Generator) -> None:
    """7-30 crust samples within 10 m of the transects; measured thickness = truth + a normal error of sd 5 mm."""
    wanted = int(np.clip(4 * len(tracks) + 3, 7, 30))
    xs, ys, truth = [], [], []
    for _ in range(200 * wanted):
        if len(xs) == wanted:
            break
        track = tracks[rng.integers(len(tracks))]
        i = rng.integers(len(track.time))
        angle, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0, 9.5)
        x, y = track.x[i] + dist * np.cos(angle), track.y[i] + dist * np.sin(angle)
        cls, thickness, _ = scene.truth(np.array([x]), np.array([y]))
        if cls[0] == K.CRUST:
            xs.append(x)
            ys.append(y)
            truth.append(thickness[0] * 1000)
    measured = np.asarray(truth) + rng.normal(0, 5.0, len(truth))
    depth = -scene.elevation(np.asarray(xs), np.asarray(ys), large=True)
    ids = [f"S{k + 1:02d}" for k in range(len(xs))]
    write_samples_csv(path, ids, xs, ys, depth, measured)
    truth_path.write_text(json.dumps({"sample_id": ids, "thickness_mm_true": list(map(float, truth))}))
