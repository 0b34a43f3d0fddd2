"""The whole method as one plain sequential script (issue #18): a readable reference, and a peer to time
`crustflow process` against on the same simulated dive.

    python -m benchmarks.reference_chain [--minutes 10] [--decimate 8] [--scenario default|hard] [--work benchmarks/work]

On the ingested store of one dive, with the same model file, and no section, record, cluster or cache:

1. cells (method.md §1): the dive's points binned into 0.1 m cells with a pandas groupby; cells with at least
   ``min_points_per_cell`` points get the 13 features (plane fit by SVD, roughness, luminosity and its entropy,
   colour means and spreads);
2. classes (§2): the model's poly-2 one-vs-one SVM on the ζ9 standardised features, evaluated in numpy from
   its support vectors and dual coefficients (what scikit-learn's ``SVC.predict`` computes), votes per pair;
3. thickness per ping (§3): ``benchmarks.peer_acoustic`` (band filter, Otsu, morphology, reframing,
   attenuation correction, stacked picking, frame by frame), footprint classes from the cells of step 2;
4. fusion (§4): cells and ping thicknesses on one grid, each pick weighted by 1 / sigma^2 of its quality band;
   thickness spread by the cone 1 - d/d_th over measured crust cells, the vertical column (thickness / cos of
   the cell's slope f1), cover and mass per unit area in the disc of radius d_th (scipy.ndimage convolutions);
   the moving window at every ping footprint; cover, mean thickness, mass and tonnes of the transect.

It departs from crustflow where crustflow handles what a simulated dive does not hold: colourless tiles, a
cell seen again on a later pass beyond the section margin (crustflow reads a section's points ±5 s), pose
faults (the same footprint call is used). The comparison prints both results side by side.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import ndimage

from . import peer_acoustic


def features(g: pd.DataFrame) -> list[float]:
    """The 13 features of one cell's points (method.md §1, f1-f13)."""
    p = g[["x", "y", "z"]].to_numpy()
    centred = p - p.mean(0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]           # least-squares plane's normal
    h = np.abs(centred @ normal)
    rgb = g[["red", "green", "blue"]].to_numpy(float)
    lum = rgb @ [0.21, 0.72, 0.07]
    hist = np.bincount(np.clip(np.floor(lum), 0, 255).astype(int), minlength=256)
    prob = hist[hist > 0] / len(g)
    return [np.degrees(np.arccos(min(1.0, abs(normal[2])))), g.z.std(), h.mean(), np.sqrt((h ** 2).sum() / (len(g) - 1)),
            lum.mean(), lum.std(ddof=1), -(prob * np.log2(prob)).sum(), *rgb.mean(0), *rgb.std(0, ddof=1)]


FEATURES = ("slope_deg", "z_std_m", "roughness_mean_m", "roughness_std_m", "luminosity_mean", "luminosity_std",
            "luminosity_entropy_bits", "red_mean", "green_mean", "blue_mean", "red_std", "green_std", "blue_std")


def cells(points: pd.DataFrame, size: float, min_points: int) -> pd.DataFrame:
    """One row per occupied cell (ix, iy): its point count and, where valid, its 13 features."""
    points = points.assign(ix=np.floor(points.x / size).astype(np.int64), iy=np.floor(points.y / size).astype(np.int64))
    groups = points.groupby(["ix", "iy"])
    counts = groups.size().rename("n_points")
    valid = counts.index[counts >= min_points]
    kept = points.set_index(["ix", "iy"]).loc[valid].groupby(level=["ix", "iy"])
    table = pd.DataFrame(kept.apply(features).tolist(), index=valid, columns=FEATURES)
    return counts.to_frame().join(table)


def svm_classes(x: np.ndarray, model) -> np.ndarray:
    """One-vs-one poly-2 SVM votes (libsvm's layout): class 0 crust, 1 nodules, 2 sediment."""
    z = (x - model.mean) / model.scale
    kernel = (model.gamma * z @ model.support_vectors.T + model.coef0) ** 2
    start = np.r_[0, np.cumsum(model.n_support)]
    votes = np.zeros((len(x), len(model.n_support)), int)
    pair = 0
    for i in range(len(model.n_support)):
        for j in range(i + 1, len(model.n_support)):
            si, sj = slice(start[i], start[i + 1]), slice(start[j], start[j + 1])
            decision = kernel[:, si] @ model.dual_coef[j - 1, si] + kernel[:, sj] @ model.dual_coef[i, sj] \
                + model.intercept[pair]
            votes[np.arange(len(x)), np.where(decision > 0, i, j)] += 1
            pair += 1
    return np.argmax(votes, axis=1)


def classify(table: pd.DataFrame, model, min_points: int) -> pd.Series:
    """Class code per cell (-1 where invalid: too few points, or a feature not finite)."""
    x = table[list(model.features)].to_numpy()
    ok = (table.n_points >= min_points).to_numpy() & np.isfinite(x).all(1)
    codes = np.full(len(table), -1)
    codes[ok] = svm_classes(x[ok], model)
    return pd.Series(codes, index=table.index, name="class_code")


