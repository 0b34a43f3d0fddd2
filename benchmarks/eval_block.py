"""The block estimate against the simulator's truth, over several seeds (issue #19; a benchmark, not a test).

    python -m benchmarks.eval_block --seeds 10 [--transects 5 --spacing 25 --minutes 25 --realisations 200]

For each seed: a scene, a block of parallel transects (``crustflow.simulate.block``), the true 0.5 m maps along
the transects' swaths as the survey's maps (a perfect survey: this measures the geostatistics, not the visual
and acoustic stages), the block estimate, and the block's true tonnes and true 5 m cell means. Prints:
leave-one-transect-out cross-validation errors, the kriged map's errors against the true cell means (per
confidence class, beside the error of the plain data mean), and how often the true tonnes fall inside
P10-P90 (about 80 % if the simulations' spread is right), with the nugget in the simulated cells or not.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

WORK = Path(__file__).with_name("work") / "block"


def true_cell_means(truth: dict, grid) -> np.ndarray:
    """The true mean mass per unit area of each block cell's part inside the polygon (NaN outside)."""
    x, y = np.meshgrid(truth["x"], truth["y"], indexing="ij")
    weight = truth["cells"].ravel()
    i, j = grid.index(x.ravel(), y.ravel())
    ok = (weight > 0) & (i >= 0) & (j >= 0) & (i < grid.shape[0]) & (j < grid.shape[1])
    flat = i[ok] * grid.shape[1] + j[ok]
    total = np.bincount(flat, weights=(truth["mass_kg_m2"].ravel() * weight)[ok], minlength=grid.fraction.size)
    count = np.bincount(flat, weights=weight[ok], minlength=grid.fraction.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan).reshape(grid.shape)


def one_seed(seed: int, args) -> dict:
    from crustflow.block.confidence import CLASS_NAMES
    from crustflow.block.estimate import block_estimate
    from crustflow.config import Config
    from crustflow.simulate import Scene
    from crustflow.simulate.block import BlockPlan, block_track, block_truth, swath_truth_maps, transect_length_m

    scene = Scene(seed=seed)
    plan = BlockPlan(transects=args.transects, spacing_m=args.spacing, angle_deg=args.angle)
    maps = {f"S{seed}-D{d + 1:02d}": swath_truth_maps(scene, block_track(scene, plan, d, args.minutes, 0.0,
                                                                         np.random.default_rng([seed, d])))
            for d in range(plan.transects)}
    rings = plan.polygon(scene, transect_length_m(args.minutes))
    truth_maps, truth = block_truth(scene, rings)
    out = {"seed": seed, "true_t": truth["total_t"], "area_m2": truth["area_m2"]}
    for nugget in (True, False):
        config = Config(block_nugget_in_cells=nugget, block_cell_m=args.cell)
        est = block_estimate(maps, rings, config, realisations=args.realisations, seed=seed)
        sim = est.summary["simulation"]
        key = "nugget_in_cells" if nugget else "smooth_only"
        out[key] = {k: sim[k] for k in ("p10_t", "p50_t", "p90_t", "mean_t", "sd_t")}
        out[key]["inside_p10_p90"] = bool(sim["p10_t"] <= truth["total_t"] <= sim["p90_t"])
        if nugget:
            out["kriged_t"] = est.summary["kriged_total_t"]
            out["cv"] = {k: v["cv_leave_one_transect_out"] for k, v in est.summary["variables"].items()}
            out["cv_drift"] = {k: v["cv_leave_one_transect_out_linear_drift"] for k, v in est.summary["variables"].items()}
            out["models"] = {k: v["model"] for k, v in est.summary["variables"].items()}
            cell_truth = true_cell_means(truth_maps, est.grid)
            kriged = est.variables["mass_kg_m2"].estimate
            data_mean = float(np.mean(est.data.values["mass_kg_m2"]))
            ok = np.isfinite(cell_truth) & np.isfinite(kriged)
            out["map_rmse"] = {"all": float(np.sqrt(np.mean((kriged[ok] - cell_truth[ok]) ** 2))),
                               "data_mean_all": float(np.sqrt(np.mean((data_mean - cell_truth[ok]) ** 2)))}
            for code, name in enumerate(CLASS_NAMES):
                here = ok & (est.classes == code)
                out["map_rmse"][name] = float(np.sqrt(np.mean((kriged[here] - cell_truth[here]) ** 2))) \
                    if here.any() else None
                out["map_rmse"][f"{name}_cells"] = int(here.sum())
            if seed == args.figures_seed:
                figures(est, rings, truth["total_t"])
    return out


