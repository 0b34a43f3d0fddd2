"""Plausibility of ship files that parse but cannot be right (issue #15).

A file can be well formed and still be wrong: a record delay that puts the seafloor
hundreds of kilometres away, a pulse of zeros, a tile or ping file from another day or
another place. Each check here raises an :class:`~crustflow.errors.InputError` naming the
file and the field, so the file is quarantined and said, instead of being processed into
a wrong (or unbounded) result. The thresholds are fields of the cruise's :class:`~crustflow.config.Config`
(``max_probe_range_m``, ``max_track_distance_m``, ...), which each error names beside its value.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import Config
from ..errors import InputError

# sound in sea water is no slower (dive.toml's [sound].water_m_s is held to 1400-1600 m/s): a fact of the water,
# not a threshold; the record delay's limit is the probe's range there and back at this speed
SLOWEST_WATER_M_S = 1400.0
TRACK_SAMPLE = 4096            # points of a tile checked against the track (a spread sample, not every point)


def check_probe(path: Path, *, record_delay_s: float, pulse_frequency_hz: float, pulse: np.ndarray | None,
                config: Config) -> None:
    """Record delay within the probe's range (``max_probe_range_m``), pulse frequency within the CSD band, a pulse
    with energy."""
    longest_delay_s = 2 * config.max_probe_range_m / SLOWEST_WATER_M_S     # 28.6 ms at 20 m
    if not 0.0 <= record_delay_s <= longest_delay_s:
        raise InputError(path, "attribute 'record_delay_s'",
                         f"expected 0 to {longest_delay_s * 1e3:.1f} ms (an echo within {config.max_probe_range_m:g} m "
                         f"of the probe, max_probe_range_m), got {float(record_delay_s):g} s")
    low, high = config.csd_band_low_hz, config.csd_band_high_hz
    if not low <= pulse_frequency_hz <= high:
        raise InputError(path, "attribute 'pulse_frequency_hz'",
                         f"expected a frequency inside the processing band ({low:g}-{high:g} Hz), got {float(pulse_frequency_hz):g}")
    if pulse is not None:
        energy = float(np.sum(np.square(pulse, dtype=np.float64)))
        if not energy > 0.0:
            raise InputError(path, "variable 'pulse'", "expected a reference waveform with energy, got all zeros")


def check_in_nav_time(path: Path, what: str, t_min: float, t_max: float, nav_t0: float, nav_t1: float, *,
                      config: Config) -> None:
    """The file's time span lies within the navigation's (give or take ``max_outside_nav_s``)."""
    margin_s = config.max_outside_nav_s
    if t_min < nav_t0 - margin_s or t_max > nav_t1 + margin_s:
        raise InputError(path, f"{what} times", f"expected times within the navigation's {nav_t0:.1f}-{nav_t1:.1f} s "
                         f"(± {margin_s:g} s, max_outside_nav_s), got {float(t_min):.1f}-{float(t_max):.1f} s "
                         f"({_offset(t_min, t_max, nav_t0, nav_t1)})")


def _offset(t_min: float, t_max: float, nav_t0: float, nav_t1: float) -> str:
    off = max(nav_t0 - t_min, t_max - nav_t1)
    return f"{off / 3600:.1f} h outside" if off > 3600 else f"{off:.0f} s outside"


def check_near_track(path: Path, x: np.ndarray, y: np.ndarray, nav_x: np.ndarray, nav_y: np.ndarray, *,
                     config: Config, time: np.ndarray | None = None, nav_time: np.ndarray | None = None) -> None:
    """A spread sample of the tile's points lies within ``max_track_distance_m`` of the logged track:
    of the vehicle's position at each point's time when the points have times (position and time must
    agree), else of the nearest fix."""
    step = max(1, len(x) // TRACK_SAMPLE)
    xs, ys = x[::step], y[::step]
    if time is not None and nav_time is not None:
        ts = time[::step]
        distance = np.hypot(xs - np.interp(ts, nav_time, nav_x), ys - np.interp(ts, nav_time, nav_y))
    else:
        from scipy.spatial import cKDTree

        distance, _ = cKDTree(np.column_stack([nav_x, nav_y])).query(np.column_stack([xs, ys]))
    far = distance > config.max_track_distance_m
    if far.any():
        i = int(np.argmax(far)) * step
        raise InputError(path, f"point {i}", f"expected points within {config.max_track_distance_m:g} m of the dive's "
                         f"track (max_track_distance_m), got one {float(distance.max()):,.0f} m away "
                         f"({int(far.sum())} of {len(far)} checked points)")


def check_near_seafloor(path: Path, z: np.ndarray, time: np.ndarray, nav_time: np.ndarray, nav_depth: np.ndarray,
                        nav_altitude: np.ndarray, *, config: Config) -> None:
    """The tile's points lie within ``max_seafloor_offset_m`` of the seafloor the navigation gives at their
    times, ``-(depth + altitude)`` (elevation, m, negative below sea level), as a median over a spread sample
    of :data:`TRACK_SAMPLE` points: single outliers (a fish, a rock) do not reject a tile, a tile whose z has
    another sign, unit or datum does. ``time`` is each point's own or, for untimed tiles, its nearest fix's."""
    step = max(1, len(z) // TRACK_SAMPLE)
    zs = np.asarray(z[::step], float)
    seafloor = -(np.interp(time[::step], nav_time, nav_depth) + np.interp(time[::step], nav_time, nav_altitude))
    offset, limit_m = float(np.median(zs - seafloor)), config.max_seafloor_offset_m
    if abs(offset) <= limit_m:
        return
    found, expected = float(np.median(zs)), float(np.median(seafloor))
    flipped = abs(float(np.median(-zs - seafloor))) <= limit_m
    hint = ("; the sign of z is flipped? z is an elevation, negative below sea level" if flipped
            else "; z in another unit or vertical datum than the navigation's depth?")
    raise InputError(path, "field 'z'", f"expected points on the seafloor the navigation gives, z = -(depth + altitude) "
                     f"= {expected:.1f} m (median; within {limit_m:g} m, max_seafloor_offset_m), got a median z of "
                     f"{found:.1f} m, {offset:+.1f} m off{hint}")


def reaches_into(times: np.ndarray, t0: float, t1: float, tolerance_s: float) -> bool:
    """Whether any of ``times`` lies more than ``tolerance_s`` inside the range ``t0``-``t1``."""
    return bool(np.any((times > t0 + tolerance_s) & (times < t1 - tolerance_s)))


def time_ranges_overlap(times: np.ndarray, t0: float, t1: float, tolerance_s: float) -> bool:
    """Whether a file of these item ``times`` and another whose items span ``t0``-``t1`` hold items of one time:
    an item of either lies more than ``tolerance_s`` inside the other's range (files that only touch, sharing
    their boundary instant, do not overlap; a file inside another does, however short)."""
    b0, b1 = float(times.min()), float(times.max())
    return reaches_into(times, t0, t1, tolerance_s) or reaches_into(np.array([t0, t1]), b0, b1, tolerance_s)


def same_place_share(x: np.ndarray, y: np.ndarray, other_x: np.ndarray, other_y: np.ndarray, *,
                     within_m: float) -> float:
    """The share of a spread sample of points (x, y) with a point of the other set within ``within_m``
    (``same_place_m``)."""
    if len(x) == 0 or len(other_x) == 0:
        return 0.0
    from scipy.spatial import cKDTree

    step = max(1, len(x) // TRACK_SAMPLE)
    distance, _ = cKDTree(np.column_stack([other_x, other_y])).query(
        np.column_stack([x[::step], y[::step]]), distance_upper_bound=within_m)
    return float(np.mean(np.isfinite(distance)))


def check_labels_near_track(path: Path, labels, nav_x: np.ndarray, nav_y: np.ndarray, crs: str, *, config: Config,
                            read_as_lonlat: bool = False) -> None:
    """Some label polygon lies over the dive's track: a vertex within ``max_track_distance_m`` of a fix, or a
    fix inside a polygon. Labels of another dive, or in another CRS, would label no cell (``train`` would find
    none) and are rejected here, where the file can be named."""
    from scipy.spatial import cKDTree

    xy = labels.vertices()
    if len(xy) == 0:
        return
    step = max(1, len(nav_x) // (16 * TRACK_SAMPLE))
    fixes = np.column_stack([nav_x[::step], nav_y[::step]])
    distance, _ = cKDTree(fixes).query(xy, distance_upper_bound=config.max_track_distance_m)
    if np.isfinite(distance).any() or (labels.label_points(fixes[:, 0], fixes[:, 1]) >= 0).any():
        return
    swapped = bool(np.all(np.abs(xy[:, 0]) <= 90.0) and np.all(np.abs(xy[:, 1]) <= 180.0))
    if read_as_lonlat or swapped:
        hint = (f"{'; read as WGS84 longitude/latitude (RFC 7946) and projected' if read_as_lonlat else ''}: WGS84 "
                f"degrees in [latitude, longitude] order? GeoJSON positions are [longitude, latitude]")
    else:
        hint = ": labels of another dive, or in another CRS?"
    raise InputError(path, "coordinates", f"expected polygons in the dive CRS {crs} over the dive's track (x "
                     f"{nav_x.min():.0f}-{nav_x.max():.0f}, y {nav_y.min():.0f}-{nav_y.max():.0f} m), got none within "
                     f"{config.max_track_distance_m:g} m of it (max_track_distance_m; polygons x "
                     f"{xy[:, 0].min():.6g}-{xy[:, 0].max():.6g}, y {xy[:, 1].min():.6g}-{xy[:, 1].max():.6g}){hint}")


def check_same_crs(path: Path, dive_crs: str, cruise_crs: str | None) -> None:
    """A dive's CRS equals the cruise's when the cruise names one."""
    if cruise_crs is None:
        return
    import pyproj

    if not pyproj.CRS.from_user_input(dive_crs).equals(pyproj.CRS.from_user_input(cruise_crs)):
        raise InputError(path, "[dive].crs", f"expected the cruise's CRS {cruise_crs!r} (cruise.toml), got {dive_crs!r}")


def items_held(path: Path, kind: str) -> int | None:
    """How many pings or points a rejected file holds, as far as its header says; None when even that is
    unreadable. Said with the file in the summary's ``missing`` list, so a reader sees what was lost."""
    try:
        if kind == "pings":
            import h5netcdf

            with h5netcdf.File(path, "r") as nc:
                return int(nc.dimensions["ping"].size)
        if kind == "points" and path.suffix.lower() == ".ply":
            with open(path, "rb") as stream:
                head = stream.read(1 << 16)
            for line in head.split(b"end_header")[0].splitlines():
                words = line.split()
                if words[:2] == [b"element", b"vertex"] and len(words) == 3:
                    return int(words[2])
        if kind == "points":
            import laspy

            with laspy.open(path) as las:
                return int(las.header.point_count)
    except Exception:  # noqa: BLE001 - a best-effort count of a file already known to be broken
        return None
    return None


