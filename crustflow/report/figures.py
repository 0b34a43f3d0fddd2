"""The report's figures, drawn from the 0.5 m maps, the window series and a few sections' points."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..plotting import CLASS_COLOURS, CLASS_NAMES, pyplot, rgb_raster, save

PRINT_DPI = 300
MAP_LABELS = {"cover_pct": ("percentage cover (%)", "viridis", (0, 100)),
              "thickness_mm": ("crust thickness (mm)", "magma_r", None),
              "mass_kg_m2": ("mass per unit area (kg/m²)", "YlGnBu", None),
              "thickness_sigma_mm": ("1σ error of the thickness (mm)", "cividis", None)}


def _scale_bar(ax, extent_m: float) -> None:
    """A scale bar of a round length about a fifth of the axes' width."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    target = extent_m / 5
    length = max(0.1, 10 ** np.floor(np.log10(target)))
    for step in (5, 2):
        if step * length <= target:
            length *= step
            break
    label = f"{length:g} m" if length < 1000 else f"{length / 1000:g} km"
    ax.add_artist(AnchoredSizeBar(ax.transData, length, label, "lower right", pad=0.5, frameon=True, size_vertical=0))


def colour_limits(values: np.ndarray, limits: tuple[float, float] | None,
                  percentiles: tuple[float, float]) -> tuple[float, float]:
    """A map's colour scale: its fixed ``limits`` (``MAP_LABELS``), else the ``percentiles`` (low, high) of its finite
    ``values`` (0-1 when it has none)."""
    if limits is not None:
        return limits
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if not len(values):
        return 0.0, 1.0
    low, high = np.percentile(values, percentiles)
    return float(low), float(high)


