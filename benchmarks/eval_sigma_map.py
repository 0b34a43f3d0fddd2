"""The thickness sigma map against the simulator's truth (issue 14): the share of crust cells whose fused
thickness lies within 1 and 2 sigma of the truth, per scenario, on seeds the model never saw.

    python -m benchmarks.eval_sigma_map --seeds 5 6 7 --minutes 10 --out /tmp/eval-sigma

For each scenario and seed one dive is simulated and run through the acoustic stage as in
``benchmarks.calibrate_quality`` (stacked picker, footprint classes from the truth); its pings and the truth
cells are kept in ``--out`` (``SCENARIO-SEED.npz``), so a rerun only fuses. The truth cells (true class) are
fused with the pings over the whole dive (``crustflow.fusion.maps.fuse_cells``), and every crust cell with a
fused thickness is scored twice:

* **at the truth's sound speed**: the fused thickness against what the true travel time gives at the reference
  speed (the true thickness x V_res / v_true), i.e. picking and interpolation alone, against the map's
  sigma without its sound-speed part (picking, interpolation, silent pings);
* **at the reference speed** (what a user gets): the fused thickness against the true thickness, against the
  whole sigma map (picking, interpolation and the sound-speed spread the config records).

Cells with a pick of their own and cells filled from neighbours only are reported apart.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .calibrate_quality import V_RES_M_S, simulated_dive

PING_FIELDS = ("hit_x", "hit_y", "thickness_mm", "column_mm", "quality", "quality_relative")
CELL_FIELDS = ("ix", "iy", "class", "thickness_mm", "v_crust_m_s")


def cached_dive(out: Path, scenario_name: str, seed: int, minutes: float) -> dict[str, dict[str, np.ndarray]]:
    """The pings (``PING_FIELDS``) and truth cells (``CELL_FIELDS``) of one simulated dive, read from ``out`` when
    a run with the same minutes kept them."""
    path = out / f"{scenario_name}-{seed}.npz"
    key = json.dumps({"minutes": minutes})
    if path.exists():
        kept = np.load(path)
        if str(kept["key"]) == key:
            return {"pings": {k: kept[f"ping_{k}"] for k in PING_FIELDS},
                    "cells": {k: kept[f"cell_{k}"] for k in CELL_FIELDS}}
    result, _, cells = simulated_dive(scenario_name, seed, minutes, out, {})
    dive = {"pings": {k: result[k].values for k in PING_FIELDS}, "cells": {k: np.asarray(cells[k]) for k in CELL_FIELDS}}
    np.savez(path, key=key, **{f"ping_{k}": v for k, v in dive["pings"].items()},
             **{f"cell_{k}": v for k, v in dive["cells"].items()})
    return dive


def fused_dive(dive: dict[str, dict[str, np.ndarray]], config) -> dict[str, np.ndarray]:
    """The dive's truth cells fused with its pings (whole dive): per crust cell with a fused thickness, the
    estimate, the true thickness, what the true travel time gives at V_res, its distance to the nearest
    measured cell (0: a pick of its own), and the variance of each part of the sigma map."""
    import xarray as xr
    from scipy.spatial import cKDTree

    from crustflow.fusion.maps import fuse_cells, thickness_error_parts, window_kernels

    c, p = dive["cells"], dive["pings"]
    cells = xr.Dataset({"ix": ("cell", c["ix"]), "iy": ("cell", c["iy"]), "class_code": ("cell", c["class"]),
                        "slope_deg": ("cell", np.zeros(len(c["ix"])))})
    pings = xr.Dataset({k: ("ping", v) for k, v in p.items()})
    grid, maps = fuse_cells(cells, pings, config)
    disc, cone = window_kernels(config.window_of_influence_m, config.cell_size_m)
    parts = thickness_error_parts(grid, maps["thickness_mm"], config, config.fusion_weights, disc, cone)
    at = c["ix"] - grid.i0, c["iy"] - grid.j0
    estimate = maps["thickness_mm"][at]
    ok = (c["class"] == 0) & np.isfinite(estimate) & np.isfinite(c["thickness_mm"])
    true = c["thickness_mm"][ok].astype(float)
    distance, _ = cKDTree(np.argwhere(np.isfinite(grid.measured_mm))).query(np.column_stack([at[0][ok], at[1][ok]]))
    return {"estimate_mm": estimate[ok], "true_mm": true,
            "nominal_mm": true * V_RES_M_S / c["v_crust_m_s"][ok], "distance_m": distance * config.cell_size_m,
            **{f"{name}_mm2": v[at][ok] for name, v in parts.items()}}


def coverage(error_mm: np.ndarray, sigma_mm: np.ndarray) -> dict[str, float]:
    """Cells, and the shares (%) of them whose error lies within 1 and 2 sigma (cells with a finite sigma)."""
    ok = np.isfinite(sigma_mm) & np.isfinite(error_mm)
    z = np.abs(error_mm[ok]) / np.maximum(sigma_mm[ok], 1e-12)
    return {"cells": int(ok.sum()), "within_1_pct": float(100 * np.mean(z <= 1)) if ok.any() else float("nan"),
            "within_2_pct": float(100 * np.mean(z <= 2)) if ok.any() else float("nan"),
            "sigma_median_mm": float(np.median(sigma_mm[ok])) if ok.any() else float("nan"),
            "mean_error_mm": float(np.mean(error_mm[ok])) if ok.any() else float("nan")}


def scores(fused: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Coverage at the truth's sound speed (picking + interpolation against the error at V_res), at the reference
    speed (the whole map against the true thickness), and of the picking part alone (s5's map), for the cells
    (``GROUPS``) with a pick of their own, those within 0.5 m of one, farther, and all."""
    pick, speed = fused["picking_mm2"], fused["sound_speed_mm2"]
    interp = fused["interpolation_mm2"] + fused.get("silent_mm2", 0.0)       # the cell-to-cell parts besides picking
    at_truth_speed = fused["estimate_mm"] - fused["nominal_mm"]
    at_reference = fused["estimate_mm"] - fused["true_mm"]
    out = {}
    d = fused["distance_m"]
    for group, mask in (("own", d == 0), ("near", (d > 0) & (d <= 0.5)), ("far", d > 0.5), ("all", np.isfinite(d))):
        out[group] = {"truth_speed": coverage(at_truth_speed[mask], np.sqrt(pick + interp)[mask]),
                      "reference": coverage(at_reference[mask], np.sqrt(pick + interp + speed)[mask]),
                      "picking_only": coverage(at_truth_speed[mask], np.sqrt(pick)[mask])}
    return out