def shared_range(a0: float, a1: float, b0: float, b1: float) -> tuple[float, float]:
    """(start, end) of the time two ranges share (end before start when they are apart)."""
    return max(a0, b0), min(a1, b1)


def shared_time_s(a0: float, a1: float, b0: float, b1: float) -> float:
    """Length of the time two ranges share (0 when they are apart)."""
    s0, s1 = shared_range(a0, a1, b0, b1)
    return max(0.0, s1 - s0)


def dives_overlap(time: np.ndarray, x: np.ndarray, y: np.ndarray, vehicle: str, other_time: np.ndarray,
                  other_x: np.ndarray, other_y: np.ndarray, other_vehicle: str, *, tolerance_s: float,
                  same_track_m: float) -> str | None:
    """Why two dives' navigations cannot both be counted, or None when they can.

    One vehicle flies one dive at a time: two dives of one named vehicle that share more than ``tolerance_s`` of
    time are one dive delivered twice (a copied folder under a second id). Two vehicles may dive at one time (an
    AUV and an ROV), but not on one track: dives of different vehicles, or of which either names none, whose
    positions at the shared fixes lie within ``same_track_m`` (median) of each other are the same dive too."""
    s0, s1 = shared_range(time[0], time[-1], other_time[0], other_time[-1])
    if s1 - s0 <= tolerance_s:
        return None
    if vehicle and vehicle == other_vehicle:
        return f"vehicle {vehicle!r}, which flies one dive at a time"
    shared = (time >= s0) & (time <= s1)
    apart = np.hypot(x[shared] - np.interp(time[shared], other_time, other_x),
                     y[shared] - np.interp(time[shared], other_time, other_y))
    median = float(np.median(apart)) if len(apart) else np.inf
    if median > same_track_m:
        return None
    named = (f"although the vehicles named differ ({vehicle!r}, {other_vehicle!r})" if vehicle and other_vehicle
             else "with a vehicle not named in dive.toml")
    return (f"the same track (median {median:.2f} m from its positions at the shared fixes, within "
            f"{same_track_m:g} m), {named}")
