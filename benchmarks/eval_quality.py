"""Fused thickness against the simulator's truth with and without weighting picks by quality (#14, #16).

    python -m benchmarks.eval_quality --store stores/demo/DEMO01.zarr --truth stores/demo/incoming/DEMO01-truth

Each dive's cells and pings are fused again (``fuse_cells`` over the whole
dive) with inverse-variance weights (the default), equal weights (the thesis)
and picks under 10 sigma dropped; the crust cells' fused thickness is compared
with their true thickness, and the sigma map with its error (as in
``benchmarks.eval_sigma_map``: all crust cells with a fused thickness).
"""
from __future__ import annotations

import argparse

import numpy as np

VARIANTS = {"inverse_variance": {}, "equal": {"fusion_quality_weights": "equal"}, "drop_under_10": {"fusion_min_quality": 10.0}}


def dive_errors(store, truth_dir, dive: str, config) -> dict[str, dict[str, float]]:
    import xarray as xr

    from crustflow.fusion.maps import CELL_VARS, PING_VARS, fuse_cells, thickness_error_parts, window_kernels

    from .eval_sigma_map import coverage
    from crustflow.simulate.truth import read_truth_table
    from crustflow.stages.acoustic import open_section_pings
    from crustflow.stages.visual import open_section_cells
    from crustflow.store import has_pings

    n = store.sections(dive).sizes["section"]
    cells = xr.concat([open_section_cells(store, dive, k)[list(CELL_VARS)].load() for k in range(n)], dim="cell")
    names = [v for v in PING_VARS if v not in ("hit_z", "footprint_class")]
    parts = [open_section_pings(store, dive, k) for k in range(n) if has_pings(store, dive, k)]
    # a store written before quality_relative (s5) has none: its picks take the plain table
    pings = xr.concat([p[[v for v in names if v in p]].load() for p in parts], dim="ping")
    t = read_truth_table(truth_dir, dive, "cells")
    keys = list(zip(cells.ix.values.tolist(), cells.iy.values.tolist()))
    table = dict(zip(zip(t["ix"].tolist(), t["iy"].tolist()), zip(t["thickness_mm"].tolist(), t["v_crust_m_s"].tolist())))
    true, speed = np.array([table.get(c, (np.nan, np.nan)) for c in keys]).T
    nominal = true * 2932.0 / speed          # what the travel time gives at V_res: the picking error alone
    out = {}
    for name, update in VARIANTS.items():
        variant = config.model_copy(update=update)
        grid, maps = fuse_cells(cells, pings, variant)
        at = cells.ix.values - grid.i0, cells.iy.values - grid.j0
        estimate = maps["thickness_mm"][at]
        ok = (cells.class_code.values == 0) & np.isfinite(estimate) & np.isfinite(true)
        error = estimate[ok] - true[ok]
        disc, cone = window_kernels(variant.window_of_influence_m, variant.cell_size_m)
        parts = {k: v[at][ok] for k, v in thickness_error_parts(grid, maps["thickness_mm"], variant,
                                                                variant.fusion_weights, disc, cone).items()}
        # the sigma map against the truth (benchmarks.eval_sigma_map): at the truth's sound speed without the map's
        # sound-speed part, at the reference speed with it
        varying = parts["picking"] + parts["interpolation"] + parts["silent"]      # all but the sound speed
        at_truth_speed = coverage(estimate[ok] - nominal[ok], np.sqrt(varying))
        whole = coverage(error, np.sqrt(varying + parts["sound_speed"]))
        out[name] = {"mae_mm": float(np.mean(np.abs(error))), "within_3mm_pct": float(100 * np.mean(np.abs(error) <= 3)),
                     "cells": int(ok.sum()), "sigma_mm_median": whole["sigma_median_mm"],
                     "within_1_sigma_pct": at_truth_speed["within_1_pct"],
                     "within_2_sigma_pct": at_truth_speed["within_2_pct"],
                     "within_1_sigma_reference_pct": whole["within_1_pct"],
                     "within_2_sigma_reference_pct": whole["within_2_pct"]}
    q, th = pings.quality.values, pings.thickness_mm.values
    out["picks"] = {"measured": int(np.isfinite(th).sum()), "under_10_sigma": int((np.isfinite(th) & (q < 10)).sum())}
    return out


def main(argv=None) -> dict:
    from crustflow.store import CruiseStore

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--store", required=True)
    parser.add_argument("--truth", required=True)
    args = parser.parse_args(argv)
    store = CruiseStore(args.store)
    result = {dive: dive_errors(store, args.truth, dive, store.config()) for dive in store.dives()}
    for dive, r in result.items():
        print(f"{dive}: {r['picks']['measured']} picks, {r['picks']['under_10_sigma']} under 10 sigma; " + "; ".join(
            f"{name} MAE {v['mae_mm']:.2f} mm, {v['within_3mm_pct']:.1f} % within 3 mm, within 1 / 2 sigma "
            f"{v['within_1_sigma_pct']:.0f} / {v['within_2_sigma_pct']:.0f} % at the truth's sound speed, "
            f"{v['within_1_sigma_reference_pct']:.0f} / {v['within_2_sigma_reference_pct']:.0f} % at the reference"
            for name, v in r.items() if name != "picks"))
    return result


if __name__ == "__main__":
    main()