def figures(est, rings, true_t: float) -> None:
    from crustflow.block import figures as F

    WORK.mkdir(parents=True, exist_ok=True)
    F.variogram_figure(est, WORK / "block_variograms.png")
    F.maps_figure(est, WORK / "block_maps.png", rings)
    F.tonnage_figure(est, WORK / "block_tonnage.png", true_t=true_t)


def report(rows: list[dict]) -> list[str]:
    n = len(rows)
    lines = [f"{n} seeds; block {rows[0]['area_m2']:,.0f} m²"]
    for key in ("nugget_in_cells", "smooth_only"):
        inside = sum(r[key]["inside_p10_p90"] for r in rows)
        z = np.array([(r["true_t"] - r[key]["mean_t"]) / r[key]["sd_t"] for r in rows])
        lines.append(f"- {key}: true tonnes inside P10-P90 in {inside} of {n} seeds ({100 * inside / n:.0f} %); "
                     f"(true - mean) / sd: mean {z.mean():+.2f}, rms {np.sqrt(np.mean(z ** 2)):.2f}")
    rel = np.array([(r["kriged_t"] - r["true_t"]) / r["true_t"] * 100 for r in rows])
    lines.append(f"- kriged total against truth: mean error {rel.mean():+.1f} %, mean |error| {np.abs(rel).mean():.1f} %")
    for var in ("mass_kg_m2", "cover_pct", "thickness_mm"):
        rmse = np.mean([r["cv"][var]["rmse"] for r in rows])
        me = np.mean([r["cv"][var]["me"] for r in rows])
        msse = np.mean([r["cv"][var]["msse"] for r in rows])
        lines.append(f"- leave-one-transect-out CV, {var}: RMSE {rmse:.2f}, mean error {me:+.2f}, "
                     f"mean squared standardised error {msse:.2f} (mean over seeds)")
        if all("cv_drift" in r for r in rows):
            d_rmse = np.mean([r["cv_drift"][var]["rmse"] for r in rows])
            better = sum(r["cv_drift"][var]["rmse"] < r["cv"][var]["rmse"] for r in rows)
            lines.append(f"  with a linear drift (the depth plane): RMSE {d_rmse:.2f}, lower than ordinary kriging "
                         f"in {better} of {len(rows)} seeds")
    m = {k: [r["map_rmse"][k] for r in rows if r["map_rmse"][k] is not None]
         for k in ("all", "data_mean_all", "measured", "indicated", "inferred")}
    cells = {k: sum(r["map_rmse"][f"{k}_cells"] for r in rows) for k in ("measured", "indicated", "inferred")}
    lines.append(f"- kriged 5 m cells against the true cell means, mass per unit area RMSE (kg/m²): all "
                 f"{np.mean(m['all']):.1f} (the data mean everywhere: {np.mean(m['data_mean_all']):.1f}); " +
                 "; ".join(f"{k} {np.mean(m[k]):.1f} ({cells[k]:,} cells)" for k in ("measured", "indicated", "inferred")
                           if m[k]))
    return lines


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--transects", type=int, default=5)
    parser.add_argument("--spacing", type=float, default=25.0)
    parser.add_argument("--minutes", type=float, default=25.0)
    parser.add_argument("--cell", type=float, default=5.0)
    parser.add_argument("--angle", type=float, default=150.0, help="transect direction, degrees east of north "
                                                                    "(150: across the crust ridge; 60: along it)")
    parser.add_argument("--realisations", type=int, default=200)
    parser.add_argument("--figures-seed", type=int, default=1)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        rows.append(one_seed(seed, args))
        r = rows[-1]
        print(f"seed {seed}: true {r['true_t']:.1f} t, kriged {r['kriged_t']:.1f} t, P10-P90 "
              f"{r['nugget_in_cells']['p10_t']:.1f}-{r['nugget_in_cells']['p90_t']:.1f} t "
              f"(smooth only {r['smooth_only']['p10_t']:.1f}-{r['smooth_only']['p90_t']:.1f})", flush=True)
    lines = report(rows)
    lines.append(f"- {time.perf_counter() - started:.0f} s for {args.seeds} seeds")
    print("\n".join(lines))
    WORK.mkdir(parents=True, exist_ok=True)
    (WORK / "eval_block.json").write_text(json.dumps({"args": vars(args), "seeds": rows, "lines": lines}, indent=1))
    return {"rows": rows, "lines": lines}


if __name__ == "__main__":
    main()
