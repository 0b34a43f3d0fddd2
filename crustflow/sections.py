"""Sections: ~10 m pieces of a dive's track, the unit of parallel work (thesis 3.1)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SectionTable:
    """Section k covers along-track distance [k L, (k+1) L) of the logged track.

    Edges sit at fixed multiples of L from the start of the track, so a track
    that grows while the dive is still arriving keeps the ids and extents of
    every section but the last.
    """

    dive: str
    index: np.ndarray        # (section,) int32
    t_start: np.ndarray      # (section,) float64 s since epoch, inclusive
    t_end: np.ndarray        # (section,) float64, exclusive (the last is inclusive)
    s_start_m: np.ndarray    # (section,) along-track start
    s_end_m: np.ndarray      # (section,) along-track end

    def __len__(self) -> int:
        return len(self.index)

    @property
    def ids(self) -> list[str]:
        return [section_id(self.dive, int(k)) for k in self.index]


def section_id(dive: str, index: int) -> str:
    """Stable id of a section: ``<dive>/s<index>``."""
    return f"{dive}/s{index:05d}"


def section_table(dive: str, time: np.ndarray, along_track_m: np.ndarray, length_m: float) -> SectionTable:
    """Split a track (times and cumulative along-track distance of its fixes) into sections of ``length_m``."""
    total = float(along_track_m[-1])
    n = max(1, int(np.ceil(total / length_m))) if total > 0 else 1
    s_start = np.arange(n) * length_m
    s_end = np.minimum(s_start + length_m, total)
    first = np.searchsorted(along_track_m, s_start, side="left")
    t_start = time[np.minimum(first, len(time) - 1)]
    t_end = np.append(t_start[1:], time[-1])
    return SectionTable(dive, np.arange(n, dtype=np.int32), t_start, t_end, s_start, s_end)
