"""Writers of the ship formats: used by the simulator and by tests that build cruise folders by hand."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .labels import Labels
from .nav import NAV_FIELDS, Nav
from .pings import PingFile
from .points import GPS_ADJUSTED_TO_UNIX_S, PointTile


def write_cruise_toml(path: Path, cruise_id: str, crs: str | None = None, constants: dict | None = None) -> None:
    lines = ["[cruise]", f'id = "{cruise_id}"'] + ([f'crs = "{crs}"'] if crs else [])
    if constants:
        lines += ["", "[constants]"] + [f"{k} = {json.dumps(v)}" for k, v in constants.items()]
    Path(path).write_text("\n".join(lines) + "\n")


def write_dive_toml(path: Path, dive_id: str, cruise_id: str, *, crs: str, kind: str = "auv", vehicle: str = "Boss-A",
                    lever_arm_m: tuple[float, float, float] | None = (0.40, 0.0, 0.35), water_m_s: float = 1500.0,
                    segy: dict | None = None) -> None:
    """``segy``: the ``[pings.segy]`` table to write (``{key: {"byte": N, "scale": S}}`` or numbers)."""
    lines = ["[dive]", f'id = "{dive_id}"', f'cruise = "{cruise_id}"', f'vehicle = "{vehicle}"', f'kind = "{kind}"',
             f'crs = "{crs}"']
    if lever_arm_m is not None:
        lines += ["", "[probe]", f"lever_arm_m = [{', '.join(f'{v:.3f}' for v in lever_arm_m)}]"]
    lines += ["", "[sound]", f"water_m_s = {water_m_s:.1f}"]
    if segy:
        lines += ["", "[pings.segy]"]
        for key, value in segy.items():
            if isinstance(value, dict):
                text = "{ " + ", ".join(f"{k} = {v!r}" for k, v in value.items()) + " }"
            else:
                text = json.dumps(value)
            lines.append(f"{key} = {text}")
    Path(path).write_text("\n".join(lines) + "\n")


def write_nav_csv(path: Path, nav: Nav) -> None:
    columns = np.column_stack([getattr(nav, name) for name in NAV_FIELDS])
    formats = ["%.3f", "%.4f", "%.4f", "%.3f", "%.3f", "%.3f", "%.3f", "%.3f"]
    np.savetxt(path, columns, delimiter=",", header=",".join(NAV_FIELDS), comments="", fmt=formats)


def write_ply(path: Path, tile: PointTile) -> None:
    from plyfile import PlyData, PlyElement

    fields = [("x", "f8"), ("y", "f8"), ("z", "f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if tile.time is not None:
        fields.append(("time", "f8"))
    vertex = np.empty(len(tile), dtype=fields)
    for name, _ in fields:
        vertex[name] = getattr(tile, name)
    PlyData([PlyElement.describe(vertex, "vertex")], text=False, byte_order="<").write(str(path))


def write_las(path: Path, tile: PointTile, *, colour_16bit: bool = True, point_format: int = 7) -> None:
    """LAS 1.4 in ``point_format`` (0-10, default 7); times as adjusted standard GPS time (or week time when
    the tile has none), where the format has GPS time; colour where it has colour."""
    import laspy

    header = laspy.LasHeader(point_format=point_format, version="1.4")
    header.scales = np.array([1e-4, 1e-4, 1e-4])
    header.offsets = np.array([np.floor(tile.x.min()), np.floor(tile.y.min()), np.floor(tile.z.min())])
    dimensions = set(header.point_format.dimension_names)
    if tile.time is not None and "gps_time" in dimensions:
        header.global_encoding.gps_time_type = laspy.header.GpsTimeType.STANDARD
    las = laspy.LasData(header)
    las.x, las.y, las.z = tile.x, tile.y, tile.z
    if "red" in dimensions and tile.has_colour:
        scale = 257 if colour_16bit else 1
        las.red, las.green, las.blue = (getattr(tile, c).astype(np.uint16) * scale for c in ("red", "green", "blue"))
    if "gps_time" in dimensions:
        las.gps_time = (tile.time - GPS_ADJUSTED_TO_UNIX_S) if tile.time is not None else np.zeros(len(tile))
    las.write(str(path))


def write_pings_nc(path: Path, pings: PingFile, *, compression: str | None = "gzip") -> None:
    import h5netcdf

    with h5netcdf.File(path, "w") as nc:
        nc.dimensions = {"ping": len(pings), "sample": pings.amplitude.shape[1]}
        opts = {"compression": compression} if compression else {}
        nc.create_variable("time", ("ping",), data=pings.time.astype("f8"))
        nc.create_variable("amplitude", ("ping", "sample"), data=pings.amplitude.astype("i2"),
                           chunks=(min(len(pings), 100), pings.amplitude.shape[1]), **opts)
        nc.create_variable("gimbal_roll", ("ping",), data=pings.gimbal_roll.astype("f4"))
        nc.create_variable("gimbal_pitch", ("ping",), data=pings.gimbal_pitch.astype("f4"))
        if pings.pulse is not None:
            nc.dimensions["pulse_sample"] = len(pings.pulse)
            nc.create_variable("pulse", ("pulse_sample",), data=pings.pulse.astype("f4"))
        nc.attrs["sample_rate_hz"] = pings.sample_rate_hz
        nc.attrs["record_delay_s"] = pings.record_delay_s
        nc.attrs["pulse_frequency_hz"] = pings.pulse_frequency_hz


def write_labels(path: Path, labels: Labels) -> None:
    Path(path).write_text(json.dumps(labels.to_geojson()))


def write_samples_csv(path: Path, sample_id, x, y, depth, thickness_mm) -> None:
    rows = ["sample_id,x,y,depth,thickness_mm"]
    rows += [f"{s},{a:.3f},{b:.3f},{d:.2f},{t:.1f}" for s, a, b, d, t in zip(sample_id, x, y, depth, thickness_mm)]
    Path(path).write_text("\n".join(rows) + "\n")


__all__ = ["write_cruise_toml", "write_dive_toml", "write_nav_csv", "write_ply", "write_las", "write_pings_nc",
           "write_labels", "write_samples_csv"]
