"""What a summary stands on (issue #15): complete or not, what is missing, and the area the pings saw.

A cruise estimate is *complete* when every dive has its ``COMPLETE`` marker, no file is
pending, quarantined or skipped, no stretch of a navigation is frozen, every section's three stages are done with the store's
current inputs, and no processed dive's results stand on partial data (:func:`partial_entries`:
pings that could not measure or were not used, crust mostly of unknown thickness, cells without
a class), and the estimates do not differ significantly from the physical samples
(:func:`sample_bias_entries`). Everything else is listed in ``missing`` (what, which file or section, why, and the
pings or points a rejected file held), and the commands exit with :data:`EXIT_PARTIAL` unless
told ``--allow-partial``.

Lost pings must not inflate a total: a dive's area is the area of the valid cells within the
window of influence (``window_of_influence_m``, d_th) along track of a ping that survived, the
stretch of track whose mass the moving windows measure, not the area of every cell the camera
saw. On a complete dive (pings every few millimetres of track) that is every valid cell.
"""
from __future__ import annotations

import json
import math
from typing import Any, NamedTuple

import numpy as np

from ..config import Config
from ..errors import ExitCode
from ..pipeline import current_key
from ..stages.inputs import NO_PROBE_NOTE
from ..store import CruiseStore, read_record, records_snapshot
from ..store.layout import STAGES

EXIT_PARTIAL = int(ExitCode.INCOMPLETE)    # 3: the estimate stands on incomplete data (crustflow.errors.ExitCode)


def overlap_of(quarantined: dict[str, Any]) -> str | None:
    """The file whose data a file quarantined as an overlap holds (``D01/nav.csv`` when of another dive), or None:
    such a file is a copy, not missing data. One whose own ingested version it withdrew leaves that version's
    data missing, so it is said as quarantined."""
    overlap = quarantined.get("overlaps")
    if overlap is None or quarantined.get("withdrawn"):
        return None
    return f"{overlap['dive']}/{overlap['of']}" if overlap.get("dive") else overlap["of"]


