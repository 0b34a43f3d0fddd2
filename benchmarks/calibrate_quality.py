"""Calibration of the stacked picker's ``quality`` on the simulator's truth (issue 14): the mean absolute picking
error per quality band, fitted on some seeds and checked on others.

    python -m benchmarks.calibrate_quality --fit-seeds 11 12 13 --check-seeds 5 6 7 --minutes 10 --out /tmp/calib-quality

For each scenario (default, hard) and seed, one dive of ``--minutes`` is simulated (points decimated 32x, as in
``eval_acoustic``), ingested and run through the acoustic stage with the stacked picker, the footprint classes
from the truth cells. Each measured crust ping's picking error is its thickness against the true travel time
read at V_res (2932 m/s): the error the picker makes, without the crust's sound-speed spread, which
``crustflow.fusion.thickness_error`` adds on its own. The picks of the fit seeds of both scenarios together
give the mean absolute error per band (``Config.quality_band_edges``), the calibration printed for
``Config.quality_band_mae_mm``; the check seeds say per scenario how the table in the config (``--set`` to try
another) predicts their measured error. Per dive the picks are kept in ``--out`` (``SCENARIO-SEED.npz``), so a
second run with other bands or seeds only reads them.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import xarray as xr

V_RES_M_S = 2932.0
FIELDS = ("quality", "quality_relative", "stack_length_m", "error_mm", "thickness_mm", "along_m")


def simulated_dive(scenario_name: str, seed: int, minutes: float, work: Path, config_update: dict
                   ) -> tuple["xr.Dataset", dict[str, np.ndarray], dict[str, np.ndarray]]:
    """One simulated dive of ``minutes`` (``benchmarks.eval_acoustic.simulated_dive``: points decimated 32x) run
    through the acoustic stage with the stacked picker and the footprint classes from the truth cells: its
    pings, the truth per ping and the truth per cell (the store is removed)."""
    from crustflow.simulate.truth import read_truth_table
    from crustflow.stages.acoustic import dive_acoustic

    from .eval_acoustic import simulated_dive as simulate

    folder = Path(tempfile.mkdtemp(prefix=f"calib-{scenario_name}-{seed}-", dir=work))
    try:
        store, classify, truth = simulate(folder, scenario=scenario_name, seed=seed, minutes=minutes)
        cells = read_truth_table(folder / "sim" / "EA-truth", "EA-D01", "cells")
        config = store.config().model_copy(update=config_update)
        result = dive_acoustic(store, "EA-D01", classify, picker="stacked", config=config)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return result, truth, cells


def dive_picks(scenario_name: str, seed: int, minutes: float, work: Path, config_update: dict) -> dict[str, np.ndarray]:
    """The measured crust pings of one simulated dive (:func:`simulated_dive`): quality (and relative to its
    frame's median), stack length, picking error at V_res (mm), true thickness (mm) and distance along the
    footprints' trace (m)."""
    result, truth, _ = simulated_dive(scenario_name, seed, minutes, work, config_update)
    measured = (truth["class"] == 0) & np.isfinite(result.thickness_mm.values)
    hit = np.column_stack([result.hit_x.values, result.hit_y.values])
    step = np.where(np.isfinite(hit[1:, 0]) & np.isfinite(hit[:-1, 0]), np.linalg.norm(np.diff(hit, axis=0), axis=1), 0.0)
    nominal = truth["thickness_mm"] * V_RES_M_S / truth["v_crust_m_s"]
    return {"quality": result.quality.values[measured], "quality_relative": result.quality_relative.values[measured],
            "stack_length_m": result.stack_length_m.values[measured],
            "error_mm": (result.thickness_mm.values - nominal)[measured], "thickness_mm": truth["thickness_mm"][measured],
            "along_m": np.r_[0.0, np.cumsum(step)][measured]}


def cached_picks(out: Path, scenario_name: str, seed: int, minutes: float, config_update: dict) -> dict[str, np.ndarray]:
    """:func:`dive_picks`, read from ``out`` when a run with the same minutes and config has kept them."""
    path = out / f"{scenario_name}-{seed}.npz"
    key = json.dumps({"minutes": minutes, "config": config_update}, sort_keys=True)
    if path.exists():
        kept = np.load(path)
        if str(kept["key"]) == key and all(k in kept for k in FIELDS):
            return {k: kept[k] for k in FIELDS}
    picks = dive_picks(scenario_name, seed, minutes, out, config_update)
    np.savez(path, key=key, **picks)
    return picks


def band_of(quality: np.ndarray, edges) -> np.ndarray:
    """Index of each quality's band (``edges``: lower edges; under the first, or NaN: the first band, as
    ``crustflow.fusion.quality.picking_sigma_mm`` takes it)."""
    band = np.searchsorted(np.asarray(edges), np.nan_to_num(quality, nan=-np.inf), side="right") - 1
    return np.clip(band, 0, None)


def band_table(picks: dict[str, np.ndarray], edges, weak: bool | None = None, relative_min: float = 0.5) -> list[dict]:
    """Per band: pings, mean absolute picking error (mm), its standard error, share within 3 mm, the 90th
    percentile of the absolute error and the rms error (mm); with ``weak``, only the picks under (True) or at
    least (False) ``relative_min`` of their frame's median quality (``quality_relative``)."""
    band = band_of(picks["quality"], edges)
    if weak is not None:
        low = np.nan_to_num(picks["quality_relative"], nan=np.inf) < relative_min
        band = np.where(low == weak, band, -1)
    rows = []
    for k in range(len(edges)):
        e = np.abs(picks["error_mm"][band == k])
        rows.append({"band": k, "pings": int(len(e)),
                     "mae_mm": float(e.mean()) if len(e) else float("nan"),
                     "mae_se_mm": float(e.std(ddof=1) / np.sqrt(len(e))) if len(e) > 1 else float("nan"),
                     "within_3mm": float(np.mean(e <= 3.0)) if len(e) else float("nan"),
                     "p90_mm": float(np.percentile(e, 90)) if len(e) else float("nan"),
                     "rms_mm": float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")})
    return rows


LAGS_M = (0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0)


def error_correlation(dives: list[dict[str, np.ndarray]], mae_mm, edges, lags_m=LAGS_M, *, weak_mae_mm=None,
                      relative_min: float = 0.5) -> list[float]:
    """Correlation of the picking errors of two measured pings ``lag`` apart along the footprints' trace (the
    next ping at least that far on), each error in units of its band's MAE and clipped at 4 (the low bands'
    tails would rule it otherwise), pooled over the dives."""
    pairs = {lag: ([], []) for lag in lags_m}
    for d in dives:
        band = band_of(d["quality"], edges)
        scale = np.asarray(mae_mm)[band]
        if weak_mae_mm is not None:
            low = np.nan_to_num(d["quality_relative"], nan=np.inf) < relative_min
            scale = np.where(low, np.asarray(weak_mae_mm)[band], scale)
        z = np.clip(d["error_mm"] / scale, -4.0, 4.0)
        for lag in lags_m:
            j = np.searchsorted(d["along_m"], d["along_m"] + lag)
            ok = j < len(z)
            pairs[lag][0].append(z[ok])
            pairs[lag][1].append(z[j[ok]])
    out = []
    for lag in lags_m:
        a, b = np.concatenate(pairs[lag][0]), np.concatenate(pairs[lag][1])
        out.append(float(np.corrcoef(a, b)[0, 1]) if len(a) > 2 else float("nan"))
    return out


def fit_correlation(correlation, lags_m=LAGS_M) -> tuple[float, float]:
    """(shared, length_m) of ``shared x exp(-lag / length_m)`` fitted to the correlations by least squares (a grid
    over the length, the share in closed form)."""
    lag, rho = np.asarray(lags_m), np.asarray(correlation)
    best = (np.inf, 0.0, 1.0)
    for length in np.geomspace(0.05, 5.0, 200):
        shape = np.exp(-lag / length)
        shared = float(np.clip(shape @ rho / (shape @ shape), 0.0, 1.0))
        best = min(best, (float(np.sum((rho - shared * shape) ** 2)), shared, float(length)))
    return best[1], best[2]


def seed_range(dives: list[dict[str, np.ndarray]], edges, weak: bool, relative_min: float = 0.5,
               min_picks: int = 10) -> list[tuple[float, float, int]]:
    """Per band: the lowest and highest mean absolute error of one dive (dives with at least ``min_picks`` picks
    in the band), and how many dives had that many."""
    per_dive = [band_table(d, edges, weak, relative_min) for d in dives]
    out = []
    for k in range(len(edges)):
        maes = [rows[k]["mae_mm"] for rows in per_dive if rows[k]["pings"] >= min_picks]
        out.append((min(maes), max(maes), len(maes)) if maes else (float("nan"), float("nan"), 0))
    return out


RELATIVE_BINS = (0.0, 0.3, 0.4, 0.5)


def relative_table(picks: dict[str, np.ndarray], bins=RELATIVE_BINS) -> list[dict]:
    """The weak picks' mean absolute error by their quality relative to the frame's median (``bins``: lower
    edges; the last bin ends at the last edge): pings, MAE, its standard error."""
    r = np.nan_to_num(picks["quality_relative"], nan=np.inf)
    e = np.abs(picks["error_mm"])
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        x = e[(r >= lo) & (r < hi)]
        rows.append({"from": lo, "to": hi, "pings": int(len(x)), "mae_mm": float(x.mean()) if len(x) else float("nan"),
                     "mae_se_mm": float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")})
    return rows


def pooled(dives: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([d[k] for d in dives]) for k in FIELDS}


def band_names(edges) -> list[str]:
    bounds = [*edges, np.inf]
    return [f"{lo:g}-{hi:g}" if np.isfinite(hi) else f">= {lo:g}" for lo, hi in zip(bounds[:-1], bounds[1:])]


def main(argv=None) -> dict:
    from crustflow.config import Config

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", nargs="+", default=["default", "hard"])
    parser.add_argument("--fit-seeds", type=int, nargs="+", default=[11, 12, 13])
    parser.add_argument("--check-seeds", type=int, nargs="+", default=[5, 6, 7])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--out", type=Path, default=Path("/tmp/calibrate_quality"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON",
                        help="a Config constant (the picker's: its picks change; quality_band_*: the table checked)")
    args = parser.parse_args(argv)
    if set(args.fit_seeds) & set(args.check_seeds):
        parser.error("the check seeds must not be fit seeds")
    update = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    config = Config().model_copy(update=update)
    picker_update = {k: v for k, v in update.items() if not k.startswith("quality_band")}
    edges, names = config.quality_band_edges, band_names(config.quality_band_edges)
    args.out.mkdir(parents=True, exist_ok=True)
    picks = {(s, seed): cached_picks(args.out, s, seed, args.minutes, picker_update)
             for s in args.scenario for seed in [*args.fit_seeds, *args.check_seeds]}
    rmin = config.quality_relative_min
    fit_dives = [picks[s, seed] for s in args.scenario for seed in args.fit_seeds]
    tables = {}
    for weak in (False, True):
        rows = band_table(pooled(fit_dives), edges, weak, rmin)
        for s in args.scenario:
            print(f"fit {s}, {'weak' if weak else 'plain'} picks: " + "; ".join(
                f"{n}: {r['pings']}, {r['mae_mm']:.2f}" for n, r in
                zip(names, band_table(pooled([picks[s, seed] for seed in args.fit_seeds]), edges, weak, rmin))))
        maes = [r["mae_mm"] for r in rows]
        for k in range(len(maes)):        # a band without picks takes the band below it (the first: the plain one)
            if not np.isfinite(maes[k]):
                maes[k] = maes[k - 1] if k else tables[False][0]
        tables[weak] = tuple(round(m, 1) for m in maes)
    print(f"fit on seeds {args.fit_seeds} ({args.minutes:g}-minute dives, both scenarios pooled): "
          f"quality_band_mae_mm = {tables[False]}, quality_band_mae_weak_mm = {tables[True]} "
          f"(under {rmin:g} of the frame's median quality)")
    correlation = error_correlation(fit_dives, tables[False], edges, weak_mae_mm=tables[True], relative_min=rmin)
    shared, length_m = fit_correlation(correlation)
    print("picking errors' correlation along the trace: " + ", ".join(
        f"{lag:g} m {rho:.2f}" for lag, rho in zip(LAGS_M, correlation)) +
        f"; fit: picking_error_shared = {shared:.2f}, picking_error_correlation_m = {length_m:.2f}")
    print(f"check on seeds {args.check_seeds}: predicted by the config's tables against measured")
    print("| scenario | quality (σ) | picks | predicted MAE | measured MAE ± se | within ±3 mm | 90 % of |error| under | rms |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    check = {}
    for s in args.scenario:
        for weak, predicted in ((False, config.quality_band_mae_mm), (True, config.quality_band_mae_weak_mm)):
            rows = check[s, weak] = band_table(pooled([picks[s, seed] for seed in args.check_seeds]), edges, weak, rmin)
            for n, r, p in zip(names, rows, predicted):
                if r["pings"]:
                    print(f"| {s} | {n}{', weak' if weak else ''} | {r['pings']:,} | {p:.1f} mm | {r['mae_mm']:.2f} ± "
                          f"{r['mae_se_mm']:.2f} mm | {100 * r['within_3mm']:.1f} % | {r['p90_mm']:.1f} mm | {r['rms_mm']:.2f} mm |")
    print("weak picks, per dive (range of one dive's MAE over the dives with >= 10 such picks in the band):")
    for s in args.scenario:
        for label, seeds in (("fit", args.fit_seeds), ("check", args.check_seeds)):
            ranges = seed_range([picks[s, seed] for seed in seeds], edges, True, rmin)
            print(f"  {s}, {label} seeds: " + "; ".join(f"{n}: {lo:.1f}-{hi:.1f} mm ({k} dives)" for n, (lo, hi, k)
                                                       in zip(names, ranges) if k))
            rows = relative_table(pooled([picks[s, seed] for seed in seeds]))
            print(f"  {s}, {label} seeds, by quality_relative: " + "; ".join(
                f"{r['from']:g}-{r['to']:g}: {r['pings']}, {r['mae_mm']:.2f} ± {r['mae_se_mm']:.2f} mm" for r in rows))
    fit, table = tables, tables[False]
    return {"fit": fit, "check": check, "table": table, "picks": picks, "correlation": correlation,
            "shared": shared, "correlation_m": length_m}


if __name__ == "__main__":
    main()
