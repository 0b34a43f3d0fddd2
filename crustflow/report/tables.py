"""The report's tables: thesis Tables 4.3 and 4.4 and the sample validation, as HTML.

Every number in a table cell carries the summary key it shows (``data-key``) and its precision
(``data-digits``); the browser test reads them back and compares them with ``summary.json``.
"""
from __future__ import annotations

import html
from typing import Any

import numpy as np


def _fmt(value: Any, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    if isinstance(value, (int, np.integer)):
        return f"{int(value):,}"
    return f"{value:,.{digits}f}"


def _cell(key: str, value: Any, digits: int = 1) -> str:
    """A table cell that also carries which summary value it shows (``data-key``) and its precision."""
    return f'<td data-key="{html.escape(key)}" data-digits="{digits}">{_fmt(value, digits)}</td>'


def _table(header: list[str], rows: list[list[str]], cls: str = "") -> str:
    head = "".join(f'<th class="{"l" if i == 0 else ""}">{html.escape(h)}</th>' for i, h in enumerate(header))
    body = "".join("<tr>" + "".join(r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _label(text: str) -> str:
    return f'<td class="l">{html.escape(str(text))}</td>'


def _interval(key: str, pair, digits: int = 1) -> str:
    """A cell holding a [low, high] interval, each end carrying its summary key."""
    if not pair:
        return "<td>–</td>"
    return (f'<td><span data-key="{html.escape(key)}.0" data-digits="{digits}">{_fmt(pair[0], digits)}</span>–'
            f'<span data-key="{html.escape(key)}.1" data-digits="{digits}">{_fmt(pair[1], digits)}</span></td>')


def _sd_with_error(key: str, block: dict | None) -> str:
    """The variability (sd) with its uncertainty, thesis style: ``39.0 (± 3.90)``."""
    if not block:
        return "<td>–</td>"
    return (f'<td><span data-key="{key}.sd" data-digits="1">{_fmt(block["sd"], 1)}</span> (± '
            f'<span data-key="{key}.uncertainty" data-digits="2">{_fmt(block["uncertainty"], 2)}</span>)</td>')


def cruise_table(s: dict[str, Any]) -> str:
    """Thesis Table 4.3: value, variability and its uncertainty, uncertainty (linear | rss), the 90 % interval
    from the data (bootstrap; Dirichlet over the confusion counts for the corrected cover), and the samples."""
    lin, rss, smp = s["budget_linear"], s["budget_rss"], s.get("samples_estimate")
    var, boot, cover = s.get("variability") or {}, s.get("bootstrap") or {}, s.get("cover_corrected") or {}
    none = "<td>–</td>"
    rows = [
        [_label("area (m²)"), _cell("area_m2.mean", s["area_m2"]["mean"]), none,
         _cell("budget_linear.area_m2.uncertainty", lin["area_m2"]["uncertainty"]),
         _cell("budget_rss.area_m2.uncertainty", rss["area_m2"]["uncertainty"]), none, none],
        [_label("percentage cover, as classified (%)"), _cell("cover_pct.mean", s["cover_pct"]["mean"]),
         _sd_with_error("variability.cover_pct", var.get("cover_pct")),
         _cell("budget_linear.cover_pct.uncertainty", lin["cover_pct"]["uncertainty"]),
         _cell("budget_rss.cover_pct.uncertainty", rss["cover_pct"]["uncertainty"]), none, none],
    ]
    if cover.get("correctable"):
        rows.append([_label("percentage cover, corrected for the classifier (%)"),
                     _cell("cover_corrected.corrected_pct", cover["corrected_pct"]), none, none, none,
                     _interval("cover_corrected.interval_pct", cover["interval_pct"]), none])
    sample_t = (f'<td><span data-key="samples_estimate.thickness_mean_mm" data-digits="1">'
                f'{_fmt(smp["thickness_mean_mm"])}</span> (± <span data-key="samples_estimate.thickness_mean_uncertainty_mm" '
                f'data-digits="1">{_fmt(smp["thickness_mean_uncertainty_mm"])}</span>)</td>') if smp else none
    sample_m = (f'<td><span data-key="samples_estimate.mass_kg_m2" data-digits="1">{_fmt(smp["mass_kg_m2"])}</span> '
                f'(± <span data-key="samples_estimate.mass_uncertainty_kg_m2" data-digits="1">'
                f'{_fmt(smp["mass_uncertainty_kg_m2"])}</span>)</td>') if smp else none
    sample_total = (f'<td><span data-key="samples_estimate.total_t" data-digits="2">{_fmt(smp["total_t"], 2)}</span> '
                    f'(± <span data-key="samples_estimate.total_uncertainty_t" data-digits="2">'
                    f'{_fmt(smp["total_uncertainty_t"], 2)}</span>)</td>') if smp else none
    rows += [
        [_label("thickness (mm)"), _cell("thickness_mm.mean", s["thickness_mm"]["mean"]),
         _sd_with_error("variability.thickness_mm", var.get("thickness_mm")),
         _cell("budget_linear.thickness_mm.uncertainty", lin["thickness_mm"]["uncertainty"]),
         _cell("budget_rss.thickness_mm.uncertainty", rss["thickness_mm"]["uncertainty"]), none, sample_t],
        [_label("mass per unit area (kg/m²)"), _cell("mass_kg_m2.mean", s["mass_kg_m2"]["mean"]),
         _sd_with_error("variability.mass_kg_m2", var.get("mass_kg_m2")),
         _cell("mass_kg_m2.uncertainty", s["mass_kg_m2"]["uncertainty"]),
         _cell("mass_kg_m2.uncertainty_rss", s["mass_kg_m2"].get("uncertainty_rss")), none, sample_m],
        [_label("total mass (t)"), _cell("mass_t.value", s["mass_t"]["value"], 2), none,
         _cell("mass_t.uncertainty", s["mass_t"]["uncertainty"], 2),
         _cell("mass_t.uncertainty_rss", s["mass_t"].get("uncertainty_rss"), 2),
         _interval("bootstrap.interval_t", boot.get("interval_t"), 2), sample_total],
    ]
    if "total_corrected" in s:
        rows.append([_label("total mass, cover corrected for the classifier (t)"),
                     _cell("total_corrected.total_t", s["total_corrected"]["total_t"], 2), none, none, none,
                     _interval("total_corrected.interval_t", s["total_corrected"]["interval_t"], 2), none])
    header = ["", "mean", "variability: sd (± uncertainty)", "uncertainty, linear", "uncertainty, rss",
              "90 % interval from the data", f"from {smp['n']} samples" if smp else "from samples"]
    return _table(header, rows) + cruise_notes(s)


def cruise_notes(s: dict[str, Any]) -> str:
    """What the uncertainties are: the thesis's constants with the density's value, the bootstrap, the
    classifier correction, the samples."""
    lin, boot, cover, smp = s["budget_linear"], s.get("bootstrap") or {}, s.get("cover_corrected") or {}, s.get("samples_estimate")
    config = s.get("config") or {}
    density = config.get("density_kg_m3")
    parts = [f"Uncertainties are 1σ: the thesis adds the relative errors linearly (area {lin['area_m2']['relative_pct']:.2f} %, "
             f"cover {lin['cover_pct']['relative_pct']:.1f} %, thickness {lin['thickness_mm']['relative_pct']:.1f} %, "
             f"density {density:g} kg/m³ ± {config.get('density_error_pct', float('nan')):.1f} %), the root-sum-square "
             "of the same beside it; both apply to the one total in the table."]
    if boot.get("interval_t"):
        corr = boot.get("correlation") or {}
        scale = (f"correlation length scale {corr['len_scale_m']:.1f} m" if corr.get("fitted")
                 else "no correlation length could be fitted, so each transect is one block")
        parts.append(f"The 90 % interval of the total is a block bootstrap along the transects ({boot['blocks']} blocks "
                     f"of {boot['block_m']:.1f} m; {scale}), with the sound-speed and density errors drawn in."
                     + ("" if boot.get("stratified", True) else " A transect held a single block, so the blocks of "
                        "all transects were resampled together.")
                     + (" <b>Few blocks: the interval rests on little independent data.</b>" if boot.get("few_blocks") else ""))
    if cover.get("correctable"):
        parts.append(f"The corrected cover uses the classifier's crust recall {cover['tpr']:.3f} and false-crust rate "
                     f"{cover['fpr']:.3f} on {cover['crust_cells'] + cover['other_cells']:,} held-out cells "
                     f"({html.escape(str(cover.get('validated_on', 'held-out cells')))}); its interval is over those counts.")
        if cover.get("unvalidated_classes"):
            parts.append("<b>Warning:</b> no validation cell of class " + ", ".join(cover["unvalidated_classes"]) +
                         ": the correction assumes its error rates are those of the other non-crust class.")
    elif cover.get("note"):
        parts.append(f"Cover not corrected for the classifier: {html.escape(cover['note'])}.")
    if smp:
        mv = smp.get("mass_variability")
        parts.append(f'{smp["n"]} physical samples; <span data-key="samples_estimate.samples_needed" data-digits="0">'
                     f'{smp["samples_needed"]}</span> would bring the statistical error under the thickness error.'
                     + (f' Their mass variability (thickness sd × density × cover sd, thesis Table 4.3): '
                        f'<span data-key="samples_estimate.mass_variability.value_kg_m2" data-digits="1">'
                        f'{_fmt(mv["value_kg_m2"])}</span> ± <span data-key="samples_estimate.mass_variability.uncertainty_kg_m2" '
                        f'data-digits="1">{_fmt(mv["uncertainty_kg_m2"])}</span> kg/m².' if mv else ""))
    if s.get("window_centres") == "thickness_pings":
        parts.append("Windows centred only at pings with a thickness (the thesis's reading): cover and mass are biased upwards.")
    return f'<p class="small">{" ".join(parts)}</p>'


def transect_table(s: dict[str, Any]) -> str:
    """Thesis Table 4.4, and the rule that a crossing counts once in the cruise total."""
    rows = []
    for i, r in enumerate(s["transects"]):
        k = f"transects.{i}."
        rows.append([_label(r["dive"]), _cell(k + "length_m", r["length_m"]), _cell(k + "area_m2", r["area_m2"]),
                     _cell(k + "thickness_mm_mean", r["thickness_mm_mean"]), _cell(k + "thickness_mm_sd", r["thickness_mm_sd"]),
                     _cell(k + "cover_pct_mean", r["cover_pct_mean"]), _cell(k + "cover_pct_sd", r["cover_pct_sd"]),
                     _cell(k + "mass_kg_m2_mean", r["mass_kg_m2_mean"]), _cell(k + "mass_kg_m2_sd", r["mass_kg_m2_sd"]),
                     _cell(k + "total_t", r["total_t"], 2)])
    table = _table(["transect", "length (m)", "area (m²)", "thickness (mm)", "sd", "cover (%)", "sd",
                    "mass (kg/m²)", "sd", "total (t)"], rows)
    x = s.get("crossings")
    if not x:
        return table
    return table + (f'<p class="small">Crossings count once: the transect totals add up to <span data-key='
                    f'"crossings.transect_sum_t" data-digits="2">{_fmt(x["transect_sum_t"], 2)}</span> t, because each '
                    f"transect counts all of its own cells; the cruise total, <span data-key=\"crossings.cruise_t\" "
                    f'data-digits="2">{_fmt(x["cruise_t"], 2)}</span> t, counts a cell seen by two transects once.</p>')


def samples_table(s: dict[str, Any], radius_m: float) -> str:
    """Per sample: the verdict, the pings near it, the estimate with its error, the difference and z; the
    cruise-level bias below."""
    rows = []
    for i, v in enumerate(s.get("samples", [])):
        k = f"samples.{i}."
        rows.append([_label(v["sample_id"]), _cell(k + "thickness_mm", v["thickness_mm"]), _label(v["verdict"]),
                     _cell(k + "n", v["n"], 0), _cell(k + "median_mm", v["median_mm"]),
                     _cell(k + "estimate_mm", v["estimate_mm"]), _cell(k + "se_mm", v["se_mm"]),
                     _cell(k + "difference_mm", v["difference_mm"]), _cell(k + "z", v["z"]),
                     _cell(k + "nearest_ping_m", v["nearest_ping_m"]), _label("yes" if v["inside_range"] else "no")])
    table = _table(["sample", "thickness (mm)", "verdict", f"pings within {radius_m:g} m", "median (mm)",
                    "estimate (mm)", "se (mm)", "sample − estimate (mm)", "z", "nearest ping (m)",
                    "in the measured range (thesis)"], rows)
    b = s.get("sample_bias")
    if not b:
        return table
    counts = ", ".join(f"{n} {v}" for v, n in b["verdicts"].items() if n)
    if b.get("interval_mm"):
        bias = (f'Cruise-level bias (sample − estimate) over {b["n"]} judged samples: <span data-key="sample_bias.mean_mm" '
                f'data-digits="1">{_fmt(b["mean_mm"])}</span> mm, 95 % interval <span data-key="sample_bias.interval_mm.0" '
                f'data-digits="1">{_fmt(b["interval_mm"][0])}</span> to <span data-key="sample_bias.interval_mm.1" '
                f'data-digits="1">{_fmt(b["interval_mm"][1])}</span> mm'
                + (" — <b>significant</b>." if b.get("significant") else "."))
    else:
        bias = html.escape(b.get("note", ""))
    return table + (f'<p class="small">{counts}. A verdict needs at least {s["config"]["sample_min_pings"]} measured '
                    f"pings within {radius_m:g} m; z uses the estimate's standard error and the sample's own error "
                    f'({s["config"]["sample_thickness_sd_mm"]:g} mm); |z| > 2 disagrees. Samples farther than '
                    f"{radius_m:g} m from every ping are listed, not used. {bias}</p>")
