"""``crustflow report``: one self-contained HTML file and its figures, from a processed store."""
from __future__ import annotations

import datetime
import html
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import xarray as xr

from .. import __version__
from ..classes import CLASS_NAMES
from ..config import Config
from ..errors import IncompleteDataError
from ..products.completeness import banner_html
from ..products.summary import cruise_summary, write_summary
from ..stages.acoustic import open_section_pings
from ..stages.fusion import dive_results, open_fused
from ..stages.inputs import used_model_card
from ..store import CruiseStore, atomic_write_text, has_pings, is_done, processed_dives, read_record
from . import figures
from .block import block_section
from .tables import _fmt, _label, _table, cruise_table, samples_table, transect_table

CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1150px;
       color: #222; line-height: 1.4; padding: 0 1em; }
h1 { margin-bottom: 0.1em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f3f3f3; } td.l, th.l { text-align: left; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #555; }
.small { font-size: 0.85em; color: #555; } code { background: #f6f6f6; padding: 0 0.2em; }
details { margin: 0.5em 0; }
"""

# every image reports whether it loaded; a test reads this back from the rendered page
CHECK_SCRIPT = """
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var broken = images.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var out = document.getElementById('figure-check');
  out.setAttribute('data-images', images.length);
  out.setAttribute('data-broken', broken.length);
  out.setAttribute('data-broken-names', broken.map(function (i) { return i.getAttribute('src'); }).join(' '));
  out.textContent = images.length + ' figures, ' + broken.length + ' missing';
});
"""


def _figure(path: Path | None, out: Path, caption: str) -> str:
    if path is None:
        return ""
    rel = path.relative_to(out).as_posix()
    return (f'<figure><a href="{rel}"><img src="{rel}" alt="{html.escape(caption)}" loading="eager"></a>'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def representative_sections(store: CruiseStore, dives: list[str]) -> list[tuple[str, str, int]]:
    """(label, dive, section): the section with most crust, the one closest to half crust, and one without."""
    rows = []
    for dive in dives:
        for k in range(store.n_sections(dive)):
            rec = read_record(store, dive, "fusion", k)
            if is_done(rec) and rec["summary"]["cells"] > 50:
                rows.append((rec["summary"]["crust_cells"] / rec["summary"]["cells"], dive, k))
    if not rows:
        return []
    chosen = [("most crust", *max(rows)[1:]), ("a transition", *min(rows, key=lambda r: abs(r[0] - 0.5))[1:]),
              ("least crust", *min(rows)[1:])]
    seen, out = set(), []
    for label, dive, k in chosen:
        if (dive, k) not in seen:
            seen.add((dive, k))
            out.append((label, dive, k))
    return out


@dataclass
class ReportData:
    """What the report shows, read from the store once."""

    dives: list[str]
    config: Config
    summary: dict[str, Any]
    manifest: dict[str, Any]
    maps: dict[str, xr.Dataset]
    samples: xr.Dataset | None
    windows: dict[str, xr.Dataset]
    created: str = field(default_factory=lambda: datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))


@dataclass
class ReportFigures:
    overview: list[tuple[str, Path]]
    transects: Path
    samples: Path | None
    gallery: list[tuple[str, str, int, Path]]


MAP_NAMES = ("cover_pct", "thickness_mm", "mass_kg_m2", "thickness_sigma_mm")


def build_report(store: CruiseStore, out: str | Path, *, progress: Callable[[str], None] | None = None) -> Path:
    """Write ``out/report.html``, ``out/figures/*.png`` (300 dpi, each usable on its own) and a copy of the
    summary the tables show (``out/summary.json``)."""
    progress = progress or (lambda message: None)
    out = Path(out)
    data = read_report_data(store)
    drawn = draw_figures(store, data, out / "figures", progress)
    target = out / "report.html"
    atomic_write_text(target, render_page(store, data, drawn, out))
    write_summary(data.summary, out / "summary.json")
    return target


def read_report_data(store: CruiseStore) -> ReportData:
    """The summary, maps, samples and window series of every fully processed dive."""
    dives = processed_dives(store)
    if not dives:
        raise IncompleteDataError(f"{store.path}: no dive is fully processed yet; run `crustflow process` first")
    samples = store.samples()
    return ReportData(dives=dives, config=store.config(), summary=cruise_summary(store, dives, scope=store.dives()),
                      manifest=store.manifest(), maps={d: store.open_maps(d).load() for d in dives},
                      samples=samples.load() if samples is not None else None,
                      windows={d: dive_results(store, d)[1] for d in dives})


def draw_figures(store: CruiseStore, data: ReportData, fig_dir: Path, progress: Callable[[str], None]) -> ReportFigures:
    """Every figure of the report: overview maps, transects and sampling, sample profiles, section gallery."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    crs = (data.manifest.get("cruise") or {}).get("crs") or ""
    progress("overview maps")
    overview = [(name, figures.overview_map(data.maps, name, data.samples, crs, fig_dir / f"overview_{name}.png",
                                            percentiles=data.config.report_colour_percentiles))
                for name in MAP_NAMES if all(name in m for m in data.maps.values())]   # maps of older stores lack the sigma
    progress("transects and simulated sampling")
    transects = figures.transects_and_sampling(data.summary, fig_dir / "transects_sampling.png")
    progress("sample validation")
    px, py, pt = (np.concatenate([getattr(w, v).values for w in data.windows.values()])
                  for v in ("hit_x", "hit_y", "ping_thickness_mm"))
    samples = figures.sample_profiles(data.summary.get("samples", []), px, py, pt, data.config.sample_radius_m,
                                      fig_dir / "samples.png")
    gallery = []
    for label, dive, k in representative_sections(store, data.dives):
        progress(f"section {dive} s{k} ({label})")
        gallery.append((label, dive, k, _section_figure(store, dive, k, label, fig_dir)))
    return ReportFigures(overview, transects, samples, gallery)


def _section_figure(store: CruiseStore, dive: str, k: int, label: str, fig_dir: Path) -> Path:
    sections = store.sections(dive)
    points = store.points(dive, float(sections.t_start[k]), float(sections.t_end[k]))
    points = None if points is None else points[["x", "y", "red", "green", "blue"]].load()
    cells = open_fused(store, dive, k, "cells").load()
    win = open_fused(store, dive, k, "windows").load()
    frames = open_section_pings(store, dive, k, "frames").load() if has_pings(store, dive, k) else None
    crust = float((cells.class_code.values == 0).sum() / max(1, (cells.class_code.values >= 0).sum()) * 100)
    return figures.section_panel(points, cells, win, frames, f"{dive} section {k}: {label} ({crust:.0f} % crust cells)",
                                 fig_dir / f"section_{dive}_s{k:05d}.png")


def map_caption(name: str, percentiles: tuple[float, float]) -> str:
    """An overview map's caption; one whose colour scale is clipped to ``percentiles`` says so."""
    if figures.MAP_LABELS[name][2] is not None:
        return MAP_CAPTIONS[name]
    low, high = percentiles
    return (f"{MAP_CAPTIONS[name]} The colour scale is clipped to the {_ordinal(low)}-{_ordinal(high)} percentile of "
            "the values; arrows on the colour bar mark values beyond it, drawn in its end colours (the GeoTIFFs "
            "hold every value).")


def _ordinal(n: float) -> str:
    """1st, 2nd, 99th, 2.5th."""
    return f"{n:g}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


MAP_CAPTIONS = {"cover_pct": "Percentage cover within d_th of each cell (thesis Fig. 4-9).",
                "thickness_mm": "Crust thickness extrapolated into crust cells (thesis Fig. 4-10).",
                "mass_kg_m2": "Mass per unit area (thesis Fig. 4-11).",
                "thickness_sigma_mm": "1 sigma error of the thickness in crust cells against the true thickness, "
                                      "four parts added in quadrature: the picking error (the calibrated quality "
                                      "of the picks near each cell, neighbouring picks' errors correlated), the "
                                      "interpolation error (how much the crust changes between a cell and the "
                                      "measured cells around it: the thickness variogram of the section's batch, scaled by each "
                                      "window's own spread), the crust sound speed's spread (6.1 %, one bias "
                                      "shared by all cells: it does not average out) and a widening where many "
                                      "pings around a cell found no interface (the picks there are biased; "
                                      "fitted on simulated truth). "
                                      "Not in the thesis."}


def render_page(store: CruiseStore, data: ReportData, drawn: ReportFigures, out: Path) -> str:
    """The report's HTML, figures referenced relative to ``out``."""
    summary, config = data.summary, data.config
    cruise_id = (data.manifest.get("cruise") or {}).get("id") or store.path.stem
    parts = [f"<h1>Crust survey report: {html.escape(str(cruise_id))}</h1>", banner_html(summary),
             f'<p class="small">{len(data.dives)} transects, {_fmt(summary["area_m2"]["mean"])} m² mapped, written '
             f"{data.created} by crustflow {__version__} from <code>{html.escape(str(store.path))}</code>.</p>",
             '<p id="figure-check" class="small" data-images="" data-broken="">figures not checked yet</p>',
             "<h2>Cruise estimate (thesis Table 4.3)</h2>" + cruise_table(summary),
             "<h2>Transects (thesis Table 4.4)</h2>" + transect_table(summary),
             "<h2>Maps</h2><p>Each transect on the 0.5 m grid (the mean of the 0.1 m cells); where transects "
             "cross, the later one is drawn on top. Triangles: physical samples.</p>"]
    parts += [_figure(path, out, map_caption(name, config.report_colour_percentiles)) for name, path in drawn.overview]
    parts.append("<h2>Mass per transect and simulated sampling</h2>" +
                 _figure(drawn.transects, out, "Mass per unit area per transect (mean ± sd) and the estimate from k "
                                               "random measurement points, 50 draws each (thesis Fig. 4-17)."))
    parts.append(block_section(store, out))
    parts.append("<h2>Validation against physical samples (thesis 4.4.1)</h2>" +
                 samples_table(summary, config.sample_radius_m) +
                 _figure(drawn.samples, out, f"Measured thickness within {config.sample_radius_m:g} m of each sample "
                                             "against distance; the sample's thickness as a red line, the measured "
                                             "range shaded (thesis Figs. 4-12 to 4-16)."))
    parts.append("<h2>Section gallery (thesis Figs. 4-4, 4-5)</h2>")
    parts += [_figure(path, out, f"{dive} section {k}, {label}: top view with ping footprints, classes, thickness, "
                                 "acoustic frame, and cover and mass along the trace.")
              for label, dive, k, path in drawn.gallery]
    parts.append(classifier_card(store, data.dives))
    parts.append(provenance(store, data.manifest, config, data.created))
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>crustflow report '
            f"{html.escape(str(cruise_id))}</title><style>{CSS}</style></head><body>{''.join(parts)}"
            f"<script>{CHECK_SCRIPT}</script></body></html>")


def classifier_card(store: CruiseStore, dives: list[str]) -> str:
    """Features, kernel, scores, confusion matrix, training dives and id of the model(s) used."""
    used = sorted({(read_record(store, d, "visual", k) or {}).get("model") or ""
                   for d in dives for k in range(store.n_sections(d))} - {""})
    parts = ["<h2>Classifier</h2>"]
    for model_id in used:
        card = used_model_card(store, model_id)
        if card is None:
            parts.append(f"<p>model <code>{html.escape(model_id)}</code> (its attributes were not kept with the "
                         "results, and the store holds no model of that id)</p>")
            continue
        m = card.get("metadata") or {}
        cv = (m.get("scores") or {}).get("cv") or {}
        test = (m.get("scores") or {}).get("test") or {}
        kernel = str(card.get("kernel"))
        gamma = f", γ = {card['gamma']:g}" if kernel in ("poly", "rbf") and card.get("gamma") is not None else ""
        parts.append(f"<p>model <code>{html.escape(model_id)}</code>: {html.escape(kernel)} kernel, C = {card.get('C'):g}"
                     f"{gamma}; trained on <b>{html.escape(str(m.get('training_dive')))}</b>"
                     f"{', cross-validated on ' + html.escape(str(m['cv_dive'])) if m.get('cv_dive') else ''}.</p>")
        note = (m.get("selection") or {}).get("note")
        if note:
            parts.append(f"<p class='small'>Model selection: {html.escape(note)}.</p>")
        parts.append("<p>features: " + ", ".join(f"<code>{html.escape(f)}</code>" for f in card.get("features", [])) + "</p>")
        if cv or test:
            rows = [[_label(which), f"<td>{_fmt(s.get('crust_f1'), 3)}</td>", f"<td>{_fmt(s.get('crust_precision'), 3)}</td>",
                     f"<td>{_fmt(s.get('crust_recall'), 3)}</td>", f"<td>{_fmt(s.get('accuracy'), 3)}</td>",
                     f"<td>{_fmt(s.get('n'), 0)}</td>"] for which, s in (("test", test), ("cross-validation", cv)) if s]
            parts.append(_table(["", "crust F1", "precision", "recall", "accuracy", "cells"], rows))
        confusion = cv.get("confusion") or test.get("confusion")
        if confusion:
            rows = [[_label(f"true {n}")] + [f"<td>{_fmt(v, 0)}</td>" for v in row] for n, row in zip(CLASS_NAMES, confusion)]
            parts.append("<p class='small'>confusion matrix (" + ("cross-validation" if cv.get("confusion") else "test") +
                         ")</p>" + _table([""] + [f"predicted {n}" for n in CLASS_NAMES], rows))
            missing = [n for n, row in zip(CLASS_NAMES, confusion) if not sum(row)]
            if missing:
                parts.append("<p class='small'><b>Warning:</b> no validation cell of class " + ", ".join(missing) +
                             ": its scores are unknown, and this model was never checked on it.</p>")
    return "".join(parts)


def provenance(store: CruiseStore, manifest: dict, config, now: str) -> str:
    rows = [[_label(k), f'<td class="l"><code>{html.escape(json.dumps(v))}</code></td>'] for k, v in config.values().items()]
    files = []
    for dive, info in sorted(manifest["dives"].items()):
        for name, entry in sorted(info["files"].items()):
            files.append([_label(dive), _label(name), f'<td class="l"><code>{entry["sha256"][:16]}</code></td>',
                          f"<td>{_fmt(entry.get('size'), 0)}</td>", _label(entry.get("ingested_at", ""))])
    for name, entry in sorted(manifest.get("cruise_files", {}).items()):
        files.append([_label("cruise"), _label(name), f'<td class="l"><code>{entry["sha256"][:16]}</code></td>',
                      f"<td>{_fmt(entry.get('size'), 0)}</td>", _label(entry.get("ingested_at", ""))])
    return ("<h2>Provenance</h2>"
            f"<p>crustflow {__version__}; report written {now}; config hash <code>{config.config_hash()}</code>; "
            f"store <code>{html.escape(str(store.path))}</code>.</p>"
            "<details><summary>configuration (every constant)</summary>" + _table(["constant", "value"], rows) +
            "</details><details><summary>files ingested (SHA-256)</summary>" +
            _table(["dive", "file", "sha256", "bytes", "ingested"], files) + "</details>")
