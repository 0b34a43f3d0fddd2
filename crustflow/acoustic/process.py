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


def visual_classifier(store: CruiseStore, dive: str) -> Callable:
    """Footprint classes from the dive's classified cells (results/<dive>/visual)."""
    from ..visual.training import open_section_cells

    parts = [open_section_cells(store, dive, k)[["class_code"]].load() for k in range(store.sections(dive).sizes["section"])]
    cells = xr.concat(parts, dim="cell")
    return cell_classifier(cells.ix.values, cells.iy.values, cells.class_code.values, store.config().cell_size_m)


def section_acoustic(store: CruiseStore, dive: str, section: int, footprint_class: Callable, *,
                     config: Config | None = None, picker: str | None = None, pose: Pose | None = None,
                     ) -> tuple[xr.Dataset, xr.Dataset] | None:
    """Thickness of the pings transmitted during a section (None when the section has no pings)."""
    config = config or store.config()
    sections = store.sections(dive)
    t0, t1 = float(sections.t_start[section]), float(sections.t_end[section])
    if section == sections.sizes["section"] - 1:
        t1 = np.nextafter(t1, np.inf)
    pings = store.pings(dive, t0, t1)
    if pings is None or pings.sizes["ping"] == 0:
        return None
    part = store.ping_parts(dive)[0]
    fs = float(part.attrs["sample_rate_hz"])
    pulse = part["pulse"].values if "pulse" in part else default_pulse(fs, float(part.attrs["pulse_frequency_hz"]),
                                                                      config.pulse_length_s)
    pings = pings.load()
    result, frames = section_thickness(pings.amplitude.values, pings.time.values, pings.gimbal_roll.values,
                                       pings.gimbal_pitch.values, pulse, fs, float(part.attrs["record_delay_s"]),
                                       pose or dive_pose(store, dive), footprint_class, config, picker=picker)
    result.attrs.update({"dive": dive, "section_id": str(sections.section_id.values[section])})
    return result, frames


def dive_acoustic(store: CruiseStore, dive: str, footprint_class: Callable, *, picker: str | None = None,
                  config: Config | None = None) -> xr.Dataset:
    """Per-ping thickness of a whole dive (sections concatenated)."""
    config = config or store.config()
    pose = dive_pose(store, dive)
    parts = []
    for k in range(store.sections(dive).sizes["section"]):
        out = section_acoustic(store, dive, k, footprint_class, config=config, picker=picker, pose=pose)
        if out is not None:
            parts.append(out[0].assign(section=("ping", np.full(out[0].sizes["ping"], k))))
    return xr.concat(parts, dim="ping", combine_attrs="drop_conflicts")
