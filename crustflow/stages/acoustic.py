"""The acoustic stage over the store: a section's pings in, thickness per ping and frames out."""
from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
import xarray as xr

from ..acoustic.footprint import Terrain, terrain_from_points
from ..config import Config
from ..grid import cell_classifier
from ..io.meta import GIMBAL_RANGE_DEG
from ..io.pings import default_pulse
from ..sections import overlapping, piece_range
from ..store import CruiseStore, layout
from .inputs import NO_PROBE_NOTE, frame_table

if TYPE_CHECKING:
    from ..acoustic.thickness import Pose


def dive_pose(store: CruiseStore, dive: str) -> Pose:
    """The vehicle's pose along the dive, with the frozen stretches ingest found in its navigation (read once per
    process and dive's nav and meta parts)."""
    from ..acoustic.thickness import Pose       # the science is imported when used: checking keys needs none of it

    held = store.nav_held(dive)       # a fact of the nav's manifest entry: judged again, its part may stay

    def read() -> Pose:
        nav = store.nav(dive).load()
        meta = store.dive_meta(dive)
        return Pose(nav["time"].values, {k: nav[k].values for k in ("x", "y", "depth", "roll", "pitch", "heading")},
                    tuple(meta["lever_arm_m"] or (0.0, 0.0, 0.0)), float(meta["water_m_s"]),
                    tuple(meta.get("gimbal_range_deg") or GIMBAL_RANGE_DEG), held)

    return store.memo(("pose", store.nav_part(dive), *store.parts(dive, "meta"), held), read)


def visual_classifier(store: CruiseStore, dive: str, sections: list[int] | dict[str, str] | None = None) -> Callable:
    """Footprint classes from the classified cells of ``sections`` (default: all) of a dive (the visual
    stage's results); given as {section: record key}, each section's cells are read once per process."""
    sections = range(store.n_sections(dive)) if sections is None else sections
    keys = sections if isinstance(sections, dict) else {}
    parts = [store.section_result(dive, "visual", int(k), ["class_code"], keys.get(k)) for k in sections]
    cells = xr.concat(parts, dim="cell")
    return cell_classifier(cells.ix.values, cells.iy.values, cells.class_code.values, store.config().cell_size_m)


def range_terrain(store: CruiseStore, dive: str, t0: float, t1: float, config: Config) -> Terrain | None:
    """The seafloor of the point cloud around pings in [t0, t1): mean elevation per cell of the points
    recorded within ``section_margin_s`` of that range (the swath the footprints fall in)."""
    points = store.point_arrays(dive, t0 - config.section_margin_s, t1 + config.section_margin_s, ["x", "y", "z"])
    if points is None or len(points["x"]) == 0:
        return None
    return terrain_from_points(points["x"], points["y"], points["z"], config.cell_size_m)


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
    from ..acoustic.thickness import section_thickness

    pings = pings.load()
    return section_thickness(pings.amplitude.values, pings.time.values, pings.gimbal_roll.values,
                             pings.gimbal_pitch.values, pulse, fs, float(part.attrs["record_delay_s"]),
                             pose or dive_pose(store, dive), footprint_class, config, picker=picker,
                             terrain=range_terrain(store, dive, t0, t1, config))


# The last frames this process computed, for the next sections of the same frame (sections shorter than a
# frame share it; ``pipeline.batches`` gives them to one worker in a row). Frames are big: only a few kept.
FRAMES_KEPT = 2
_FRAMES: OrderedDict = OrderedDict()


def _frame_once(key: tuple | None, compute: Callable):
    if key is None:
        return compute()
    if key in _FRAMES:
        _FRAMES.move_to_end(key)
        return _FRAMES[key]
    value = _FRAMES[key] = compute()
    while len(_FRAMES) > FRAMES_KEPT:
        _FRAMES.popitem(last=False)
    return value


