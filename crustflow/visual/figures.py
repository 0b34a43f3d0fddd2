"""Figures of the visual stage: class maps, confusion matrices, feature distributions, feature-set search."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import CLASS_COLOURS, CLASS_NAMES, pyplot, rgb_raster, save
from .features import FEATURE_SPECS


def class_map(cells: xr.Dataset, points: xr.Dataset | None, path: str | Path, *, title: str = "") -> Path:
    """A section's top view (colour point cloud) beside its class map (thesis Fig. 4-4 a, c)."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    size = float(cells.attrs.get("cell_size_m", 0.1))
    ix, iy = cells.ix.values, cells.iy.values
    x0, y0 = ix.min() * size, iy.min() * size
    grid = np.full((iy.max() - iy.min() + 1, ix.max() - ix.min() + 1), np.nan)
    grid[iy - iy.min(), ix - ix.min()] = cells.class_code.values
    extent = [0, grid.shape[1] * size, 0, grid.shape[0] * size]
    width, height = extent[1], extent[3]
    if width >= height:     # a section running east-west: panels one above the other
        fig, axes = plt.subplots(2, 1, figsize=(11, min(11, 2 * 11 * height / width + 1.8)), sharex=True, sharey=True)
    else:
        fig, axes = plt.subplots(1, 2, figsize=(min(14, 2 * 6.5 * width / height + 2.5), 7.5), sharex=True, sharey=True)
    if points is not None and points.sizes["point"]:
        image = rgb_raster(points.x.values, points.y.values, *(points[c].values for c in ("red", "green", "blue")),
                           x0=x0, y0=y0, width_m=width, height_m=height)
        axes[0].imshow(image, origin="lower", extent=extent, interpolation="nearest")
    axes[0].set_title("top view of the 3D map")
    cmap = ListedColormap([CLASS_COLOURS[k] for k in (-1, 0, 1, 2)])
    axes[1].imshow(grid, origin="lower", extent=extent, cmap=cmap, vmin=-1.5, vmax=2.5, interpolation="nearest")
    fig.legend(handles=[Patch(color=CLASS_COLOURS[k], label=n) for k, n in zip((0, 1, 2, -1), CLASS_NAMES + ("invalid",))],
               loc="lower center", ncol=4, fontsize=9, frameon=False)
    axes[1].set_title("SVM classification")
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel(f"easting - {x0:.1f} (m)")
        ax.set_ylabel(f"northing - {y0:.1f} (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return save(fig, path)


def confusion_matrices(before: dict, after: dict, path: str | Path, *, labels=("before optimisation", "after optimisation")) -> Path:
    """Two confusion matrices (rows true, columns predicted; counts and row percentages)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.3))
    for ax, s, label in zip(axes, (before, after), labels):
        m = np.asarray(s["confusion"], float)
        share = m / np.maximum(m.sum(1, keepdims=True), 1)
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        for i in range(3):
            for j in range(3):
                ax.text(j, i, f"{int(m[i, j])}\n{100 * share[i, j]:.0f} %", ha="center", va="center",
                        color="white" if share[i, j] > 0.6 else "black", fontsize=9)
        ax.set_xticks(range(3), CLASS_NAMES)
        ax.set_yticks(range(3), CLASS_NAMES)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(f"{label}\ncrust F1 {s['crust_f1']:.3f}, accuracy {s['accuracy']:.3f}", fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def feature_distributions(cells: xr.Dataset, labels: np.ndarray, path: str | Path) -> Path:
    """Distribution of each feature per labelled class (thesis Fig. 3-4)."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 5, figsize=(16, 9))
    ok = cells.valid.values & (labels >= 0)
    for ax, (name, unit, doc) in zip(axes.ravel(), FEATURE_SPECS):
        values = cells[name].values[ok]
        lo, hi = np.nanpercentile(values, [1, 99]) if values.size else (0, 1)
        bins = np.linspace(lo, hi if hi > lo else lo + 1, 40)
        for code, cname in enumerate(CLASS_NAMES):
            ax.hist(values[labels[ok] == code], bins=bins, density=True, histtype="step", color=CLASS_COLOURS[code],
                    label=cname, linewidth=1.4)
        ax.set_title(doc.split(":")[0] + f" {name}", fontsize=9)
        ax.set_xlabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(FEATURE_SPECS):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=8)
    fig.suptitle("feature distributions per labelled class")
    fig.tight_layout()
    return save(fig, path)


def feature_set_search(records: list[dict], path: str | Path) -> Path:
    """Crust F1 against the number of features, per family, test and CV (thesis Fig. 3-7)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.8))
    colours = {"image": "tab:orange", "bathymetric": "tab:brown", "mixed": "tab:purple"}
    for family, colour in colours.items():
        rows = [r for r in records if r["family"] == family]
        if not rows:
            continue
        sizes = sorted({len(r["features"]) for r in rows})
        best_test = [max(r["test_crust_f1"] for r in rows if len(r["features"]) == k) for k in sizes]
        ax.plot(sizes, best_test, "-o", color=colour, label=f"{family}: best test F1", markersize=4)
        cv = [(len(r["features"]), r["cv_crust_f1"]) for r in rows if "cv_crust_f1" in r]
        if cv:
            ax.scatter(*zip(*cv), marker="x", color=colour, label=f"{family}: finalists on CV")
    ax.set_xlabel("number of features")
    ax.set_ylabel("crust F1")
    ax.set_title("feature-set search")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)
