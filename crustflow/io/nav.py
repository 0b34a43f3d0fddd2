"""``nav.csv``: vehicle navigation at (typically) 10 Hz."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .meta import projected_crs
from .tables import HEADER_ROWS, check_increasing, numeric_column, read_csv_text, require_columns, xy_columns

NAV_FIELDS = ("time", "x", "y", "depth", "altitude", "roll", "pitch", "heading")
MIN_RATE_HZ = 1.0
MAX_SPEED_M_S = 5.0      # an AUV or ROV flies at 0.1-2 m/s: a fix implying more is a jump, not a track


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


def read_nav(path: str | Path, crs: str) -> Nav:
    """Read and validate a ``nav.csv`` of a dive whose CRS is ``crs``."""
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
        if gaps[worst] > 1.0 / MIN_RATE_HZ + 1e-9:
            raise InputError(path, f"row {worst + HEADER_ROWS + 2}, column 'time'",
                             f"expected fixes at least every {1 / MIN_RATE_HZ:g} s, got a gap of {gaps[worst]:.3f} s")
    for name, limit in (("roll", 180.0), ("pitch", 90.0)):
        bad = np.abs(cols[name]) > limit
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(path, f"row {i + HEADER_ROWS + 1}, column {name!r}", f"expected degrees within ±{limit:g}, got {float(cols[name][i])}")
    check_speed(cols["time"], np.asarray(x, float), np.asarray(y, float), path)
    return Nav(time=cols["time"], x=np.asarray(x, float), y=np.asarray(y, float), depth=cols["depth"],
               altitude=cols["altitude"], roll=cols["roll"], pitch=cols["pitch"], heading=cols["heading"],
               warnings=warnings)


def check_speed(time: np.ndarray, x: np.ndarray, y: np.ndarray, path: Path) -> None:
    """A fix that implies more than :data:`MAX_SPEED_M_S` from the one before is an error naming its row."""
    if len(time) < 2:
        return
    speed = np.hypot(np.diff(x), np.diff(y)) / np.diff(time)
    bad = ~(speed <= MAX_SPEED_M_S)
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise InputError(path, f"row {i + HEADER_ROWS + 1}, columns 'x', 'y'",
                         f"expected a vehicle speed of at most {MAX_SPEED_M_S:g} m/s, got a jump of "
                         f"{float(np.hypot(x[i] - x[i - 1], y[i] - y[i - 1])):.1f} m in {float(time[i] - time[i - 1]):.3f} s")