def pick_weights(quality: np.ndarray, relative: np.ndarray, c) -> np.ndarray:
    """Weight of a pick: 1 / sigma^2, sigma = sqrt(pi / 2) x the mean absolute error of its quality band (of the
    weak picks' table under ``quality_relative_min`` of the frame's median quality)."""
    band = np.clip(np.searchsorted(c.quality_band_edges, np.nan_to_num(quality, nan=-np.inf), side="right") - 1, 0, None)
    weak = np.nan_to_num(relative, nan=np.inf) < c.quality_relative_min
    mae = np.where(weak, np.asarray(c.quality_band_mae_weak_mm)[band], np.asarray(c.quality_band_mae_mm)[band])
    return 1.0 / (np.sqrt(np.pi / 2) * mae) ** 2


def fuse(codes: pd.Series, slope_deg: pd.Series, hit: np.ndarray, thickness: np.ndarray, quality: np.ndarray,
         relative: np.ndarray, c) -> dict[str, np.ndarray]:
    """Fused thickness, cover and mass per unit area on the cell grid, sampled at every ping's footprint: the
    picks' weighted mean per crust cell, carried by the cone over the cells' weights, and the mass from the
    vertical column (thickness / cos of the cell's own slope)."""
    ix, iy = codes.index.get_level_values(0).to_numpy(), codes.index.get_level_values(1).to_numpy()
    r = int(np.floor(c.window_of_influence_m / c.cell_size_m))
    i0, j0 = ix.min() - r, iy.min() - r
    shape = (ix.max() - i0 + 1 + r, iy.max() - j0 + 1 + r)
    valid, crust = np.zeros(shape, bool), np.zeros(shape, bool)
    valid[ix - i0, iy - j0] = codes.to_numpy() >= 0
    crust[ix - i0, iy - j0] = codes.to_numpy() == 0
    ok = np.isfinite(hit[:, 0])
    pi = np.full(len(hit), -1)
    pj = np.full(len(hit), -1)
    pi[ok] = np.floor(hit[ok, 0] / c.cell_size_m).astype(int) - i0
    pj[ok] = np.floor(hit[ok, 1] / c.cell_size_m).astype(int) - j0
    inside = ok & (pi >= 0) & (pi < shape[0]) & (pj >= 0) & (pj < shape[1])
    picks = pd.DataFrame({"i": pi, "j": pj, "t": thickness, "w": pick_weights(quality, relative, c)})
    picks = picks[inside & np.isfinite(thickness)].assign(wt=lambda d: d.w * d.t).groupby(["i", "j"])
    sums = picks[["w", "wt"]].sum().join(picks.size().rename("n"))
    t_cell, w_cell = np.full(shape, np.nan), np.zeros(shape)
    at_cell = (sums.index.get_level_values(0), sums.index.get_level_values(1))
    t_cell[at_cell], w_cell[at_cell] = sums.wt / sums.w, sums.w / sums.n      # weighted mean, mean weight
    t_cell[~crust], w_cell[~crust] = np.nan, 0.0
    slope = np.zeros(shape)
    slope[ix - i0, iy - j0] = np.clip(np.nan_to_num(slope_deg.to_numpy()), 0, c.column_max_slope_deg)
    offsets = np.arange(-r, r + 1) * c.cell_size_m
    d = np.hypot(offsets[:, None], offsets[None, :])
    disc = (d <= c.window_of_influence_m + 1e-9).astype(float)
    cone = np.clip(1 - d / c.window_of_influence_m, 0, None) * disc

    def conv(a, k):
        return ndimage.convolve(np.asarray(a, float), k, mode="constant")

    with np.errstate(invalid="ignore", divide="ignore"):
        spread = conv(w_cell * np.nan_to_num(t_cell), cone) / conv(w_cell, cone)         # NaN: none measured near
        column = np.where(crust, spread, 0.0) / np.cos(np.radians(slope))
        cover = np.where(valid, 100 * conv(crust, disc) / conv(valid, disc), np.nan)
        known = valid & np.isfinite(column)
        mass = np.where(valid, c.density_kg_m3 * conv(np.where(known, column, 0) / 1000, disc) / conv(known, disc), np.nan)
    at = lambda grid: np.where(inside, grid[np.clip(pi, 0, shape[0] - 1), np.clip(pj, 0, shape[1] - 1)], np.nan)  # noqa: E731
    return {"cover_pct": at(cover), "mass_kg_m2": at(mass), "area_m2": float(valid.sum() * c.cell_size_m ** 2)}