def section_acoustic(store: CruiseStore, dive: str, section: int, footprint_class: Callable, *,
                     config: Config | None = None, picker: str | None = None, pose: Pose | None = None,
                     frames=None, inputs_key: str | None = None) -> tuple[xr.Dataset, xr.Dataset] | None:
    """Thickness of the pings transmitted during a section (None when the section has no pings).

    Each acoustic frame that overlaps the section is processed whole and the section keeps its own
    pings; the frames returned are those of the first overlapping frame (for the figures). With
    ``inputs_key`` (naming the pings, the classified cells behind ``footprint_class`` and the config), a frame
    computed for the section before is reused.
    """
    config = config or store.config()
    sections = store.sections(dive)
    t0, t1 = piece_range(sections.t_start.values, sections.t_end.values, section)
    frames = frames or frame_table(store, dive, config)
    pose = pose or dive_pose(store, dive)
    kept, first = [], None
    for f in overlapping(frames.t_start, frames.t_end, t0, t1):
        f0, f1 = piece_range(frames.t_start, frames.t_end, f)
        key = None if inputs_key is None else (store.path.resolve(), dive, inputs_key, picker, f0, f1)
        out = _frame_once(key, lambda: range_acoustic(store, dive, f0, f1, footprint_class, config=config,
                                                      picker=picker, pose=pose))
        if out is None:
            continue
        pings, frame = out
        own = (pings.time.values >= t0) & (pings.time.values < t1)
        if own.any():
            kept.append(pings.isel(ping=np.flatnonzero(own)))
            first = frame.assign_attrs(frame=int(f)) if first is None else first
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
    for k in range(store.n_sections(dive)):
        out = section_acoustic(store, dive, k, footprint_class, config=config, picker=picker, pose=pose, frames=frames)
        if out is not None:
            parts.append(out[0].assign(section=("ping", np.full(out[0].sizes["ping"], k))))
    return xr.concat(parts, dim="ping", combine_attrs="drop_conflicts")


def _lazy(build: Callable[[], Callable]) -> Callable:
    """A function that is ``build()`` once first called: a section whose frames this process computed already
    for its neighbours needs no footprint classes."""
    built: list[Callable] = []

    def call(*args):
        if not built:
            built.append(build())
        return built[0](*args)

    return call


def open_section_pings(store: CruiseStore, dive: str, section: int, what: str = "pings") -> xr.Dataset:
    """A section's per-ping results (``pings``) or its first acoustic frame (``frames``), loaded."""
    if what == "frames":
        frame = store.group_attrs(layout.result(dive, "acoustic", section, "pings")).get("frame")
        if frame is not None:
            return store.open_frame(dive, frame)
        # a store processed before the frames were shared: each section's own copy
    return store.open_section_result(dive, "acoustic", section, what)


def run(store: CruiseStore, dive: str, section: int, config: Config, model, inputs: dict) -> dict[str, Any]:
    """The acoustic stage of one section: thickness per ping over the classes of the neighbours' cells, written."""
    if not store.dive_meta(dive).get("lever_arm_m"):
        return {"pings": 0, "with_thickness": 0, "note": NO_PROBE_NOTE}
    classes = _lazy(lambda: visual_classifier(store, dive, inputs["visual"]))   # built only if a frame is computed
    # what a frame is computed from: the same for every section in it (all but the section's own range)
    frame_inputs = json.dumps({k: v for k, v in inputs.items() if k != "section"}, sort_keys=True)
    out = section_acoustic(store, dive, section, classes, config=config, inputs_key=frame_inputs)
    if out is None:
        return {"pings": 0, "with_thickness": 0}
    pings, frames = out
    # its frames, written once for the sections that share them (before the pings that name them)
    frame_key = hashlib.sha256(f"{frame_inputs}|{frames.attrs['frame']}".encode()).hexdigest()[:20]
    store.write_frame(frames, dive, frames.attrs["frame"], frame_key)
    pings.attrs["frame"] = frames.attrs["frame"]
    store.write_section_results(dive, "acoustic", section, {"pings": pings})
    t = pings.thickness_mm.values
    return {"pings": int(pings.sizes["ping"]), "with_thickness": int(np.isfinite(t).sum()),
            "thickness_mm_mean": float(np.nanmean(t)) if np.isfinite(t).any() else None,
            "flagged": int((pings.dropped | pings.saturated | pings.empty).sum())}
