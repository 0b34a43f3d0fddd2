"""``nav.csv``: vehicle navigation at (typically) 10 Hz."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Config
from ..errors import InputError
from .meta import projected_crs
from .tables import HEADER_ROWS, check_increasing, numeric_column, read_csv_text, require_columns, xy_columns

NAV_FIELDS = ("time", "x", "y", "depth", "altitude", "roll", "pitch", "heading")


@dataclass
class Nav:
    """Navigation fixes; angles in degrees as in the file (``docs/formats.md``)."""

    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    depth: np.ndarray
    altitude: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    heading: np.ndarray
    warnings: list[str] = field(default_factory=list)     # what the reader did not use, and why (a cut last row)

    def __len__(self) -> int:
        return len(self.time)

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in NAV_FIELDS}

    def along_track_m(self) -> np.ndarray:
        """Cumulative horizontal distance along the logged track, metres."""
        step = np.hypot(np.diff(self.x), np.diff(self.y))
        return np.concatenate([[0.0], np.cumsum(step)])


def read_nav(path: str | Path, crs: str, config: Config | None = None) -> Nav:
    """Read and validate a ``nav.csv`` of a dive whose CRS is ``crs``: fixes at ``config.nav_min_rate_hz`` or
    faster, none a jump beyond ``config.nav_max_speed_m_s`` (the cruise's; the defaults without one)."""
    config = config or Config()
    path = Path(path)
    warnings: list[str] = []
    frame = read_csv_text(path, warnings)
    require_columns(frame, path, ["time", "depth", "altitude", "roll", "pitch", "heading"])
    x, y = xy_columns(frame, path, projected_crs(crs, path, "dive crs"))
    cols = {name: numeric_column(frame, path, name) for name in ("time", "depth", "altitude", "roll", "pitch", "heading")}
    check_increasing(cols["time"], path, "column 'time'")
    if len(frame) > 1:
        gaps = np.diff(cols["time"])
        worst = int(np.argmax(gaps))
        if gaps[worst] > 1.0 / config.nav_min_rate_hz + 1e-9:
            raise InputError(path, f"row {worst + HEADER_ROWS + 2}, column 'time'",
                             f"expected fixes at least every {1 / config.nav_min_rate_hz:g} s (nav_min_rate_hz), "
                             f"got a gap of {gaps[worst]:.3f} s")
    for name, limit in (("roll", 180.0), ("pitch", 90.0)):
        bad = np.abs(cols[name]) > limit
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(path, f"row {i + HEADER_ROWS + 1}, column {name!r}", f"expected degrees within ±{limit:g}, got {float(cols[name][i])}")
    check_speed(cols["time"], np.asarray(x, float), np.asarray(y, float), path, max_m_s=config.nav_max_speed_m_s)
    return Nav(time=cols["time"], x=np.asarray(x, float), y=np.asarray(y, float), depth=cols["depth"],
               altitude=cols["altitude"], roll=cols["roll"], pitch=cols["pitch"], heading=cols["heading"],
               warnings=warnings)


def check_speed(time: np.ndarray, x: np.ndarray, y: np.ndarray, path: Path, *, max_m_s: float) -> None:
    """A fix that implies more than ``max_m_s`` (``nav_max_speed_m_s``) from the one before is an error naming
    its row."""
    if len(time) < 2:
        return
    speed = np.hypot(np.diff(x), np.diff(y)) / np.diff(time)
    bad = ~(speed <= max_m_s)
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise InputError(path, f"row {i + HEADER_ROWS + 1}, columns 'x', 'y'",
                         f"expected a vehicle speed of at most {max_m_s:g} m/s (nav_max_speed_m_s), got a jump of "
                         f"{float(np.hypot(x[i] - x[i - 1], y[i] - y[i - 1])):.1f} m in {float(time[i] - time[i - 1]):.3f} s")


def frozen_stretches(path: Path, nav: Nav, *, min_s: float, max_pct: float) -> list[dict]:
    """The stretches of fixes at one position (x and y unchanged) while time runs on for ``min_s`` or more, and the
    vehicle's depth or heading changes or no field changes at all (:func:`_frozen`): a positioning dropout that held
    its last fix, or a logger repeating its last record (a vehicle landed or holding station, whose attitude still
    reads its noise, is neither). Each is flagged (file rows, times, the position held); a file
    frozen over more than ``max_pct`` of its time is not a track and is an error naming its rows."""
    if len(nav) < 2:
        return []
    same = (np.diff(nav.x) == 0) & (np.diff(nav.y) == 0)
    edges = np.diff(np.concatenate([[0], same.astype(np.int8), [0]]))
    # fixes a..b share one position: frozen where the vehicle's own sensors move under it (a positioning feed that
    # stopped) or where nothing changes at all (a logger repeating its last record); a vehicle landed or holding
    # station keeps its position, depth and heading while its attitude sensors still read their noise
    runs = [(int(a), int(b)) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))
            if nav.time[b] - nav.time[a] >= min_s and _frozen(nav, a, b)]
    stretches = [{"rows": [a + HEADER_ROWS + 1, b + HEADER_ROWS + 1], "n": b - a + 1,
                  "t_min": float(nav.time[a]), "t_max": float(nav.time[b]),
                  "x": float(nav.x[a]), "y": float(nav.y[a])} for a, b in runs]
    frozen_s = sum(s["t_max"] - s["t_min"] for s in stretches)
    duration_s = float(nav.time[-1] - nav.time[0])
    if stretches and 100 * frozen_s / duration_s > max_pct:
        rows = ", ".join(f"{s['rows'][0]}-{s['rows'][1]}" for s in stretches[:5]) + (", ..." if len(stretches) > 5 else "")
        raise InputError(path, f"rows {rows}, columns 'x', 'y'",
                         f"expected the positions of a moving vehicle, got x and y unchanged over {frozen_s:.1f} s of "
                         f"the file's {duration_s:.1f} s ({100 * frozen_s / duration_s:.0f} %, more than "
                         f"{max_pct:g} %; first at x = {stretches[0]['x']:.3f}, y = {stretches[0]['y']:.3f}) while "
                         f"time runs on: a frozen navigation (a positioning dropout holding its last fix?)")
    return stretches


