"""The acoustic stage over the store: a section's pings in, thickness per ping and frames out."""
from __future__ import annotations

from typing import Callable

import numpy as np
import xarray as xr

from ..config import Config
from ..io.pings import default_pulse
from ..io.store import CruiseStore
from ..visual.features import cell_index
from .thickness import Pose, section_thickness


def dive_pose(store: CruiseStore, dive: str) -> Pose:
    nav = store.nav(dive).load()
    meta = store.dive_meta(dive)
    return Pose(nav["time"].values, {k: nav[k].values for k in ("x", "y", "depth", "roll", "pitch", "heading")},
                tuple(meta["lever_arm_m"] or (0.0, 0.0, 0.0)), float(meta["water_m_s"]))


def cell_classifier(ix: np.ndarray, iy: np.ndarray, codes: np.ndarray, cell_size_m: float) -> Callable:
    """(x, y) -> class code of the cell holding each point (-1 where the cell is unknown)."""
    lookup = dict(zip(zip(ix.tolist(), iy.tolist()), codes.tolist()))

    def classify(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        cx, cy = cell_index(x, y, cell_size_m)
        return np.array([lookup.get(key, -1) for key in zip(cx.tolist(), cy.tolist())], np.int8)

    return classify


def visual_classifier(store: CruiseStore, dive: str, sections: list[int] | None = None) -> Callable:
    """Footprint classes from the classified cells of ``sections`` (default: all) of a dive
    (results/<dive>/visual)."""
    from ..visual.training import open_section_cells

    sections = range(store.sections(dive).sizes["section"]) if sections is None else sections
    parts = [open_section_cells(store, dive, k)[["class_code"]].load() for k in sections]
    cells = xr.concat(parts, dim="cell")
    return cell_classifier(cells.ix.values, cells.iy.values, cells.class_code.values, store.config().cell_size_m)


def frame_table(store: CruiseStore, dive: str, config: Config | None = None):
    """The dive's acoustic frames: pieces of ``acoustic_frame_m`` along the logged track (thesis: the
    pings of one section form a frame). They are cut like sections but by their own length, so the
    frames, and hence every ping's thickness, stay the same whatever length the sections of work have."""
    from ..sections import section_table

    config = config or store.config()
    nav = store.nav_track(dive)
    return section_table(dive, nav["time"].values, nav["along_track_m"].values, config.acoustic_frame_m)


def _overlapping(t_start: np.ndarray, t_end: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Indices of pieces [t_start, t_end) (the last one closed) that overlap [t0, t1)."""
    end = t_end.astype(float).copy()
    end[-1] = np.nextafter(end[-1], np.inf)
    return np.flatnonzero((t_start < t1) & (end > t0))


def range_acoustic(store: CruiseStore, dive: str, t0: float, t1: float, footprint_class: Callable, *,
                   config: Config, picker: str | None = None, pose: Pose | None = None) -> tuple[xr.Dataset, xr.Dataset] | None:
    """Thickness of the pings with ``t0 <= time < t1``, as one frame (None when there are none)."""
    pings = store.pings(dive, t0, t1)
    if pings is None or pings.sizes["ping"] == 0:
        return None
    part = store.ping_part(dive, t0)
    fs = float(part.attrs["sample_rate_hz"])
    pulse = part["pulse"].values if "pulse" in part else default_pulse(fs, float(part.attrs["pulse_frequency_hz"]),
                                                                      config.pulse_length_s)
    pings = pings.load()
    return section_thickness(pings.amplitude.values, pings.time.values, pings.gimbal_roll.values,
                             pings.gimbal_pitch.values, pulse, fs, float(part.attrs["record_delay_s"]),
                             pose or dive_pose(store, dive), footprint_class, config, picker=picker)


def section_acoustic(store: CruiseStore, dive: str, section: int, footprint_class: Callable, *,
                     config: Config | None = None, picker: str | None = None, pose: Pose | None = None,
                     frames=None) -> tuple[xr.Dataset, xr.Dataset] | None:
    """Thickness of the pings transmitted during a section (None when the section has no pings).

    Each acoustic frame that overlaps the section is processed whole and the section keeps its own
    pings; the frames returned are those of the first overlapping frame (for the figures).
    """
    config = config or store.config()
    sections = store.sections(dive)
    t0, t1 = float(sections.t_start[section]), float(sections.t_end[section])
    if section == sections.sizes["section"] - 1:
        t1 = np.nextafter(t1, np.inf)
    frames = frames or frame_table(store, dive, config)
    pose = pose or dive_pose(store, dive)
    kept, first = [], None
    for f in _overlapping(frames.t_start, frames.t_end, t0, t1):
        f1 = float(frames.t_end[f]) if f < len(frames) - 1 else np.nextafter(float(frames.t_end[f]), np.inf)
        out = range_acoustic(store, dive, float(frames.t_start[f]), f1, footprint_class, config=config, picker=picker,
                             pose=pose)
        if out is None:
            continue
        pings, frame = out
        own = (pings.time.values >= t0) & (pings.time.values < t1)
        if own.any():
            kept.append(pings.isel(ping=np.flatnonzero(own)))
            first = frame if first is None else first
    if not kept:
        return None
    result = xr.concat(kept, dim="ping", combine_attrs="override") if len(kept) > 1 else kept[0]
    result.attrs.update({"dive": dive, "section_id": str(sections.section_id.values[section])})
    return result, first


def dive_acoustic(store: CruiseStore, dive: str, footprint_class: Callable, *, picker: str | None = None,
                  config: Config | None = None) -> xr.Dataset:
    """Per-ping thickness of a whole dive (sections concatenated)."""
    config = config or store.config()
    pose = dive_pose(store, dive)
    frames = frame_table(store, dive, config)
    parts = []
    for k in range(store.sections(dive).sizes["section"]):
        out = section_acoustic(store, dive, k, footprint_class, config=config, picker=picker, pose=pose, frames=frames)
        if out is not None:
            parts.append(out[0].assign(section=("ping", np.full(out[0].sizes["ping"], k))))
    return xr.concat(parts, dim="ping", combine_attrs="drop_conflicts")


def results_group(dive: str, section: int, what: str = "pings") -> str:
    return f"results/{dive}/acoustic/s{section:05d}/{what}"


def open_section_pings(store: CruiseStore, dive: str, section: int, what: str = "pings") -> xr.Dataset:
    return store.open_result(results_group(dive, section, what))
