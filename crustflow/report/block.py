"""The report's block section (issue #19): shown when ``crustflow block`` has written results into the store."""
from __future__ import annotations

import html
import json
import shutil
from pathlib import Path
from typing import Any

from ..store import CruiseStore, layout


def block_summaries(store: CruiseStore) -> list[tuple[Path, dict[str, Any]]]:
    """(folder, summary) of every block estimate stored under ``results/block/<name>/block.json``."""
    return [(path.parent, json.loads(path.read_text()))
            for path in sorted(layout.block(store.path).glob("*/block.json"))]


def _n(value: Any, digits: int = 1) -> str:
    return "–" if value is None else f"{value:,.{digits}f}"


def _row(label: str, key: str, value: Any, digits: int = 1) -> str:
    return (f'<tr><td class="l">{html.escape(label)}</td>'
            f'<td data-key="{html.escape(key)}" data-digits="{digits}">{_n(value, digits)}</td></tr>')


def block_table(s: dict[str, Any]) -> str:
    sim = s["simulation"]
    rows = [_row("block area (m²)", "polygon_area_m2", s["polygon_area_m2"], 0),
            _row("kriged total (t)", "kriged_total_t", s["kriged_total_t"]),
            *(_row(f"{k.upper()} of {sim['realisations']} simulations (t)", f"simulation.{k}_t", sim[f"{k}_t"])
              for k in ("p10", "p50", "p90")),
            _row("mean of the simulations (t)", "simulation.mean_t", sim["mean_t"]),
            _row("sd of the simulations (t)", "simulation.sd_t", sim["sd_t"])]
    band = s.get("simulation_with_survey_errors")
    if band:
        rows.append(_row(f"P10 with the survey's ±{band['relative_pct']:.1f} % mass error (t)",
                         "simulation_with_survey_errors.p10_t", band["p10_t"]))
        rows.append(_row(f"P90 with the survey's ±{band['relative_pct']:.1f} % mass error (t)",
                         "simulation_with_survey_errors.p90_t", band["p90_t"]))
    if s.get("surveyed_area"):
        rows.append(_row("surveyed swaths alone, summary.json (t)", "surveyed_area.mass_t", s["surveyed_area"]["mass_t"], 2))
    classes = "".join(
        f'<tr><td class="l">{html.escape(name)}</td><td>{_n(r["area_m2"], 0)}</td>'
        f'<td data-key="classes.{name}.kriged_t" data-digits="1">{_n(r["kriged_t"])}</td>'
        f'<td>{_n(r["p10_t"])}</td><td>{_n(r["p90_t"])}</td></tr>' for name, r in s["classes"].items())
    models = "".join(
        f'<tr><td class="l">{html.escape(name)}</td><td class="l">{v["model"]["model"]}</td>'
        f'<td>{v["model"]["nugget"]:.3g}</td><td>{v["model"]["sill"]:.3g}</td><td>{v["model"]["range_m"]:.1f}</td>'
        f'<td>{v["model"]["r2"]:.2f}</td><td>{_n(v["cv_leave_one_transect_out"]["rmse"], 2)}</td>'
        f'<td>{_n(v["cv_leave_one_transect_out"]["msse"], 2)}</td></tr>' for name, v in s["variables"].items())
    return (f"<table><tbody>{''.join(rows)}</tbody></table>"
            "<table><thead><tr><th class=\"l\">class</th><th>area (m²)</th><th>kriged (t)</th><th>P10 (t)</th>"
            f"<th>P90 (t)</th></tr></thead><tbody>{classes}</tbody></table>"
            "<table><thead><tr><th class=\"l\">variable</th><th class=\"l\">model</th><th>nugget</th><th>sill</th>"
            "<th>range (m)</th><th>r²</th><th>CV RMSE</th><th>CV MSSE</th></tr></thead>"
            f"<tbody>{models}</tbody></table>")


def block_section(store: CruiseStore, out: Path) -> str:
    """HTML of every stored block estimate with its figures copied into ``out/figures``; "" when there is none."""
    found = block_summaries(store)
    if not found:
        return ""
    parts = ["<h2>Block estimate</h2><p>Tonnes in a block between and around the transects, from the 0.5 m maps "
             "averaged onto block cells, variograms, ordinary kriging and conditional simulations (README, "
             "“Block estimate”). Ground far from every transect is inferred at best.</p>"]
    for folder, s in found:
        name = folder.name
        parts.append(f"<h3>{html.escape(name)}: {s['cells_inside']:,} cells of {s['cell_m']:g} m, "
                     f"{s['data']['cells']:,} with data from {len(s['data']['dives'])} dives</h3>")
        parts.append(f'<div class="block" data-block="{html.escape(name)}">{block_table(s)}</div>')
        for warning in s.get("warnings", []):
            parts.append(f'<p class="small">warning: {html.escape(warning)}</p>')
        for figure, caption in (("variograms", "Experimental variograms (all directions, along and across the "
                                               "transects; marker size by pairs) and the fitted models."),
                                ("maps", "Kriged mass per unit area, its kriging standard deviation, the confidence "
                                         "classes, kriged cover and thickness, and the block data."),
                                ("tonnage", "Block totals of the conditional simulations with P10, P50 and P90.")):
            source = folder / "figures" / f"{figure}.png"
            if source.exists():
                target = out / "figures" / f"block_{name}_{figure}.png"
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source, target)
                rel = target.relative_to(out).as_posix()
                parts.append(f'<figure><a href="{rel}"><img src="{rel}" alt="{html.escape(caption)}" loading="eager">'
                             f"</a><figcaption>{html.escape(caption)}</figcaption></figure>")
    return "".join(parts)