def reference(store, dive: str, model) -> dict:
    """The method on one dive of the store: cover, mean thickness, mass and tonnes of its transect."""
    c = store.config()
    pts = store.points(dive)[["x", "y", "z", "red", "green", "blue"]].load().to_dataframe()
    table = cells(pts, c.cell_size_m, c.min_points_per_cell)
    codes = classify(table, model, c.min_points_per_cell)
    lookup = codes.to_dict()

    def footprint_class(x, y):
        keys = zip(np.floor(x / c.cell_size_m).astype(int).tolist(), np.floor(y / c.cell_size_m).astype(int).tolist())
        return np.array([lookup.get(k, -1) for k in keys], np.int8)

    _, thickness, hit, quality, _, relative = peer_acoustic.dive_thickness(store, dive, footprint_class)
    fused = fuse(codes, table.slope_deg, hit, thickness, quality, relative, c)
    mass = np.nanmean(fused["mass_kg_m2"])
    return {"area_m2": fused["area_m2"], "cover_pct_mean": float(np.nanmean(fused["cover_pct"])),
            "thickness_mm_mean": float(np.nanmean(thickness)), "mass_kg_m2_mean": float(mass),
            "total_t": float(mass * fused["area_m2"] / 1000), "pings_with_thickness": int(np.isfinite(thickness).sum()),
            "cells": int(len(codes)), "crust_cells": int((codes == 0).sum())}


COMPARED = ("area_m2", "cover_pct_mean", "thickness_mm_mean", "mass_kg_m2_mean", "total_t", "pings_with_thickness")


def run_reference(store_path: Path, dive: str, out: Path) -> None:
    """The script on its own (what ``--only`` runs in a fresh process): its results as JSON in ``out``."""
    from crustflow.stages.training import load_model
    from crustflow.store import CruiseStore

    store = CruiseStore(store_path)
    out.write_text(json.dumps(reference(store, dive, load_model(store, "quick"))))


def compare(store_path: Path, dive: str) -> dict:
    """`crustflow process --sequential` and this script, each in a fresh process (imports included), on the
    same store: wall and CPU seconds, and their results."""
    import sys

    from .runs import cli, cli_env, reset, timed_cpu

    reset(store_path)
    wall, cpu = timed_cpu(cli("process", "--store", store_path, "--model", "quick", "--sequential"), cli_env())
    ours = next(t for t in json.loads((store_path / "results" / "summary.json").read_text())["transects"]
                if t["dive"] == dive)
    result = store_path.parent / f"{store_path.name}-reference.json"
    ref_wall, ref_cpu = timed_cpu([sys.executable, "-m", "benchmarks.reference_chain", "--only", str(store_path),
                                   "--dive", dive, "--out", str(result)], cli_env())
    out = {"crustflow_wall_s": wall, "crustflow_cpu_s": cpu, "reference_cpu_s": ref_cpu, "reference_wall_s": ref_wall,
           "crustflow": {k: ours[k] for k in COMPARED}, "reference": json.loads(result.read_text())}
    out["cpu_ratio"] = out["reference_cpu_s"] / cpu
    out["wall_ratio"] = out["reference_wall_s"] / wall
    return out


def lines(out: dict) -> list[str]:
    rows = [f"| {k} | {out['crustflow'][k]:.4g} | {out['reference'][k]:.4g} |" for k in COMPARED]
    return [f"`crustflow process --sequential` {out['crustflow_cpu_s']:.1f} s CPU ({out['crustflow_wall_s']:.1f} s wall, "
            f"each in a fresh process: imports included) vs the reference script {out['reference_cpu_s']:.1f} s CPU "
            f"({out['reference_wall_s']:.1f} s wall): the script takes {out['cpu_ratio']:.2f}x the CPU",
            "", "| transect | crustflow | reference script |", "| --- | --- | --- |", *rows]


def main(argv=None) -> dict:
    from .bench_e2e import CRUISE, dive
    from .runs import ingested

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--decimate", type=int, default=8, help="of the points (the pings stay at full rate)")
    parser.add_argument("--scenario", choices=["default", "hard"], default="default", help="the simulated ground")
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    parser.add_argument("--model", type=Path, default=None, help="a model folder to use (default: fit a quick one)")
    parser.add_argument("--only", type=Path, default=None, help="only run the script on this store (model 'quick')")
    parser.add_argument("--dive", default=None, help="with --only: the dive")
    parser.add_argument("--out", type=Path, default=None, help="with --only: where its results go (JSON)")
    args = parser.parse_args(argv)
    if args.only is not None:
        run_reference(args.only, args.dive, args.out)
        return {}
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    folder = dive(work, args.minutes, args.decimate, scenario=args.scenario)
    name = "" if args.scenario == "default" else f"-{args.scenario}"
    store = work / f"reference{name}-{args.minutes:g}min-d{args.decimate}.zarr"
    if not (store / "models" / "quick").exists():
        store, _ = ingested(work, folder, store.name, args.model)
    out = compare(store, f"{CRUISE}-D01")
    print("\n".join(lines(out)))
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