def _frozen(nav: Nav, a: int, b: int) -> bool:
    """Whether fixes a..b, at one position, are a frozen navigation: the vehicle's depth or heading changes under
    the held position, or every field is unchanged (not even the attitude's noise)."""
    def changes(values: np.ndarray) -> bool:
        return bool(np.ptp(values[a:b + 1]) > 0)

    moving = changes(nav.depth) or changes(nav.heading)
    still = not any(changes(v) for v in (nav.depth, nav.heading, nav.altitude, nav.roll, nav.pitch))
    return moving or still


def frozen_message(stretch: dict) -> str:
    """How a frozen stretch is said (ingest's warning, the summary's missing entry)."""
    return (f"rows {stretch['rows'][0]}-{stretch['rows'][1]} ({stretch['t_min']:.3f}-{stretch['t_max']:.3f} s, "
            f"{stretch['t_max'] - stretch['t_min']:.1f} s): x, y unchanged at ({stretch['x']:.3f}, {stretch['y']:.3f}) "
            f"while time runs on: a frozen navigation (its pings are flagged bad_pose, without a position of "
            "their own; its points keep the positions their tiles give)")


def within_longitudes(lon: np.ndarray, west: float, east: float, margin_deg: float) -> np.ndarray:
    """Whether each longitude lies from ``west`` eastward to ``east`` (give or take ``margin_deg``), also for an
    area across the antimeridian (west > east: UTM zone 60 from 174 deg E to 180, PDC Mercator from 98.69 deg E
    to 68 deg W) or touching it: measured in degrees east of ``west``."""
    span = (east - west) % 360.0 or (360.0 if east != west else 0.0)
    east_of_west = (np.asarray(lon, float) - west) % 360.0
    return (east_of_west <= span + margin_deg) | (east_of_west >= 360.0 - margin_deg)


def check_in_crs_area(path: Path, nav: Nav, crs: str, *, margin_deg: float) -> None:
    """Every fix lies within the dive CRS's area of use (widened by ``margin_deg``): a track elsewhere is in
    another CRS, or has x and y exchanged (easting and northing columns swapped), which the error says when the
    exchanged positions would fit. A CRS without an area of use (a local one) is not checked."""
    import pyproj

    projected = pyproj.CRS.from_user_input(crs)
    area = projected.area_of_use
    if area is None or len(nav) == 0:
        return
    to_degrees = pyproj.Transformer.from_crs(projected, projected.geodetic_crs, always_xy=True)

    def inside(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        lon, lat = to_degrees.transform(x, y, errcheck=False)
        lon, lat = np.asarray(lon, float), np.asarray(lat, float)
        return within_longitudes(lon, area.west, area.east, margin_deg) & (lat >= area.south - margin_deg) & (
            lat <= area.north + margin_deg)

    ok = inside(nav.x, nav.y)
    if ok.all():
        return
    i = int(np.argmin(ok))
    swapped = bool(inside(nav.y, nav.x).all())
    hint = ("; with x and y exchanged every fix would lie inside it: easting and northing columns swapped?"
            if swapped else ": positions in another CRS?")
    raise InputError(path, f"row {i + HEADER_ROWS + 1}, columns 'x', 'y'",
                     f"expected positions in the dive CRS {crs} within its area of use ({area.west:g} to "
                     f"{area.east:g} deg E, {area.south:g} to {area.north:g} deg N, give or take {margin_deg:g} deg), "
                     f"got x = {float(nav.x[i]):.3f}, y = {float(nav.y[i]):.3f} (track x {nav.x.min():.0f}-"
                     f"{nav.x.max():.0f}, y {nav.y.min():.0f}-{nav.y.max():.0f} m), outside it{hint}")