def _file_entries(dive: str | None, state: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    for name, q in sorted(state.get("quarantined", {}).items()):
        of = overlap_of(q)
        if of is not None:          # the same data under a second name: counted once, nothing lost (exit 3 all the same)
            items = {"pings": "pings", "points": "points", "nav": "navigation"}.get(q.get("kind"), "data")
            out.append({"dive": dive, "file": name, "what": "overlap", "of": of, "kind": q.get("kind"), "held": None,
                        "reason": f"not missing data: it holds {items} of the time of {of}, which is ingested and "
                                  f"counted once; this copy is left out so as not to count them twice ({q['error']})"})
            continue
        out.append({"dive": dive, "file": name, "what": "quarantined", "reason": q["error"],
                    "kind": q.get("kind"), "held": q.get("held")})
    for name, p in sorted(state.get("pending", {}).items()):
        out.append({"dive": dive, "file": name, "what": "pending", "reason": p["reason"]})
    for name, why in sorted(state.get("skipped", {}).items()):
        out.append({"dive": dive, "file": name, "what": "skipped", "reason": why})
    return out


def is_stale(store: CruiseStore, dive: str, section: int, stage: str, record: dict[str, Any]) -> bool:
    """Whether a section stage's done ``record`` stands on inputs that changed after it was processed: its key is
    not the one the stage would have now (a constant the stage reads changed in cruise.toml, a file it read was
    re-ingested, crustflow's version, an upstream record computed again). Decided from the records and the
    store's parts alone, loading no result; the summary's "section stale" and ``crustflow status`` both ask it."""
    return record.get("key") != current_key(store, dive, section, stage, record.get("model"))


def _section_entries(store: CruiseStore, dive: str) -> list[dict[str, Any]]:
    """Sections whose stages are not done, failed, or done with inputs that have changed since."""
    out = []
    n = store.n_sections(dive)
    for k in range(n):
        for stage in STAGES:
            rec = read_record(store, dive, stage, k)
            if rec is None:
                what, reason = "section not processed", f"{stage} stage not run"
            elif rec["status"] != "done":
                what, reason = "section failed", f"{stage}: {rec.get('error')}"
            elif is_stale(store, dive, k, stage, rec):
                what, reason = "section stale", f"{stage}: its inputs changed after it was processed"
            else:
                continue
            out.append({"dive": dive, "section": k, "what": what, "reason": reason})
            break                                   # the later stages of that section stand on it
    return out


def _frozen_entries(dive: str, nav_entry: dict[str, Any]) -> list[dict[str, Any]]:
    """The stretches of the dive's navigation that ingest found frozen at one position (its manifest entry's
    ``frozen``): the pings there have no position of their own (flagged ``bad_pose``), the points keep the
    positions their tiles give."""
    stretches = nav_entry.get("frozen", [])
    if not stretches:
        return []
    from ..io.nav import frozen_message      # with the CSV reader (pandas): only when there is one to say (#18)

    return [{"dive": dive, "file": "nav.csv", "what": "navigation frozen", "reason": frozen_message(stretch),
             "held": stretch["n"], "kind": "fixes"} for stretch in stretches]


PING_GAP = "pings missing"       # ``what`` of a stretch of navigated track without a ping


def ping_gaps(ping_files: list[dict[str, Any]], nav_t_min: float, nav_t_max: float, *,
              min_gap_s: float) -> list[dict[str, float]]:
    """The stretches of the navigation's time, ``min_gap_s`` or longer, without a ping: between two ping files,
    inside one (its manifest entry's ``gaps``, found at ingest), or before the first and after the last while the
    navigation goes on. ``ping_files`` are a dive's ping entries (``t_min``, ``t_max``, optional ``gaps``); each
    gap is ``{"t_start", "t_end", "duration_s"}``, the times of the last fix or ping before it and the first after."""
    spans = sorted((float(e["t_min"]), float(e["t_max"])) for e in ping_files if "t_min" in e)
    if not spans:
        return []
    bounds = [(nav_t_min, spans[0][0])]
    covered_until = spans[0][1]
    for t_min, t_max in spans[1:]:
        bounds.append((covered_until, t_min))
        covered_until = max(covered_until, t_max)
    bounds.append((covered_until, nav_t_max))
    bounds += [(float(a), float(b)) for e in ping_files for a, b in e.get("gaps", [])]
    return [{"t_start": a, "t_end": b, "duration_s": b - a} for a, b in sorted(bounds) if b - a >= min_gap_s]


def _pings_in(gap: dict[str, float], ping_rate_hz: float) -> int:
    """The pings a gap between two pings (or fixes) would hold at the probe's rate."""
    return max(round(gap["duration_s"] * ping_rate_hz) - 1, 0)


def _clock(t_s: float) -> str:
    import datetime as dt

    return dt.datetime.fromtimestamp(t_s, dt.timezone.utc).strftime("%H:%M:%S")


def ping_gap_message(gap: dict[str, float], *, ping_rate_hz: float, area_m2: float | None = None,
                     held_back: int = 0) -> str:
    """How a gap in the pings is said (the summary's missing entry, with the area it leaves without thickness once
    the dive is processed); ``held_back``: the dive's ping files quarantined or pending, which may hold it."""
    expected = _pings_in(gap, ping_rate_hz)
    cause = (f"a ping file missing, or in one of the dive's {held_back} quarantined or pending ping files?"
             if held_back else "a ping file missing?")
    area = "" if area_m2 is None else (f"; {area_m2:.1f} m² of valid cells there have no ping within d_th: "
                                       "without thickness, they are left out of the area and the tonnes")
    return (f"no pings from {_clock(gap['t_start'])} to {_clock(gap['t_end'])} UTC ({gap['duration_s']:.0f} s, "
            f"~{expected:,} pings at {ping_rate_hz:g} Hz) while the navigation goes on: {cause}{area}")


def ping_gap_entries(dive: str, gaps: list[dict[str, float]], ping_rate_hz: float,
                     areas_m2: list[float] | None = None, *, held_back: int = 0) -> list[dict[str, Any]]:
    """The ``missing`` entries of a dive's gaps in the pings (``held``: the pings the gap would hold at the probe's
    rate, ``area_m2``: the valid cells it leaves without thickness, when known). No file is named: none is at
    fault, one is absent."""
    areas = areas_m2 if areas_m2 is not None else [None] * len(gaps)
    return [{"dive": dive, "what": PING_GAP, "kind": "pings expected",
             "held": _pings_in(gap, ping_rate_hz), **gap, **({} if area is None else {"area_m2": area}),
             "reason": ping_gap_message(gap, ping_rate_hz=ping_rate_hz, area_m2=area, held_back=held_back)}
            for gap, area in zip(gaps, areas)]


def held_back_ping_files(info: dict[str, Any]) -> int:
    """How many of a dive's ping files (its manifest entry ``info``) are quarantined or pending."""
    quarantined = sum(q.get("kind") == "pings" and overlap_of(q) is None for q in info.get("quarantined", {}).values())
    return quarantined + sum(name.startswith("pings/") for name in info.get("pending", {}))


def gaps_leave_out_ground(entries: list[dict[str, Any]], area_m2_all_cells: float, config: Config) -> bool:
    """Whether a processed dive's gaps in the pings (``entries`` with their ``area_m2``) leave more than
    ``partial_unseen_area_pct`` of its valid cells without a ping within d_th: only then do its results stand on
    partial data. A navigation logged before the probe starts or after it stops, or through a turn with the
    camera off too, leaves gaps over no ground (or a sliver): listed in ``status``, not partial data."""
    area_m2 = sum(e.get("area_m2") or 0.0 for e in entries)
    return area_m2_all_cells > 0 and 100 * area_m2 / area_m2_all_cells > config.partial_unseen_area_pct


def dive_ping_gaps(store: CruiseStore, dive: str) -> list[dict[str, float]]:
    """The gaps in a dive's ingested pings (:func:`ping_gaps` over its manifest entries; none without a
    navigation or without a probe, whose pings are not used at all)."""
    navs = store.entries(dive, "nav")            # the manifest as read once, not again per dive
    if not navs or (store.dive_meta(dive) or {}).get("lever_arm_m") is None:
        return []
    return ping_gaps(store.entries(dive, "pings"), navs[0]["t_min"], navs[0]["t_max"],
                     min_gap_s=store.config().ping_gap_min_s)


def dive_completeness(store: CruiseStore, dive: str) -> dict[str, Any]:
    """``{"complete": bool, "missing": [...]}`` of one dive."""
    info = store.manifest()["dives"][dive]
    missing = []
    if not info.get("complete"):
        missing.append({"dive": dive, "what": "dive not complete", "reason": "no COMPLETE marker in the dive folder"})
    missing += _file_entries(dive, info)
    if "nav.csv" in info["files"]:
        missing += _frozen_entries(dive, info["files"]["nav.csv"])
        missing += ping_gap_entries(dive, dive_ping_gaps(store, dive), store.config().ping_rate_hz,
                                    held_back=held_back_ping_files(info))
        missing += _section_entries(store, dive)
    else:
        missing.append({"dive": dive, "file": "nav.csv", "what": "no navigation", "reason": "nav.csv not ingested"})
    return {"complete": not missing, "missing": missing}


def cruise_completeness(store: CruiseStore, dives: list[str] | None = None) -> dict[str, Any]:
    """Per dive and for the cruise: ``complete`` and ``missing`` (cruise files such as samples.csv too)."""
    manifest = store.manifest()
    names = dives or sorted(manifest["dives"])
    with records_snapshot():        # each section's record once, not again for each neighbour's key
        per_dive = {d: dive_completeness(store, d) for d in names}
    missing = _file_entries(None, manifest.get("cruise_state", {}))
    for d in names:
        missing += per_dive[d]["missing"]
    return {"complete": not missing, "missing": missing, "dives": per_dive}


class Measurements(NamedTuple):
    """What a processed dive's results say of what they stand on (``crustflow.products.summary.dive_measurements``)."""
    pings_ingested: int
    pings_used: int                 # the pings of the dive's sections (the others lie beyond the navigation)
    no_probe: bool                  # dive.toml has no lever arm: the acoustic stage used no ping
    area_m2_all_cells: float        # every valid cell
    area_m2: float                  # the valid cells within d_th along track of a usable ping
    ping_faults: dict[str, int]     # pings that could not measure, by fault
    crust_cells: int                # in the area
    crust_unknown: int              # of those, without a thickness measured within d_th
    valid_cells: int                # cells with enough points
    unclassified_cells: int         # of those, without a class
    area_m2_ping_gaps: float = 0.0  # of the cells no usable ping saw, those in a gap of the pings (own entries)


def partial_entries(dive: str, m: Measurements, config: Config) -> list[dict[str, Any]]:
    """``missing`` entries of a dive whose files are all in and whose sections are all done, but whose results
    stand on partial data all the same (the thresholds are ``Config.partial_*``; README "What the summary stands
    on"): pings not used (no probe) or outside the sections; a stretch of track without a usable ping; crust
    mostly of unknown thickness; cells left without a class."""
    out = []

    def entry(what: str, reason: str, held: int | None = None, kind: str | None = None) -> None:
        out.append({"dive": dive, "what": what, "reason": reason, "held": held, "kind": kind})

    if m.no_probe:
        entry("pings not used" if m.pings_ingested else "no acoustic probe",
              "dive.toml has no [probe] section (lever_arm_m): " + ("its ingested pings cannot be placed on the "
                                                                    "seafloor" if m.pings_ingested else
                                                                    "the dive has no thickness") +
              ", so it is in neither the area nor the tonnes", m.pings_ingested or None, "pings" if m.pings_ingested else None)
    elif m.pings_ingested and 100 * (m.pings_ingested - m.pings_used) / m.pings_ingested > config.partial_outside_pings_pct:
        entry("pings outside the sections", f"{m.pings_ingested - m.pings_used:,} of the {m.pings_ingested:,} ingested "
                                            "pings lie outside the track's sections (before the navigation's first "
                                            "fix or after its last) and are not used",
              m.pings_ingested - m.pings_used, "pings")
    unseen = m.area_m2_all_cells - m.area_m2 - m.area_m2_ping_gaps      # a gap in the pings has its own entry
    if not m.no_probe and m.area_m2_all_cells > 0 and 100 * unseen / m.area_m2_all_cells > config.partial_unseen_area_pct:
        took = ", ".join(f"{v:,} {k}" for k, v in m.ping_faults.items() if v) or "no pings there"
        entry("track without usable pings", f"{unseen:.1f} m² of the dive's {m.area_m2_all_cells:.1f} m² of valid cells "
                                            "lie beyond d_th along track of every usable ping, where pings are "
                                            f"there but could not measure ({took}); they are left out of the area, "
                                            "and their windows out of the series",
              sum(m.ping_faults.values()), "pings")
    if m.crust_cells and 100 * m.crust_unknown / m.crust_cells > config.partial_unknown_crust_pct:
        entry("crust of unknown thickness", f"{100 * m.crust_unknown / m.crust_cells:.0f} % of the crust cells in the "
                                           "area have no thickness measured within d_th: their windows' mass is "
                                           "their cover times the mean crust mass per cover of the windows measured "
                                           "on the transect, which reads low where the picker went silent over "
                                           "thicker crust",
              m.crust_unknown, "cells")
    if m.valid_cells and 100 * m.unclassified_cells / m.valid_cells > config.partial_unclassified_pct:
        entry("cells not classified", f"{m.unclassified_cells:,} of the {m.valid_cells:,} cells with enough points have "
                                     "no class (a feature the model needs is unknown: tiles without colour, for a "
                                     "model that uses colour, are the usual cause); they are left out of the area",
              m.unclassified_cells, "cells")
    return out


EVERY_DIVE = "every dive"      # ``applies_to`` of a cruise entry that every dive's results stand on


def sample_bias_entries(bias: dict[str, Any] | None, stated_mm: float | None) -> list[dict[str, Any]]:
    """The ``missing`` entry of a cruise whose estimates differ from its physical samples both significantly and by
    more than the thickness uncertainty its budget already states (``stated_mm``, the summary's
    ``thickness_mm.uncertainty``): the mean difference (sample - estimate) over the judged samples, whose interval
    (``Config.sample_bias_level``) excludes 0 (:func:`crustflow.fusion.validation.cruise_bias`), beyond
    ``stated_mm``. Significance alone fires on 1 in 20 unbiased cruises, and on a 2 mm bias with 30 samples, which
    the stated uncertainty already holds. The thickness, and so the tonnes, of every dive may be biased: doubtful
    data, as partial data is (README "What the summary stands on")."""
    if not bias or not bias.get("significant"):
        return []
    stated_mm = float(stated_mm) if stated_mm is not None and math.isfinite(stated_mm) else 0.0
    if abs(bias["mean_mm"]) <= stated_mm:
        return []
    lo, hi = bias["interval_mm"]
    return [{"dive": None, "file": "samples.csv", "what": "significant sample bias", "applies_to": EVERY_DIVE,
             "reason": f"the physical samples differ from the estimates by {bias['mean_mm']:+.1f} mm on average "
                       f"(sample - estimate over {bias['n']} judged samples; {100 * bias['level']:g} % interval "
                       f"{lo:+.1f} to {hi:+.1f} mm, which excludes 0), more than the thickness uncertainty the "
                       f"budget states (±{stated_mm:.1f} mm): the thickness, and so the tonnes, of every dive may be "
                       "biased", "held": bias["n"], "kind": "samples"}]


def exit_code(facts: dict[str, Any], *, allow_partial: bool) -> int:
    """0 for a complete estimate, :data:`EXIT_PARTIAL` for one on incomplete data (unless allowed)."""
    return 0 if facts.get("complete", False) or allow_partial else EXIT_PARTIAL


def covered_by_pings(cell_along_m: np.ndarray, ping_along_m: np.ndarray, *, radius_m: float) -> np.ndarray:
    """Which cells lie within ``radius_m`` along track of a ping that survived.

    ``cell_along_m`` is each cell's along-track distance (that of its nearest navigation fix) and
    ``ping_along_m`` the vehicle's along-track distance at each ping in the store. Pings come every
    few millimetres of track, so a complete dive covers every cell; a lost ping file leaves a gap of
    track whose cells, beyond ``radius_m`` of the pings on either side, no window measured.
    """
    pings = np.sort(np.asarray(ping_along_m, float)[np.isfinite(ping_along_m)])
    cells = np.asarray(cell_along_m, float)
    if len(pings) == 0:
        return np.zeros(len(cells), bool)
    right = np.clip(np.searchsorted(pings, cells), 0, len(pings) - 1)
    left = np.clip(right - 1, 0, len(pings) - 1)
    nearest = np.minimum(np.abs(pings[right] - cells), np.abs(pings[left] - cells))
    return nearest <= radius_m


def ping_gap_areas_m2(unseen_cell_along_m: np.ndarray, gap_along_m: list[tuple[float, float]], *,
                      cell_area_m2: float) -> list[float]:
    """The area of the valid cells no usable ping saw (``unseen_cell_along_m``: their along-track distances) within
    each gap in the pings (``gap_along_m``: the along-track distances of its ends)."""
    cells = np.asarray(unseen_cell_along_m, float)
    return [float(((cells >= a) & (cells <= b)).sum() * cell_area_m2) for a, b in gap_along_m]


def far_samples(sample_x: np.ndarray, sample_y: np.ndarray, tracks: list[tuple[np.ndarray, np.ndarray]], *,
                radius_m: float) -> np.ndarray:
    """True for each sample farther than ``radius_m`` from every transect's logged track (listed, not used)."""
    from scipy.spatial import cKDTree

    far = np.ones(len(sample_x), bool)
    points = np.column_stack([sample_x, sample_y])
    for x, y in tracks:
        if len(x):
            distance, _ = cKDTree(np.column_stack([x, y])).query(points)
            far &= distance > radius_m
    return far


def strict(value: Any) -> Any:
    """``value`` with every NaN or infinite float (numpy's too) replaced by None: JSON without bare NaN."""
    if isinstance(value, dict):
        return {k: strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def dumps_strict(value: Any, **options) -> str:
    """Strict JSON (RFC 8259): NaN and infinities become null; anything else unrepresentable is an error."""
    return json.dumps(strict(value), allow_nan=False, **options)


def banner_html(facts: dict[str, Any], limit: int = 30) -> str:
    """The report's banner over an estimate on incomplete data ("" for a complete one): what is missing."""
    import html

    if facts.get("complete", False):
        return ""
    missing = facts.get("missing", [])
    rows = []
    for m in missing[:limit]:
        where = m.get("file") or (f"section {m['section']}" if "section" in m else "")
        held = f" ({m['held']:,} {m.get('kind') or 'items'})" if m.get("held") else ""
        rows.append(f"<li>{html.escape(str(m.get('dive') or 'cruise'))} {html.escape(where)}: "
                    f"{html.escape(m['what'])}{html.escape(held)}: {html.escape(str(m['reason']))}</li>")
    more = f"<li>and {len(missing) - limit} more</li>" if len(missing) > limit else ""
    return ('<div class="partial" id="partial-banner" style="border:2px solid #c60;background:#fff4e5;padding:0.5em 1em">'
            f"<strong>Incomplete data.</strong> This estimate stands on partial data: {len(missing)} item(s) "
            f"missing. Totals cover the area the surviving pings saw.<ul>{''.join(rows)}{more}</ul></div>")
