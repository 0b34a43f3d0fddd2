"""Figures of a block estimate: variograms with their models, the maps, the tonnage distribution."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plotting import pyplot, save
from . import confidence as C
from .estimate import BlockEstimate

LABELS = {"mass_kg_m2": "mass per unit area (kg/m²)", "cover_pct": "percentage cover (%)",
          "thickness_mm": "thickness (mm)"}
DIRECTION_STYLE = {"omni": ("k", "o", "all directions"), "along": ("tab:blue", "^", "along transects"),
                   "across": ("tab:orange", "s", "across transects")}


def variogram_figure(est: BlockEstimate, path: Path) -> Path:
    """One panel per variable: the experimental variograms (marker size by pairs) and the fitted model."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(est.variables), figsize=(5 * len(est.variables), 4))
    for ax, (name, r) in zip(np.atleast_1d(axes), est.variables.items()):
        top = 0.0
        for key, exp in r.experimental.items():
            colour, marker, label = DIRECTION_STYLE[key]
            sizes = 10 + 60 * exp.pairs / max(1, exp.pairs.max())
            ax.scatter(exp.lag_m, exp.gamma, s=sizes, c=colour, marker=marker, label=label, alpha=0.8)
            top = max(top, float(exp.gamma.max()) if len(exp.gamma) else 0.0)
            lag_max = float(exp.lag_m.max()) if len(exp.lag_m) else 1.0
        lags = np.linspace(0, lag_max, 200)
        m = r.model
        ax.plot(lags, m.gamma(lags), "r-", label=f"{m.name}: nugget {m.nugget:.3g}, sill {m.sill:.3g}, "
                                                 f"range {m.range_m:.0f} m (r² {m.r2:.2f})")
        ax.set_xlabel("lag (m)")
        ax.set_ylabel("semivariance")
        ax.set_title(LABELS[name])
        ax.set_ylim(0, 1.15 * max(top, m.sill))
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return save(fig, path)


def _image(ax, grid, values, title, **kwargs):
    extent = (grid.x[0] - grid.cell_m / 2, grid.x[-1] + grid.cell_m / 2,
              grid.y[0] - grid.cell_m / 2, grid.y[-1] + grid.cell_m / 2)
    image = ax.imshow(np.ma.masked_invalid(values).T, origin="lower", extent=extent, **kwargs)
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    return image


def maps_figure(est: BlockEstimate, path: Path, rings: list[np.ndarray]) -> Path:
    """Kriged mass per unit area with the data cells, its kriging standard deviation, the classes, and the
    kriged cover and thickness."""
    from matplotlib.colors import ListedColormap

    plt = pyplot()
    grid = est.grid
    fig, axes = plt.subplots(2, 3, figsize=(15, 9))
    mass = est.variables["mass_kg_m2"]
    panels = [(mass.estimate, "kriged mass per unit area (kg/m²)", "viridis"),
              (np.sqrt(mass.variance), "kriging standard deviation (kg/m²)", "magma"),
              (None, "confidence class", None),
              (est.variables["cover_pct"].estimate, "kriged cover (%)", "cividis"),
              (est.variables["thickness_mm"].estimate, "kriged thickness (mm)", "plasma")]
    for ax, (values, title, cmap) in zip(axes.ravel(), panels):
        if values is None:
            codes = np.where(est.classes >= 0, est.classes, np.nan).astype(float)
            _image(ax, grid, codes, title, cmap=ListedColormap(C.CLASS_COLOURS), vmin=-0.5, vmax=2.5)
            for code, name in enumerate(C.CLASS_NAMES):
                ax.plot([], [], "s", color=C.CLASS_COLOURS[code], label=name)
            ax.legend(fontsize=7, loc="upper right")
        else:
            fig.colorbar(_image(ax, grid, values, title, cmap=cmap), ax=ax, shrink=0.8)
        ax.plot(rings[0][:, 0], rings[0][:, 1], "k-", lw=0.8)
    ax = axes.ravel()[5]
    sc = ax.scatter(est.data.x, est.data.y, c=est.data.values["mass_kg_m2"], s=4, cmap="viridis")
    ax.plot(rings[0][:, 0], rings[0][:, 1], "k-", lw=0.8)
    ax.set_title(f"block data: {len(est.data)} cells of {grid.cell_m:g} m from {len(est.dives)} dives", fontsize=9)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    fig.colorbar(sc, ax=ax, shrink=0.8)
    fig.tight_layout()
    return save(fig, path)


def tonnage_figure(est: BlockEstimate, path: Path, *, surveyed_t: float | None = None,
                   true_t: float | None = None) -> Path:
    """Histogram of the realisations' block totals with P10/P50/P90, the kriged total, and (if given) the
    surveyed-area total and the true total."""
    plt = pyplot()
    s = est.summary["simulation"]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.hist(est.totals.total_t, bins=max(10, len(est.totals.total_t) // 8), color="#9ecae1", edgecolor="white")
    for key, style in (("p10_t", ":"), ("p50_t", "-"), ("p90_t", ":")):
        ax.axvline(s[key], color="k", ls=style, lw=1)
    ax.axvline(est.summary["kriged_total_t"], color="tab:red", lw=1.5, label=f"kriged {est.summary['kriged_total_t']:,.0f} t")
    if true_t is not None:
        ax.axvline(true_t, color="tab:green", lw=2, label=f"true {true_t:,.0f} t")
    title = f"block total: P10 {s['p10_t']:,.0f} / P50 {s['p50_t']:,.0f} / P90 {s['p90_t']:,.0f} t"
    if surveyed_t is not None:
        title += f"\n(surveyed swaths alone: {surveyed_t:,.1f} t)"
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(f"tonnes in the block ({s['realisations']} conditional simulations)")
    ax.set_ylabel("realisations")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path)