def colour_extend(values: np.ndarray, vmin: float, vmax: float) -> str:
    """matplotlib's colour-bar ``extend`` for ``values`` drawn between ``vmin`` and ``vmax``: an arrow on each side
    where some were clipped ("neither", "min", "max" or "both")."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    low, high = bool((values < vmin).any()), bool((values > vmax).any())
    return {(False, False): "neither", (True, False): "min", (False, True): "max", (True, True): "both"}[(low, high)]


def overview_map(maps: dict[str, xr.Dataset], name: str, samples: xr.Dataset | None, crs: str, path: Path, *,
                 percentiles: tuple[float, float]) -> Path:
    """All transects' 0.5 m map of ``name`` (thesis Figs. 4-9 to 4-11), sample locations as triangles; a map
    without fixed limits (``MAP_LABELS``) has its colour scale clipped to these ``percentiles`` of its values
    (``report_colour_percentiles``).

    Each 0.5 m cell is drawn as a square of its true size, or of a few pixels where the cruise is so large
    that a true-size cell would vanish (transects stay visible; crossings show where they overlap).
    """
    plt = pyplot()
    label, cmap, limits = MAP_LABELS[name]
    xs = np.concatenate([np.repeat(m.x.values, m.sizes["y"]) for m in maps.values()])
    ys = np.concatenate([np.tile(m.y.values, m.sizes["x"]) for m in maps.values()])
    values = np.concatenate([m[name].values.ravel() for m in maps.values()])
    surveyed = np.concatenate([m["cells"].values.ravel() > 0 for m in maps.values()])
    xs, ys, values = xs[surveyed], ys[surveyed], values[surveyed]
    ok = np.isfinite(values)
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    pad = 0.05 * max(x1 - x0, y1 - y0, 5.0)
    width, height = x1 - x0 + 2 * pad, y1 - y0 + 2 * pad
    fig_w = 9.0
    fig_h = float(np.clip(fig_w * height / width, 4.0, 11.0))
    fig, ax = plt.subplots(figsize=(fig_w, fig_h))
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    fig.canvas.draw()
    metres_per_point = width / (ax.get_window_extent().width * 72 / fig.dpi)
    cell = float(next(iter(maps.values())).attrs.get("map_cell_size_m", 0.5))
    side_pt = max(cell / metres_per_point, 2.5)
    vmin, vmax = colour_limits(values[ok], limits, percentiles)
    # surveyed map cells without a value (e.g. crust too far from any measured ping) in light grey, in the legend
    ax.scatter(xs[~ok], ys[~ok], s=side_pt ** 2, marker="s", c="#dddddd", linewidths=0)
    art = ax.scatter(xs[ok], ys[ok], s=side_pt ** 2, marker="s", c=values[ok], cmap=cmap, vmin=vmin, vmax=vmax,
                     linewidths=0)
    for dive, m in maps.items():
        have = np.isfinite(m[name].values)
        if have.any():
            i, j = np.argwhere(have)[0]
            ax.annotate(dive, (m.x.values[i], m.y.values[j]), xytext=(4, 8), textcoords="offset points", fontsize=8,
                        ha="left", bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.7, "linewidth": 0})
    if samples is not None and samples.sizes["sample"]:
        ax.scatter(samples.x.values, samples.y.values, marker="^", s=60, facecolor="white", edgecolor="black",
                   linewidths=1.0, label="physical samples", zorder=5)
        for sid, sx, sy in zip(samples.sample_id.values, samples.x.values, samples.y.values):
            ax.annotate(str(sid), (sx, sy), xytext=(5, -3), textcoords="offset points", fontsize=7, zorder=6)
    handles = ax.get_legend_handles_labels()[0]
    if (~ok).any():
        from matplotlib.patches import Patch

        handles.append(Patch(facecolor="#dddddd", label="surveyed, no value"))
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8)
    # a clipped scale says so: arrows where values lie beyond it (the caption says which percentiles)
    fig.colorbar(art, ax=ax, label=label, shrink=0.8, extend=colour_extend(values[ok], vmin, vmax))
    ax.set_xlabel(f"easting (m, {crs})")
    ax.set_ylabel(f"northing (m, {crs})")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(axis="x", labelrotation=20)
    _scale_bar(ax, width)
    ax.set_title(f"{label} on the {cell:g} m grid")
    fig.tight_layout()
    return save(fig, path, dpi=PRINT_DPI)


def transects_and_sampling(summary: dict[str, Any], path: Path) -> Path:
    """Mass per unit area of each transect (mean ± sd) beside the simulated sampling (thesis Fig. 4-17)."""
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.4]})
    rows = summary["transects"]
    names = [r["dive"] for r in rows] + ["cruise"]
    means = [r["mass_kg_m2_mean"] for r in rows] + [summary["cruise"]["mass_kg_m2_mean"]]
    sds = [r["mass_kg_m2_sd"] for r in rows] + [summary["cruise"]["mass_kg_m2_sd"]]
    colours = ["tab:blue"] * len(rows) + ["tab:red"]
    left.bar(range(len(names)), means, yerr=sds, color=colours, capsize=4, alpha=0.85)
    left.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
    left.set_ylabel("mass per unit area (kg/m²), mean ± sd")
    left.set_title("per transect")
    sampling = summary["simulated_sampling"]
    k = np.array([s["k"] for s in sampling])
    m = np.array([s["mean_kg_m2"] for s in sampling])
    sd = np.array([s["sd_kg_m2"] for s in sampling])
    full = summary["cruise"]["mass_kg_m2_mean"]
    right.axhline(full, color="tab:red", linewidth=1, label=f"all measurements: {full:.1f} kg/m²")
    right.errorbar(np.arange(len(k)), m, yerr=sd, fmt="o", color="black", capsize=4, label="k random points, 50 draws: mean ± sd")
    right.set_xticks(np.arange(len(k)), [str(v) for v in k])
    right.set_xlabel("measurement points k (equally from each transect)")
    right.set_ylabel("estimated mass per unit area (kg/m²)")
    right.set_title("simulated sampling (thesis Fig. 4-17)")
    right.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return save(fig, path, dpi=PRINT_DPI)


def sample_profiles(rows: list[dict], ping_x: np.ndarray, ping_y: np.ndarray, thickness_mm: np.ndarray,
                    radius_m: float, path: Path) -> Path | None:
    """For each sample with measurements nearby: their thickness against distance, the sample's as a line
    (thesis Figs. 4-12 to 4-16)."""
    fig = sample_profiles_figure(rows, ping_x, ping_y, thickness_mm, radius_m)
    return None if fig is None else save(fig, path, dpi=PRINT_DPI)


def sample_profiles_figure(rows: list[dict], ping_x: np.ndarray, ping_y: np.ndarray, thickness_mm: np.ndarray,
                           radius_m: float):
    """The figure of :func:`sample_profiles` (None without a sample with measurements nearby); each panel's legend
    lies below it, off the data, and names every band."""
    near = [r for r in rows if r.get("n")]
    if not near:
        return None
    plt = pyplot()
    cols = min(3, len(near))
    nrows = int(np.ceil(len(near) / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 4.2 * nrows), squeeze=False)
    ok = np.isfinite(thickness_mm) & np.isfinite(ping_x)
    for ax, r in zip(axes.ravel(), near):
        d = np.hypot(ping_x[ok] - r["x"], ping_y[ok] - r["y"])
        inside = d <= radius_m
        ax.plot(d[inside], thickness_mm[ok][inside], ".", markersize=2, color="tab:blue", label="measured (pings)")
        ax.axhspan(r["min_mm"], r["max_mm"], color="tab:blue", alpha=0.08,
                   label=f"measured range {r['min_mm']:.1f}-{r['max_mm']:.1f} mm")
        ax.axhline(r["thickness_mm"], color="tab:red", linewidth=1.5, label=f"sample {r['thickness_mm']:.1f} mm")
        if r.get("estimate_mm") is not None:
            ax.axhspan(r["estimate_mm"] - 2 * r["se_mm"], r["estimate_mm"] + 2 * r["se_mm"], color="tab:orange", alpha=0.2,
                       label=f"estimate {r['estimate_mm']:.1f} ± 2 se")
        ax.set_xlim(0, radius_m)
        ax.set_xlabel("distance from the sample (m)")
        ax.set_ylabel("thickness (mm)")
        z = f", z = {r['z']:+.1f}" if r.get("z") is not None else ""
        ax.set_title(f"{r['sample_id']}: {r.get('verdict', '')}{z}", fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    for ax in axes.ravel()[len(near):]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def _along_across(x: np.ndarray, y: np.ndarray):
    """A rotation to along-track (u) and across-track (v) coordinates from the principal axis of x, y."""
    cx, cy = float(np.mean(x)), float(np.mean(y))
    cov = np.cov(np.vstack([x - cx, y - cy])) if len(x) > 2 else np.eye(2)
    w, v = np.linalg.eigh(cov)
    ux, uy = v[:, np.argmax(w)]
    if ux < 0:
        ux, uy = -ux, -uy

    def rotate(px, py):
        px, py = np.asarray(px) - cx, np.asarray(py) - cy
        return px * ux + py * uy, -px * uy + py * ux

    return rotate


def section_panel(points: xr.Dataset | None, cells: xr.Dataset, windows: xr.Dataset, frames: xr.Dataset | None,
                  title: str, path: Path) -> Path:
    """Thesis Figs. 4-4 / 4-5 for one section: top view with ping footprints, class map, thickness map,
    acoustic frame, and cover and mass along the trace."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    rotate = _along_across(cells.x.values, cells.y.values)
    cu, cv = rotate(cells.x.values, cells.y.values)
    u0, u1, v0, v1 = cu.min() - 0.1, cu.max() + 0.1, cv.min() - 0.1, cv.max() + 0.1
    aspect = (v1 - v0) / max(u1 - u0, 1e-6)          # the maps' height / width, drawn at equal scale
    map_h = float(np.clip(11 * aspect, 0.8, 4.0))
    fig = plt.figure(figsize=(12, 3 * map_h + 6.5), layout="constrained")
    grid = fig.add_gridspec(5, 1, height_ratios=[map_h, map_h, map_h, 3.4, 2.6])
    ax_top, ax_cls, ax_thk = (fig.add_subplot(grid[i]) for i in range(3))
    ax_frame = fig.add_subplot(grid[3])
    ax_series = fig.add_subplot(grid[4], sharex=ax_top)
    for ax in (ax_cls, ax_thk):
        ax.sharex(ax_top)
        ax.sharey(ax_top)
    pixel = 0.01
    if points is not None and points.sizes["point"]:
        pu, pv = rotate(points.x.values, points.y.values)
        image = rgb_raster(pu, pv, *(points[c].values for c in ("red", "green", "blue")), x0=u0, y0=v0,
                           width_m=u1 - u0, height_m=v1 - v0, pixel_m=pixel)
        ax_top.imshow(image, origin="lower", extent=[u0, u0 + image.shape[1] * pixel, v0, v0 + image.shape[0] * pixel],
                      interpolation="nearest")
    hit = np.isfinite(windows.hit_x.values)
    wu, wv = rotate(windows.hit_x.values[hit], windows.hit_y.values[hit])
    ax_top.plot(wu, wv, ".", color="yellow", markersize=1.5, label="ping footprints")
    ax_top.legend(loc="upper right", fontsize=7, markerscale=5)
    ax_top.set_title("top view of the 3D map with the ping footprints")
    size = 0.1

    def cell_image(ax, values, **kwargs):
        return ax.scatter(cu, cv, c=values, marker="s", s=(72 * size / ((u1 - u0) / 11.5)) ** 2 * 0.9, linewidths=0, **kwargs)

    codes = cells.class_code.values
    cmap = ListedColormap([CLASS_COLOURS[k] for k in (-1, 0, 1, 2)])
    cell_image(ax_cls, codes, cmap=cmap, vmin=-1.5, vmax=2.5)
    ax_cls.legend(handles=[Patch(color=CLASS_COLOURS[k], label=n) for k, n in zip((0, 1, 2, -1), CLASS_NAMES + ("invalid",))],
                  loc="upper right", ncol=4, fontsize=7)
    ax_cls.set_title("classification (SVM)")
    thickness = cells.thickness_mm.values
    crust = codes == 0
    shown = np.where(crust, thickness, np.nan)
    if np.isfinite(shown).any():
        art = cell_image(ax_thk, shown, cmap="magma_r")
        fig.colorbar(art, cax=ax_thk.inset_axes([1.01, 0.0, 0.012, 1.0]), label="thickness (mm)")
    else:                                         # an empty map with a -0.1..0.1 colour bar says nothing
        ax_thk.text(0.5, 0.5, "no crust in this section" if not crust.any() else "no crust thickness measured nearby",
                    ha="center", va="center", transform=ax_thk.transAxes)
    ax_thk.set_title("crust thickness, extrapolated into crust cells")
    for ax in (ax_top, ax_cls, ax_thk):
        ax.set_xlim(u0, u1)
        ax.set_ylim(v0, v1)
        ax.set_aspect("equal")
        ax.set_ylabel("across (m)")
        ax.set_xlabel("along track (m)")
    if frames is not None and frames.sizes.get("trace", 0):
        depth_mm = frames.depth_m.values * 1000
        trace = frames.trace_m.values
        ax_frame.imshow(np.log10(frames.spatial.values + 1), aspect="auto", cmap="gray_r",
                        extent=[trace[0], trace[-1], depth_mm[-1], depth_mm[0]])
        picked = frames.picked_row.values
        ok = picked >= 0
        ax_frame.plot(trace[ok], depth_mm[picked[ok]], ".", color="tab:cyan", markersize=1.5, label="interface")
        ax_frame.legend(loc="lower right", fontsize=7, markerscale=5)
        ax_frame.set_xlabel("trace distance (m)")
    else:
        ax_frame.text(0.5, 0.5, "no pings in this section", ha="center", va="center", transform=ax_frame.transAxes)
    ax_frame.set_ylabel("depth below seafloor (mm)")
    ax_frame.set_title("acoustic spatial frame (log envelope, attenuation corrected)")
    order = np.argsort(wu)
    ax_series.plot(wu[order], windows.cover_pct.values[hit][order], color="tab:green", linewidth=1, label="cover (%)")
    ax_series.set_ylabel("cover (%)", color="tab:green")
    ax_series.set_ylim(0, 105)
    twin = ax_series.twinx()
    twin.plot(wu[order], windows.mass_kg_m2.values[hit][order], color="tab:purple", linewidth=1, label="mass (kg/m²)")
    twin.set_ylabel("mass per unit area (kg/m²)", color="tab:purple")
    twin.set_ylim(0, None)
    ax_series.set_xlabel("along track (m)")
    ax_series.set_title("moving window (d_th) at each ping footprint")
    fig.suptitle(title)
    return save(fig, path, dpi=PRINT_DPI)
