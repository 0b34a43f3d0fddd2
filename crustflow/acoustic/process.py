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


def results_group(dive: str, section: int, what: str = "pings") -> str:
    return f"results/{dive}/acoustic/s{section:05d}/{what}"


def process_acoustic(store: CruiseStore, dives: list[str] | None = None, *, picker: str | None = None,
                     progress: Callable[[str], None] | None = None) -> list[dict]:
    """Thickness of every section's pings, footprint classes from the visual results; written to the store."""
    progress = progress or (lambda message: None)
    config = store.config()
    rows = []
    for dive in dives or store.dives():
        if not store.dive_meta(dive).get("lever_arm_m"):
            progress(f"{dive}: no acoustic probe in dive.toml, skipped")
            continue
        classes = visual_classifier(store, dive)
        pose = dive_pose(store, dive)
        n = store.sections(dive).sizes["section"]
        for k in range(n):
            out = section_acoustic(store, dive, k, classes, config=config, picker=picker, pose=pose)
            if out is None:
                continue
            pings, frames = out
            store.write_result(pings, results_group(dive, k, "pings"))
            store.write_result(frames, results_group(dive, k, "frames"))
            t = pings.thickness_mm.values
            row = {"dive": dive, "section": k, "pings": int(pings.sizes["ping"]), "with_thickness": int(np.isfinite(t).sum()),
                   "thickness_mm_mean": float(np.nanmean(t)) if np.isfinite(t).any() else float("nan"),
                   "flagged": int((pings.dropped | pings.saturated | pings.empty).sum())}
            rows.append(row)
            progress(f"{dive} section {k + 1}/{n}: {row['with_thickness']}/{row['pings']} pings with thickness"
                     + (f", mean {row['thickness_mm_mean']:.1f} mm" if row["with_thickness"] else ""))
    return rows


def open_section_pings(store: CruiseStore, dive: str, section: int, what: str = "pings") -> xr.Dataset:
    return store.open_result(results_group(dive, section, what))
