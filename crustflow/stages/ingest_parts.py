"""Ship file -> store part: what ingest writes for each kind of file (arrays, attributes, manifest facts,
inputs it depends on). The rules of when a file is read live in :mod:`crustflow.stages.ingest`."""
from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..config import Config
from ..io.labels import read_labels
from ..io.meta import DiveMeta, projected_crs
from ..io.nav import check_in_crs_area, frozen_message, frozen_stretches, read_nav
from ..io.pings import read_pings
from ..io.plausibility import (check_in_nav_time, check_labels_near_track, check_near_seafloor, check_near_track,
                               check_probe)
from ..io.points import read_tile
from ..io.samples import read_samples
from ..io.segy import read_segy_pings
from ..sections import section_table
from ..store import POINT_CHUNK

Part = tuple[dict, dict, dict, dict]      # arrays (name -> values, dims, chunks), attrs, facts, deps


class Track(NamedTuple):
    """The ingested navigation that tiles and ping files are checked against (and untimed tiles timed from)."""

    sha256: str
    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    depth: np.ndarray          # m, positive down
    altitude: np.ndarray       # m above the seafloor (DVL)


TRACK_FIELDS = Track._fields[1:]

SEGY_SUFFIXES = (".sgy", ".segy")


def nav_part(path: Path, dive: str, meta: DiveMeta, config: Config, deps: dict) -> Part:
    """The fixes and the dive's section table; a track outside the CRS's area (x and y exchanged) or frozen over
    most of its time is an error, shorter frozen stretches are flagged in the facts (``frozen``)."""
    nav = read_nav(path, meta.crs, config)
    check_in_crs_area(path, nav, meta.crs, margin_deg=config.nav_area_margin_deg)
    frozen = frozen_stretches(path, nav, min_s=config.nav_frozen_min_s, max_pct=config.nav_frozen_max_pct)
    warnings = [*nav.warnings, *(f"{path}: {frozen_message(stretch)}" for stretch in frozen)]
    s = nav.along_track_m()
    table = section_table(dive, nav.time, s, config.section_length_m)
    arrays = {name: (values, ("fix",), None) for name, values in nav.arrays().items()}
    arrays["along_track_m"] = (s, ("fix",), None)
    arrays["section_index"] = (table.index, ("section",), None)
    for name in ("t_start", "t_end", "s_start_m", "s_end_m"):
        arrays[name] = (getattr(table, name), ("section",), None)
    attrs = {"section_ids": table.ids, "section_length_m": config.section_length_m, "crs": meta.crs,
             "units": {"time": "s", "x": "m", "y": "m", "depth": "m", "altitude": "m",
                       "roll": "deg", "pitch": "deg", "heading": "deg"}}
    facts = {"n": len(nav), "t_min": float(nav.time[0]), "t_max": float(nav.time[-1]),
             "track_length_m": round(float(s[-1]), 3), "n_sections": len(table),
             **({"frozen": frozen} if frozen else {}), **({"warnings": warnings} if warnings else {})}
    return arrays, attrs, facts, deps


def points_part(path: Path, config: Config, track: Track) -> Part:
    """A tile sorted by time, checked against the track (x/y near it, z near the seafloor under it: ``config``'s
    limits); points without time get the nearest fix's."""
    tile = read_tile(path)
    deps: dict[str, Any] = {}
    time = tile.time
    nav_sha, nav_time, nav_x, nav_y = track.sha256, track.time, track.x, track.y
    if time is not None:                  # times first: a position at a time outside the track means nothing
        check_in_nav_time(path, "point", float(time.min()), float(time.max()), nav_time[0], nav_time[-1],
                          config=config)
    check_near_track(path, tile.x, tile.y, nav_x, nav_y, config=config, time=time, nav_time=nav_time)
    if time is None:
        from scipy.spatial import cKDTree

        _, nearest = cKDTree(np.column_stack([nav_x, nav_y])).query(np.column_stack([tile.x, tile.y]))
        time = nav_time[nearest]
        deps = {"nav": nav_sha}
    check_near_seafloor(path, tile.z, time, nav_time, track.depth, track.altitude, config=config)
    order = np.argsort(time, kind="stable")
    columns = {name: getattr(tile, name) for name in ("x", "y", "z", "red", "green", "blue")}
    if not tile.has_colour:                       # zeros in the store; the part and manifest say it has none
        columns.update({c: np.zeros(len(tile), np.uint8) for c in ("red", "green", "blue")})
    arrays = {name: (values[order], ("point",), (POINT_CHUNK,)) for name, values in columns.items()}
    arrays["time"] = (time[order], ("point",), (POINT_CHUNK,))
    facts = {"n": len(tile), "t_min": float(time[order[0]]), "t_max": float(time[order[-1]]),
             "time_source": "file" if not deps else "nav", **({} if tile.has_colour else {"colour": False})}
    attrs = {"source": path.name, "units": {"x": "m", "y": "m", "z": "m", "time": "s"},
             **({} if tile.has_colour else {"has_colour": False})}
    return arrays, attrs, facts, deps