GROUPS = ("own", "near", "far", "all")


def pooled_fused(fused: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([f[k] for f in fused]) for k in fused[0]}


def main(argv=None) -> dict:
    from crustflow.config import Config

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", nargs="+", default=["default", "hard"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[5, 6, 7])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--out", type=Path, default=Path("/tmp/eval_sigma_map"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON", help="a fusion Config constant")
    args = parser.parse_args(argv)
    config = Config().model_copy(update={k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)})
    args.out.mkdir(parents=True, exist_ok=True)
    result = {}
    print("| scenario, seed | cells: own pick / within 0.5 m / farther | sigma median, at the truth's speed / whole "
          "(mm) | within 1 / 2 sigma at the truth's speed: own; within 0.5 m; farther; all | mean error there (mm) | "
          "the whole map at the reference speed: all | s5's map (picking alone): own |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for s in args.scenario:
        fused = []
        for seed in args.seeds:
            fused.append(fused_dive(cached_dive(args.out, s, seed, args.minutes), config))
            result[s, seed] = scores(fused[-1])
            _row(f"{s} {seed}", fused[-1], result[s, seed])
        result[s, "pooled"] = scores(pooled_fused(fused))
        _row(f"{s}, seeds {' '.join(map(str, args.seeds))}", pooled_fused(fused), result[s, "pooled"])
    return result


def _row(name: str, fused: dict[str, np.ndarray], r: dict) -> None:
    def pct(c):
        return f"{c['within_1_pct']:.0f} / {c['within_2_pct']:.0f} %"

    truth_speed = [r[g]["truth_speed"] for g in GROUPS]
    cells = " / ".join(f"{c['cells']:,}" for c in truth_speed[:3])
    within = "; ".join(pct(c) for c in truth_speed)
    bias = "; ".join(f"{c['mean_error_mm']:+.1f}" for c in truth_speed)
    print(f"| {name} | {cells} | {r['all']['truth_speed']['sigma_median_mm']:.2f} / "
          f"{r['all']['reference']['sigma_median_mm']:.2f} | {within} | {bias} | {pct(r['all']['reference'])} | "
          f"{pct(r['own']['picking_only'])} |")


if __name__ == "__main__":
    main()
