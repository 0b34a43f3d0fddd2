"""Crust thickness of a frame of pings (thesis 3.3, method.md §3 steps 1-6), one function per step."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import xarray as xr

from .. import geometry
from ..config import Config
from . import _kernels, filters, footprint, picking
from .csd import csd_envelope, first_echo
from .pose import check_pose


@dataclass
class Pose:
    """Navigation of a dive (degrees as in nav.csv) and the probe's mounting and gimbal range (dive.toml)."""

    time: np.ndarray
    nav: dict[str, np.ndarray]       # x, y, depth, roll, pitch, heading
    lever_arm_m: tuple[float, float, float]
    water_m_s: float
    gimbal_range_deg: tuple[float, float] = (15.0, 45.0)
    # (t_min, t_max) of each stretch of the navigation that ingest found frozen at one position (its fixes repeat
    # the first one's): a ping inside has no position of its own
    held: tuple[tuple[float, float], ...] = ()


@dataclass
class Echoes:
    """Step 1: the region of interest of each ping and its CSD envelope, with the record's flags."""

    roi_start: np.ndarray
    onset_row: np.ndarray
    csd: np.ndarray                  # (ping, row)
    dropped: np.ndarray
    saturated: np.ndarray
    empty: np.ndarray
    v_res_m: float


@dataclass
class Region:
    """Step 2: the median-filtered frame, its Otsu/closed signal region, its top and bottom, the seafloor peak."""

    frame: np.ndarray                # (row, ping)
    binary: np.ndarray
    top: np.ndarray
    bottom: np.ndarray
    peak_row: np.ndarray             # -1 where no seafloor echo
    seafloor_twt_s: np.ndarray