def pings_part(path: Path, config: Config, track: Track, *, segy: dict | None = None,
               deps: dict | None = None) -> Part:
    """A ping file (NetCDF, or SEG-Y read with the dive's ``[pings.segy]`` mapping), its probe settings
    checked, its times within the navigation's; ``deps`` are the inputs besides the file (the mapping)."""
    pings = read_segy_pings(path, segy, config) if path.suffix.lower() in SEGY_SUFFIXES else read_pings(path, config)
    check_probe(path, record_delay_s=pings.record_delay_s, pulse_frequency_hz=pings.pulse_frequency_hz,
                pulse=pings.pulse, config=config)
    nav_time = track.time
    check_in_nav_time(path, "ping", float(pings.time[0]), float(pings.time[-1]), nav_time[0], nav_time[-1],
                      config=config)
    n, n_samples = pings.amplitude.shape
    arrays = {"time": (pings.time, ("ping",), None),
              "amplitude": (pings.amplitude, ("ping", "sample"), (n, n_samples)),
              "gimbal_roll": (pings.gimbal_roll, ("ping",), None),
              "gimbal_pitch": (pings.gimbal_pitch, ("ping",), None)}
    if pings.pulse is not None:
        arrays["pulse"] = (pings.pulse, ("pulse_sample",), None)
    attrs = {"source": path.name, "sample_rate_hz": pings.sample_rate_hz, "record_delay_s": pings.record_delay_s,
             "pulse_frequency_hz": pings.pulse_frequency_hz, "has_pulse": pings.pulse is not None,
             "units": {"time": "s", "amplitude": "ADC counts", "gimbal_roll": "deg", "gimbal_pitch": "deg"}}
    gaps = [[float(pings.time[i]), float(pings.time[i + 1])]
            for i in np.flatnonzero(np.diff(pings.time) >= config.ping_gap_min_s)]
    facts = {"n": n, "t_min": float(pings.time[0]), "t_max": float(pings.time[-1]), **({"gaps": gaps} if gaps else {})}
    return arrays, attrs, facts, deps or {}


def labels_part(path: Path, crs: str, config: Config, track: Track) -> Part:
    """The label polygons as GeoJSON attributes, in the dive CRS, over the dive's track; what the reader repaired
    is said in the facts. Positions that can only be WGS84 degrees (all within +-180, +-90 while the track is in
    projected metres beyond that: RFC 7946's GeoJSON) are projected to the dive CRS, and a warning says so."""
    labels = read_labels(path)
    warnings = []
    in_lonlat = labels.in_lonlat_range() and not (np.abs(track.x).max() <= 180.0 and np.abs(track.y).max() <= 90.0)
    if in_lonlat:
        labels = labels.projected_from_lonlat(projected_crs(crs, path, "dive crs"))
        warnings.append(f"{path}: coordinates are WGS84 longitude/latitude degrees (as RFC 7946 writes GeoJSON), not "
                        f"the dive CRS {crs} of the format: projected to it")
    check_labels_near_track(path, labels, track.x, track.y, crs, config=config, read_as_lonlat=in_lonlat)
    facts = {"n": len(labels.classes), **({"repaired": labels.repairs} if labels.repairs else {}),
             **({"projected_from": "EPSG:4326", "warnings": warnings} if in_lonlat else {})}
    return {}, {"geojson": labels.to_geojson()}, facts, {"crs": crs}


def samples_part(path: Path, crs: str | None) -> Part:
    samples = read_samples(path, crs)
    arrays = {name: (getattr(samples, name), ("sample",), None)
              for name in ("x", "y", "depth", "thickness_mm", "weight_kg")}
    facts = {"n": len(samples), **({"warnings": samples.warnings} if samples.warnings else {})}
    return arrays, {**samples.to_attrs(), "crs": crs}, facts, {"crs": crs}
