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


# --- the one rule for pieces of a track -------------------------------------------
# Sections (and acoustic frames, cut the same way) are half-open, [start, end), except the last, which is
# closed so that the final fix belongs to it. Every user of a piece's range goes through these functions.
def half_open_end(end: float, last: bool) -> float:
    """The exclusive end of a piece: ``end`` itself, or just past it for the last piece."""
    return float(np.nextafter(end, np.inf)) if last else float(end)


def piece_range(start: np.ndarray, end: np.ndarray, k: int) -> tuple[float, float]:
    """[t0, t1) of piece ``k`` of a table with starts ``start`` and ends ``end`` (times or distances)."""
    return float(start[k]), half_open_end(float(end[k]), k == len(start) - 1)


def overlapping(start: np.ndarray, end: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Indices of the pieces that overlap [t0, t1)."""
    start = np.asarray(start, float)
    if len(start) == 0:
        return np.empty(0, np.int64)
    stop = np.asarray(end, float).copy()
    stop[-1] = half_open_end(stop[-1], True)
    return np.flatnonzero((start < t1) & (stop > t0))


def neighbours(s_start_m: np.ndarray, s_end_m: np.ndarray, s0: float, s1: float, halo_m: float) -> list[int]:
    """Pieces whose along-track range [s_start, s_end] comes within ``halo_m`` of [s0, s1]."""
    return np.flatnonzero((np.asarray(s_end_m) >= s0 - halo_m) & (np.asarray(s_start_m) <= s1 + halo_m)).tolist()