def band_filter(amplitude: np.ndarray, pulse: np.ndarray, fs: float, config: Config) -> Echoes:
    """Step 1: first strong echo, region of interest, one-sample spikes removed (not in method.md: a spike's
    CSD response looks like an echo), CSD envelope (method.md §3.1)."""
    onset, dropped, saturated, empty = first_echo(amplitude, max(2, len(pulse)), config=config)
    roi_start = np.maximum(onset - config.roi_lead_samples, 0)
    if config.despike_ratio > 0:
        # only the region of interest (and the window past it) reaches the CSD: despike that piece
        clean = np.empty((len(amplitude), config.roi_samples + config.csd_window_samples + 1), np.float32)
        _kernels.despike_window(np.ascontiguousarray(amplitude), roi_start - 1, config.despike_ratio,
                                config.despike_floor_counts, clean)
        csd = csd_envelope(clean, np.ones(len(amplitude), np.int64), pulse, config, fs)
    else:
        csd = csd_envelope(amplitude, roi_start, pulse, config, fs)
    v_res_m = config.csd_x_shift * config.sound_speed_crust_m_s / (2 * fs)                 # eq. 3.12
    return Echoes(roi_start, (onset - roi_start) // config.csd_x_shift, csd, dropped, saturated, empty, v_res_m)


def signal_region(echoes: Echoes, usable: np.ndarray, fs: float, record_delay_s: float, config: Config) -> Region:
    """Step 2: 3x3 median, Otsu of the log frame, closing, top/bottom boundaries, seafloor peak below the top."""
    csd, n = echoes.csd, len(echoes.csd)
    frame = filters.median_filter(csd, (3, 3)).T                             # (row, ping); 3x3 is symmetric
    logf = np.log10(frame + 1.0)
    level = filters.otsu_threshold(logf, usable) if usable.sum() > 1 else np.inf
    binary = filters.binary_closing(logf.T > level, (config.closing_pings, config.closing_rows)).T
    min_run = max(1, int(round(config.min_run_mm / 1000 / echoes.v_res_m)))
    top, bottom = np.empty(n, np.int64), np.empty(n, np.int64)
    _kernels.signal_bounds(np.ascontiguousarray(binary), usable, min_run, top, bottom)
    # The envelope of a window-W correlation rises W samples before the echo onset, so the seafloor peak is
    # searched over one pulse length plus one window below the top boundary, and never above one window
    # before the first strong echo (at high noise the region can begin in noise).
    search_rows = max(1, int(round((config.pulse_length_s * fs + config.csd_window_samples) / config.csd_x_shift)))
    window_rows = config.csd_window_samples // config.csd_x_shift
    peak_row = np.full(n, -1)
    peak_sub = np.full(n, np.nan)
    # A weak echo (sediment beside crust) can stay under the frame's Otsu level: where the record has a first
    # strong echo (not ``empty``) but no signal region, the peak is searched from that echo.
    start = np.maximum(np.maximum(top, 0), echoes.onset_row - window_rows)
    _kernels.seafloor_peaks(csd, start, search_rows, usable, peak_row, peak_sub)
    twt = (echoes.roi_start + peak_sub * config.csd_x_shift) / fs + record_delay_s
    return Region(frame, binary, top, bottom, peak_row, np.where(peak_row >= 0, twt, np.nan))


def held_pings(ping_time: np.ndarray, held: tuple[tuple[float, float], ...], fix_time: np.ndarray) -> np.ndarray:
    """Per ping: inside a frozen stretch of the navigation, after its first fix (the last true position) and
    before the first fix after its last (``fix_time``: the navigation's times); a ping between its last held fix
    and that one is interpolated from the held position, up to the whole drift of the stretch off."""
    inside = np.zeros(len(ping_time), bool)
    for t_min, t_max in held:
        after = np.searchsorted(fix_time, t_max, side="right")
        t_end = fix_time[after] if after < len(fix_time) else np.inf
        inside |= (ping_time > t_min) & (ping_time < t_end)
    return inside


def ping_footprints(region: Region, ping_time: np.ndarray, gimbal_roll_deg: np.ndarray, gimbal_pitch_deg: np.ndarray,
                    pose: Pose, terrain: footprint.Terrain | None, config: Config) -> dict[str, np.ndarray]:
    """Step 3: the footprint of every ping with a pose: the echo's hit point where the seafloor echo was timed,
    else the beam's intersection with the terrain; the seafloor normal there and the refraction cosines."""
    p6 = geometry.interpolate_pose(pose.time, pose.nav, ping_time)
    checked = check_pose(gimbal_roll_deg, gimbal_pitch_deg, pose.gimbal_range_deg, tolerance_deg=config.pose_clip_tolerance_deg,
                         attitude_deg={k: np.degrees(p6[k]) for k in ("roll", "pitch", "heading")})
    bad = checked.bad_pose | held_pings(ping_time, pose.held, pose.time)
    good = ~bad
    gr, gp = np.radians(np.nan_to_num(checked.gimbal_roll_deg)), np.radians(np.nan_to_num(checked.gimbal_pitch_deg))
    args = [np.nan_to_num(p6[k]) for k in ("x", "y", "depth", "roll", "pitch", "heading")]
    echo = good & (region.peak_row >= 0)
    hit = geometry.hit_xyz(*args, gr, gp, pose.lever_arm_m, np.where(echo, region.seafloor_twt_s, 0.0), pose.water_m_s)
    hit[~echo] = np.nan
    source = np.where(echo, footprint.FOOTPRINT_SOURCES["echo"], footprint.FOOTPRINT_SOURCES["none"]).astype(np.int8)
    beam_ned = geometry.beam_ned(*args[3:], gr, gp)
    beam = np.stack([beam_ned[:, 1], beam_ned[:, 0], -beam_ned[:, 2]], -1)                # x east, y north, z up
    normal = np.full((len(ping_time), 3), np.nan)
    if terrain is not None:
        probe_ned = geometry.probe_ned(*args, pose.lever_arm_m)
        probe = np.stack([probe_ned[:, 1], probe_ned[:, 0], -probe_ned[:, 2]], -1)
        need = np.flatnonzero(good & ~echo)
        hit[need] = footprint.beam_terrain_hit(probe[need], beam[need], terrain)
        source[need[np.isfinite(hit[need, 0])]] = footprint.FOOTPRINT_SOURCES["terrain"]
        at = np.isfinite(hit[:, 0])
        normal[at] = footprint.seafloor_normal(terrain, hit[at, 0], hit[at, 1])
    cos_w, cos_c = footprint.refracted_cosines(beam, np.where(np.isfinite(normal), normal, [0.0, 0.0, 1.0]),
                                               pose.water_m_s, config.sound_speed_crust_m_s)
    known = np.isfinite(normal[:, 0])
    return {"hit": hit, "source": source, "echo": echo, "pose_clipped": checked.pose_clipped & good, "bad_pose": bad,
            "normal": normal, "cos_incidence": np.where(known, cos_w, np.nan),
            "cos_refracted": np.where(known & config.refraction, cos_c, 1.0)}


def depth_profiles(echoes: Echoes, region: Region, echo: np.ndarray, config: Config) -> dict[str, np.ndarray]:
    """Step 4: each ping's envelope below its seafloor peak in rows of V_res, a ~5 mm median, the attenuation
    correction (eq. 3.13) inside the signal region, and the ping's noise floor before its echo."""
    csd, v_res_m, n = echoes.csd, echoes.v_res_m, len(echoes.csd)
    rows = csd.shape[1]
    lead_rows = 8
    depth_rows = lead_rows + int(np.ceil(config.thickness_max_mm / 1000 / v_res_m)) + 8
    depth_m = (np.arange(depth_rows) - lead_rows) * v_res_m
    peak = np.where(echo, region.peak_row, 0)
    profiles = np.empty((depth_rows, n))          # csd[p, peak - lead + r], 0 outside the record or without an echo
    _kernels.depth_window(np.ascontiguousarray(csd), peak - lead_rows, np.asarray(echo, np.bool_), profiles)
    size_rows = max(1, int(round(config.median_filter_mm / 1000 / v_res_m)) | 1)
    filtered = filters.median_filter(profiles, (size_rows, 1))
    quiet_rows = max(1, (config.roi_lead_samples - config.csd_window_samples) // config.csd_x_shift)
    return {"depth_m": depth_m, "lead_rows": lead_rows, "raw": profiles, "filtered": filtered,
            "top_m": np.where(echo, (region.top - peak) * v_res_m, 0.0),
            "bottom_m": np.where(echo, (region.bottom - peak) * v_res_m, 0.0),
            "noise_floor": np.median(csd[:, :quiet_rows], axis=1) + 1e-9, "quiet": csd[:, :quiet_rows]}


def attenuation_corrected(values: np.ndarray, columns: np.ndarray, profiles: dict, config: Config) -> np.ndarray:
    """Eq. 3.13, ``g 10^(2 alpha (z - z_top) / 20)``, inside the signal region only (it would amplify noise below)."""
    depth = profiles["depth_m"][:, None]
    top, bottom = profiles["top_m"][columns][None, :], profiles["bottom_m"][columns][None, :]
    inside = (depth >= top) & (depth <= bottom)
    return np.where(inside, values * 10 ** (2 * config.attenuation_db_cm * (depth - top) * 100 / 20), values)


def spatial_frame(hit: np.ndarray, echo: np.ndarray, profiles: dict, config: Config, *, corrected: bool = True
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 3 (second half): the trace of the echo hit points resampled every ``trace_step_m`` by nearest
    neighbour, giving (spatial frame (depth, trace), ping of each column, trace distance of each ping); with
    ``corrected``, attenuation-corrected (eq. 3.13)."""
    from scipy.spatial import cKDTree

    idx = np.flatnonzero(echo)
    trace = np.full(len(echo), np.nan)
    column_ping = np.empty(0, np.int64)
    if len(idx) >= 2:
        trace[idx] = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(hit[idx], axis=0), axis=1))]
        grid = np.arange(0.0, trace[idx[-1]] + 1e-9, config.trace_step_m)
        _, nearest = cKDTree(trace[idx, None]).query(grid[:, None])
        column_ping = idx[nearest]
    raw = profiles["raw"][:, column_ping]
    if raw.size:
        size_rows = max(1, int(round(config.median_filter_mm / 1000 / (profiles["depth_m"][1] - profiles["depth_m"][0]))) | 1)
        size_cols = max(1, int(round(config.median_filter_mm / 1000 / config.trace_step_m)) | 1)
        raw = filters.median_filter(raw, (size_rows, size_cols))
    return (attenuation_corrected(raw, column_ping, profiles, config) if corrected else raw), column_ping, trace


def interface(spatial: np.ndarray, column_ping: np.ndarray, trace: np.ndarray, classes: np.ndarray, profiles: dict,
              candidates: np.ndarray, picker: str, config: Config, *, cos_refracted: np.ndarray | None = None
              ) -> dict[str, np.ndarray]:
    """Step 5: depth peaks, the frame's track of the interface (crust columns, and separately the second layer
    under non-crust ground), each ping's pick refined on its own profile; silent where the track has no support.
    ``cos_refracted`` (per ping) lets the stacked picker stack at depth normal to the seafloor."""
    depth_m = profiles["depth_m"]
    allowed = (depth_m >= config.thickness_min_mm / 1000) & (depth_m <= config.thickness_max_mm / 1000)
    n = len(classes)
    corrected = attenuation_corrected(profiles["filtered"], np.arange(n), profiles, config)
    own_peaks = picking.peak_map(corrected, allowed, config.prominence_rows)
    if picker == "stacked":
        return picking.stacked_interface(spatial, column_ping, trace, classes, profiles, candidates, config,
                                         own=(corrected, own_peaks), cos_refracted=cos_refracted)
    # Unlike method.md §3.6 the candidates may lie below the Otsu bottom boundary (which often ends above a weak,
    # attenuated interface); only the attenuation correction stops there.
    col_class = classes[column_ping]
    crust_cols = col_class == 0
    peaks = picking.peak_map(spatial, allowed, config.prominence_rows)
    crust_rows = picking.pick_frame(peaks * crust_cols[None, :], allowed, picker, config)
    other_rows = picking.pick_frame(peaks * (~crust_cols & (col_class > 0))[None, :], allowed, picker, config)
    support = picking.track_support(crust_rows, crust_cols, config)
    crust_rows = np.where(support >= config.min_track_support, crust_rows, -1)
    col_rows = np.where(crust_cols, crust_rows, other_rows)
    if len(column_ping) == 0:
        empty = np.full(n, np.nan)
        return {"depth_mm": empty, "snr": empty.copy(), "ratio": empty.copy(), "own_snr": empty.copy(),
                "reason": np.where(candidates, 4, 0).astype(np.int8),
                "picked_row": np.empty(0, int), "spatial": spatial}
    column_of = np.clip(np.rint(np.nan_to_num(trace) / config.trace_step_m).astype(np.int64), 0, len(column_ping) - 1)
    depth_mm, snr, ratio, reason = picking.refine_pings(col_rows, column_of, candidates, own_peaks, profiles["filtered"],
                                                        corrected, profiles["noise_floor"], profiles["lead_rows"],
                                                        depth_m[1] - depth_m[0], config)
    return {"depth_mm": depth_mm, "snr": snr, "ratio": ratio, "reason": reason, "own_snr": snr,
            "picked_row": np.where(crust_cols, crust_rows, -1), "spatial": spatial}


def section_thickness(amplitude: np.ndarray, ping_time: np.ndarray, gimbal_roll_deg: np.ndarray,
                      gimbal_pitch_deg: np.ndarray, pulse: np.ndarray, sample_rate_hz: float, record_delay_s: float,
                      pose: Pose, footprint_class: Callable[[np.ndarray, np.ndarray], np.ndarray],
                      config: Config | None = None, *, picker: str | None = None,
                      terrain: footprint.Terrain | None = None) -> tuple[xr.Dataset, xr.Dataset]:
    """Thickness per ping of one frame, and the intermediate frames.

    Parameters
    ----------
    amplitude : (ping, sample) int16
    ping_time, gimbal_roll_deg, gimbal_pitch_deg : (ping,), the gimbal as recorded (checked here per ping)
    pulse : reference waveform at ``sample_rate_hz``
    pose : the dive's navigation, probe mounting and gimbal range
    footprint_class : (x, y) -> class code per footprint (0 crust, 1 nodules, 2 sediment, -1 unknown)
    picker : "hough" (thesis, eq. 3.14-3.15) or "viterbi"; default from config
    terrain : seafloor elevation from the point cloud, for footprints without an echo and the seafloor normal

    Returns
    -------
    pings : Dataset over ``ping`` (see :func:`ping_table`)
    frames : Dataset with the CSD frame, the binary signal region and the spatial frame

    References
    ----------
    Thesis section 3.3, eqs. 3.12-3.15; method.md §3.
    """
    config = config or Config()
    picker = picker or config.picker
    echoes = band_filter(amplitude, pulse, sample_rate_hz, config)
    region = signal_region(echoes, ~(echoes.dropped | echoes.empty), sample_rate_hz, record_delay_s, config)
    feet = ping_footprints(region, ping_time, gimbal_roll_deg, gimbal_pitch_deg, pose, terrain, config)
    classes = np.full(len(ping_time), -1, np.int8)
    at = np.isfinite(feet["hit"][:, 0])
    if at.any():
        classes[at] = footprint_class(feet["hit"][at, 0], feet["hit"][at, 1])
    feet["class_boundary"] = footprint.class_boundary(feet["hit"], classes, footprint_class, config.class_boundary_m)
    profiles = depth_profiles(echoes, region, feet["echo"], config)
    spatial, column_ping, trace = spatial_frame(feet["hit"], feet["echo"], profiles, config, corrected=picker != "stacked")
    picks = interface(spatial, column_ping, trace, classes, profiles, feet["echo"] & (classes >= 0), picker, config,
                      cos_refracted=feet["cos_refracted"])
    pings = ping_table(ping_time, echoes, region, feet, classes, picks, picker, config)
    frames = xr.Dataset(   # kept for the figures; single precision halves what each section writes
        {"csd": (("row", "frame_ping"), region.frame.astype(np.float32)), "signal_region": (("row", "frame_ping"), region.binary),
         "spatial": (("depth", "trace"), spatial.astype(np.float32)), "column_ping": ("trace", column_ping),
         "picked_row": ("trace", picks["picked_row"])},
        coords={"depth_m": ("depth", profiles["depth_m"]), "trace_m": ("trace", np.arange(len(column_ping)) * config.trace_step_m)})
    return pings, frames


def ping_table(ping_time: np.ndarray, echoes: Echoes, region: Region, feet: dict, classes: np.ndarray, picks: dict,
               picker: str, config: Config) -> xr.Dataset:
    """Step 6: per ping, thickness normal to the seafloor (crust footprints only, not those at a class boundary
    without their own crust echo), the vertical column, the calibrated quality, why a crust ping has none, the
    buried-crust flag and the ping's flags."""
    crust = classes == 0
    path_mm = np.where(crust, picks["depth_mm"], np.nan)
    thickness_mm = footprint.normal_thickness(path_mm, feet["cos_refracted"])
    normal = np.where(np.isfinite(feet["normal"]), feet["normal"], [0.0, 0.0, 1.0])
    reason = np.where(crust, picks["reason"], 1).astype(np.int8)
    reason[crust & ~feet["echo"]] = 2
    reason[feet["bad_pose"]] = 3
    reason[crust & (reason == 0) & ~np.isfinite(thickness_mm)] = 6
    ambiguous = boundary_without_own_echo(crust & (reason == 0) & np.isfinite(thickness_mm), feet["class_boundary"],
                                          picks, config)
    thickness_mm[ambiguous], reason[ambiguous] = np.nan, 7
    second = np.where(~crust & (classes > 0), picks["depth_mm"], np.nan)
    buried = buried_layer(second, picks["ratio"], classes, feet["echo"], config)
    flags = {"flag_values": [-1, 0, 1, 2], "flag_meanings": "unknown crust nodules sediment"}
    quality = np.where(np.isfinite(thickness_mm), picks["snr"], np.nan)
    typical = np.nanmedian(quality) if np.isfinite(quality).any() else np.nan
    pings = xr.Dataset(
        {"hit_x": ("ping", feet["hit"][:, 0], {"units": "m"}), "hit_y": ("ping", feet["hit"][:, 1], {"units": "m"}),
         "hit_z": ("ping", feet["hit"][:, 2], {"units": "m"}),
         "footprint_class": ("ping", classes, flags),
         "footprint_source": ("ping", feet["source"], {"flag_values": list(footprint.FOOTPRINT_SOURCES.values()),
                                                       "flag_meanings": " ".join(footprint.FOOTPRINT_SOURCES)}),
         "thickness_mm": ("ping", thickness_mm, {"units": "mm", "long_name": "crust thickness normal to the seafloor"}),
         "column_mm": ("ping", footprint.vertical_column(thickness_mm, normal), {"units": "mm", "long_name": "vertical crust column"}),
         "quality": ("ping", quality,
                     {"long_name": "interface SNR over the ping's noise floor (see README for the error per band)"}),
         "quality_relative": ("ping", quality / typical,
                              {"long_name": "quality over the median quality of the frame's picks (a weak pick among "
                                            "strong ones is doubtful, see README)"}),
         "no_thickness_reason": ("ping", np.where(np.isfinite(thickness_mm), 0, reason).astype(np.int8),
                                 {"flag_values": list(picking.REASONS), "flag_meanings": "; ".join(picking.REASONS.values())}),
         "stack_length_m": ("ping", np.where(np.isfinite(thickness_mm), picks.get("stack_length_m", np.nan), np.nan),
                            {"units": "m", "long_name": "trace length the stacked picker averaged for this pick"}),
         "buried_crust": ("ping", buried), "seafloor_twt_s": ("ping", region.seafloor_twt_s, {"units": "s"}),
         "cos_incidence": ("ping", feet["cos_incidence"]),
         "dropped": ("ping", echoes.dropped), "saturated": ("ping", echoes.saturated),
         "empty": ("ping", echoes.empty | (~echoes.dropped & (region.peak_row < 0))),
         "pose_clipped": ("ping", feet["pose_clipped"]), "bad_pose": ("ping", feet["bad_pose"])},
        coords={"time": ("ping", ping_time, {"units": "s"})},
        attrs={"picker": picker, "v_res_m": echoes.v_res_m, **config.as_record()})
    pings.attrs["config"] = dict(pings.attrs["config"])
    return pings


def boundary_without_own_echo(measured: np.ndarray, boundary: np.ndarray, picks: dict, config: Config) -> np.ndarray:
    """Measured crust pings at a class boundary whose thickness is not their own crust echo (reason 7).

    A footprint in a crust cell within ``class_boundary_m`` of a nodule or sediment cell may lie on the other
    ground: there it has no interface echo of its own, and the stacked picker would give it its crust
    neighbours' depth. Such a ping keeps its thickness only where its own profile near the pick stands
    ``min_echo_snr`` over its noise floor, and is not as strong against the seafloor echo as a buried layer
    under sediment (``buried_min_quality``; a crust interface, attenuated through the crust, is far weaker:
    under 0.12 on 99 % of the simulated crust picks).
    """
    own = np.nan_to_num(picks["own_snr"], nan=0.0) >= config.min_echo_snr
    buried_like = np.nan_to_num(picks["ratio"], nan=0.0) >= config.buried_min_quality
    return measured & boundary & (~own | buried_like)


def buried_layer(second_mm: np.ndarray, quality: np.ndarray, classes: np.ndarray, found: np.ndarray,
                 config: Config, *, max_step_mm: float = 2.0) -> np.ndarray:
    """Non-crust pings over a consistent second layer (possible buried crust).

    A ping qualifies when its second echo is strong (secondary / primary amplitude >= ``buried_min_quality``:
    diffuse scatter under sediment is a few percent of the seafloor echo) and continues its neighbour's
    depth within ``max_step_mm``; the flag is raised only where such pings make up at least
    ``buried_min_fraction`` of a run of consecutive non-crust pings.
    """
    n = len(classes)
    strong = found & (classes > 0) & np.isfinite(second_mm) & (np.nan_to_num(quality) >= config.buried_min_quality)
    continuous = np.zeros(n, bool)
    idx = np.flatnonzero(strong)
    if len(idx) >= 2:
        close = np.abs(np.diff(second_mm[idx])) <= max_step_mm
        continuous[idx[1:][close]] = True
        continuous[idx[:-1][close]] = True
    flagged = np.zeros(n, bool)
    non_crust = found & (classes > 0)
    edges = np.flatnonzero(np.diff(np.r_[0, non_crust.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):                 # runs of consecutive non-crust pings
        run = slice(start, stop)
        if continuous[run].sum() >= config.buried_min_fraction * (stop - start):
            flagged[run] = continuous[run]
    return flagged
