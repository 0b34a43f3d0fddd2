"""Uncertainty from the data against the simulator's truth, over many small simulated cruises (issue #16).

    python -m benchmarks.eval_uncertainty --seeds 20 --minutes 3 --out /tmp/eval_uncertainty
    python -m benchmarks.eval_uncertainty --scenario hard --seeds 3 --minutes 3 --out /tmp/eval_uncertainty_hard

``--scenario hard`` simulates the surveyed cruises on the hard ground of issue #14 (the classifier's
cruise stays a default one, as a model trained elsewhere is used on new ground); each seed's line says
whether the true tonnes lie inside the stated intervals and how far the cover is from the truth.

Every cruise makes the systematic errors the method assumes (``--systematic``, the default; since
s3): its true mean crust sound speed ~ N(2932, 179) m/s and its true density ~ N(1920, 36) kg/m³,
drawn per seed (``crustflow.simulate.systematic``); crustflow still assumes 2932 m/s and 1920
kg/m³. ``--no-systematic`` simulates cruises at exactly the assumed values (before s3).

One classifier (ζ9, poly-2, trained on the labels of dive D02 of a cruise of
its own seed, 4, 4-minute dives; its held-out confusion matrix from that cruise's D01) is
used on every cruise, as a model trained on one cruise is used on the next.
Each seed is a cruise of two crossing dives of ``--minutes`` minutes, points
decimated 8x; it is simulated, ingested, processed and summarised, and
compared with the truth of its surveyed cells:

* bootstrap coverage: how often the true tonnes lie inside the 90 % interval
  (raw total, and the cover-corrected total with its own interval);
* the cover correction: bias of the cover and the total against truth, before
  and after;
* sample validation: each verdict against whether the estimate near the sample
  is really within 10 mm of the sample's true thickness, at the default 1 m radius
  and at the thesis's 10 m (with the thesis's range check beside it).
"""
from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np

MODEL_SEED = 4             # its two 4-minute dives hold labels of all three classes


def train_model(root: Path) -> Path:
    """A ζ9 poly-2 SVM on D02's labels, with the scores of D01's labelled cells as its CV (the held-out
    confusion matrix); saved outside any store."""
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore
    from crustflow.simulate import simulate_cruise
    from crustflow.visual.classifier import fit_svm, scores
    from crustflow.visual.features import ZETA9, feature_matrix
    from crustflow.stages.visual import labelled_cells

    cruise = simulate_cruise(root / "model-in", "BM", dives=2, minutes=4, seed=MODEL_SEED, decimate=8, labels=True)
    ingest(cruise, root / "BM.zarr")
    store = CruiseStore(root / "BM.zarr")

    def labelled(dive):
        cells, labels = labelled_cells(store, dive)
        x = feature_matrix(cells, ZETA9)
        ok = cells.valid.values & (labels >= 0) & np.isfinite(x).all(1)
        return x[ok], labels[ok]

    x, y = labelled("BM-D02")
    pick = np.random.default_rng(0).choice(len(y), min(3000, len(y)), replace=False)
    model = fit_svm(x[pick], y[pick], ZETA9, kernel="poly", C=2.0, metadata={"name": "bench"})
    x_cv, y_cv = labelled("BM-D01")
    model.metadata.update({"training_dive": "BM-D02", "cv_dive": "BM-D01", "cv_is_test_split": False,
                           "scores": {"cv": scores(y_cv, model.predict(x_cv))}})
    return model.save(root / "bench-model")


def truth_of(store, truth_dir: Path, config) -> dict:
    """True cover and tonnes of the surveyed (valid) cells, and the samples' true thicknesses."""
    from .truth import samples_truth, surveyed_truth

    return {**surveyed_truth(store, truth_dir, config), "samples": samples_truth(truth_dir)}


def thesis_radius_rows(store) -> list[dict]:
    """The same validation with the thesis's 10 m radius, for comparison."""
    from crustflow.fusion.defensible import validation_rows
    from crustflow.fusion.estimates import transect_estimate
    from crustflow.fusion.intervals import Transect
    from crustflow.stages.fusion import dive_results

    config = store.config().model_copy(update={"sample_radius_m": 10.0})
    samples = store.samples().load()
    arrays = {"sample_id": [str(v) for v in samples.sample_id.values], "x": samples.x.values, "y": samples.y.values,
              "thickness_mm": samples.thickness_mm.values}
    per_dive = [transect_estimate(d, *dive_results(store, d), store.track_length_m(d), config) for d in store.dives()]
    transects = [Transect(e["ping_x"], e["ping_y"], e["mass_series"], e["ping_thickness"], e["ping_sigma"])
                 for e in per_dive]
    return validation_rows(arrays, transects, config)[0]


def run_seed(seed: int, root: Path, model: Path, minutes: float, constants: dict | None = None, *,
             systematic: bool = True, scenario: str = "default") -> dict:
    from crustflow.products.summary import cruise_summary, process_cruise
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore
    from crustflow.simulate import simulate_cruise

    name = f"U{seed:02d}"
    cruise = simulate_cruise(root / name, name, dives=2, minutes=minutes, seed=seed, decimate=8,
                             systematic_errors=systematic, scenario=scenario)
    if constants:                                    # a variant of the method: the cruise's [constants]
        with open(cruise / "cruise.toml", "a") as toml:
            toml.write("\n[constants]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in constants.items()))
    ingest(cruise, root / f"{name}.zarr")
    store = CruiseStore(root / f"{name}.zarr")
    shutil.copytree(model, store.model_path("bench"))
    process_cruise(store, model="bench")
    facts = cruise_summary(store)
    truth = truth_of(store, root / name / f"{name}-truth", store.config())
    facts["samples_thesis_radius"] = thesis_radius_rows(store)
    shutil.rmtree(root / name)
    shutil.rmtree(store.path)
    return {"seed": seed, "facts": facts, "truth": truth}


def score(runs: list[dict]) -> dict:
    """Coverage, bias before/after and the sample verdicts against truth over the runs."""
    inside, inside_sampling, inside_corr, inside_lin, inside_rss = [], [], [], [], []
    inside_regional, inside_regional_sampling = [], []
    width = {"expansion": [], "resampled_sd_pct": [], "sd_pct": [], "error_pct": [], "error_normal_pct": []}
    z = {"z": [], "z_sampling": [], "error_over_half_width": [], "error_over_half_width_sampling": []}
    bias = {"cover_raw": [], "cover_corrected": [], "total_raw": [], "total_corrected": []}
    verdicts = {"agrees": [0, 0], "disagrees": [0, 0], "too few pings": 0, "too far": 0}
    thesis = {"agrees": [0, 0], "disagrees": [0, 0], "too few pings": 0, "too far": 0, "inside_range": [0, 0]}
    for r in runs:
        f, t = r["facts"], r["truth"]
        lo, hi = f["bootstrap"]["interval_t"]
        inside.append(lo <= t["mass_t"] <= hi)
        m = f["mass_t"]
        boot = f["bootstrap"]
        if "mass_t_regional" in t:                 # the ground the transects sample (see benchmarks/truth.py)
            inside_regional.append(lo <= t["mass_t_regional"] <= hi)
        if "interval_sampling_t" in boot:          # the blocks alone, without the systematic draws
            s_lo, s_hi = boot["interval_sampling_t"]
            inside_sampling.append(s_lo <= t["mass_t"] <= s_hi)
            if "mass_t_regional" in t:
                inside_regional_sampling.append(s_lo <= t["mass_t_regional"] <= s_hi)
            width["expansion"].append(boot["expansion"])
            width["resampled_sd_pct"].append(100 * boot["resampled_sd_t"] / m["value"])
            width["sd_pct"].append(100 * boot["sd_t"] / m["value"])
            _z_of(z, t["mass_t"], boot)
        width["error_pct"].append(100 * (m["value"] / t["mass_t"] - 1))
        if "mass_t_regional" in t:
            width.setdefault("error_regional_pct", []).append(100 * (m["value"] / t["mass_t_regional"] - 1))
        if "mass_t_normal_thickness" in t:
            width["error_normal_pct"].append(100 * (m["value"] / t["mass_t_normal_thickness"] - 1))
        inside_lin.append(abs(m["value"] - t["mass_t"]) <= m["uncertainty"])
        inside_rss.append(abs(m["value"] - t["mass_t"]) <= m["uncertainty_rss"])
        bias["cover_raw"].append(f["cover_pct"]["mean"] - t["cover_pct"])
        bias["total_raw"].append(100 * (m["value"] / t["mass_t"] - 1))
        if "total_corrected" in f:
            c = f["total_corrected"]
            inside_corr.append(c["interval_t"][0] <= t["mass_t"] <= c["interval_t"][1])
            bias["cover_corrected"].append(f["cover_corrected"]["corrected_pct"] - t["cover_pct"])
            bias["total_corrected"].append(100 * (c["total_t"] / t["mass_t"] - 1))
        for rows, counts in ((f.get("samples", []), verdicts), (f.get("samples_thesis_radius", []), thesis)):
            for v in rows:
                if v["verdict"] in ("agrees", "disagrees"):
                    right = abs(v["estimate_mm"] - t["samples"][v["sample_id"]]) <= 10.0
                    counts[v["verdict"]][0 if right else 1] += 1
                    if "inside_range" in counts:
                        counts["inside_range"][0 if v["inside_range"] else 1] += 1
                else:
                    counts[v["verdict"]] += 1
    mean = lambda v: float(np.mean(v)) if v else float("nan")  # noqa: E731
    median = lambda v: float(np.median(v)) if v else float("nan")  # noqa: E731
    return {"runs": len(runs), "coverage_bootstrap": mean(inside), "coverage_bootstrap_sampling": mean(inside_sampling),
            "coverage_corrected": mean(inside_corr), "coverage_bootstrap_regional": mean(inside_regional),
            "coverage_bootstrap_sampling_regional": mean(inside_regional_sampling),
            "median": {k: median(v) for k, v in width.items()},
            "z": {k: {"mean": mean(v), "mean_abs": mean(np.abs(v).tolist()), "median_abs": median(np.abs(v).tolist()),
                      "rms": float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")} for k, v in z.items()},
            "error_pct_abs_90": float(np.percentile(np.abs(width["error_pct"]), 90)) if width["error_pct"] else None,
            "coverage_linear_1sigma": mean(inside_lin), "coverage_rss_1sigma": mean(inside_rss),
            "bias": {k: {"mean": mean(v), "sd": float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")}
                     for k, v in bias.items()},
            "verdicts": verdicts, "verdicts_10m": thesis}


def _z_of(z: dict, truth_t: float, boot: dict) -> None:
    """Append the bootstrap total's error over each interval's σ (z) and over the interval's half width
    on the truth's side (|value| <= 1: the truth is inside), for the whole interval and the blocks' alone."""
    error = boot["total_t"] - truth_t
    for key, (lo, hi) in (("error_over_half_width", boot["interval_t"]),
                          ("error_over_half_width_sampling", boot["interval_sampling_t"])):
        half = hi - boot["total_t"] if error < 0 else boot["total_t"] - lo
        z[key].append(error / half if half > 0 else float("nan"))
    z["z"].append(error / boot["sd_t"])
    z["z_sampling"].append(error / (boot["expansion"] * boot["resampled_sd_t"]))


def seed_line(run: dict) -> str:
    """One cruise against its truth: the total and whether the truth lies inside each stated interval, the
    cover (raw and corrected) against the true cover in percentage points."""
    f, t = run["facts"], run["truth"]
    m, boot, truth_t = f["mass_t"], f["bootstrap"], t["mass_t"]
    lo, hi = boot["interval_t"]
    said = lambda ok: "inside" if ok else "OUTSIDE"  # noqa: E731
    line = (f"total {m['value']:.2f} t, true {truth_t:.2f} t ({100 * (m['value'] / truth_t - 1):+.1f} %): "
            f"90 % bootstrap {lo:.2f}-{hi:.2f} t {said(lo <= truth_t <= hi)}, "
            f"linear ±{m['uncertainty']:.2f} {said(abs(m['value'] - truth_t) <= m['uncertainty'])}, "
            f"rss ±{m['uncertainty_rss']:.2f} {said(abs(m['value'] - truth_t) <= m['uncertainty_rss'])}; "
            f"cover {f['cover_pct']['mean']:.1f} % vs true {t['cover_pct']:.1f} % "
            f"({f['cover_pct']['mean'] - t['cover_pct']:+.1f} points)")
    if f.get("cover_corrected", {}).get("correctable"):
        line += f", corrected {f['cover_corrected']['corrected_pct']:.1f} % " \
                f"({f['cover_corrected']['corrected_pct'] - t['cover_pct']:+.1f})"
    return line


def write_result(runs: list[dict], out: Path, seconds: float, systematic: bool = True) -> dict:
    """Score the runs so far and write ``out/result.json`` (after every seed: an interrupted run keeps them)."""
    result = {**score(runs), "seconds": seconds, "systematic": systematic}
    (out / "result.json").write_text(json.dumps({"score": result, "runs": [
        {"seed": r["seed"], "truth": {k: v for k, v in r["truth"].items() if k != "samples"},
         "total_t": r["facts"]["mass_t"], "bootstrap": r["facts"]["bootstrap"],
         "cover": r["facts"]["cover_corrected"], "total_corrected": r["facts"].get("total_corrected"),
         "samples": r["facts"].get("samples"), "samples_10m": r["facts"].get("samples_thesis_radius"),
         "samples_truth": r["truth"]["samples"]} for r in runs]}, indent=1, default=float))
    return result


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--out", type=Path, default=Path("/tmp/eval_uncertainty"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON",
                        help="a Config constant for every cruise, e.g. --set column_from='\"pings\"'")
    parser.add_argument("--scenario", choices=["default", "hard"], default="default",
                        help="the simulator's ground of the surveyed cruises (hard: issue #14)")
    parser.add_argument("--systematic", action=argparse.BooleanOptionalAction, default=True,
                        help="each cruise draws its true mean crust sound speed and density (default: on)")
    args = parser.parse_args(argv)
    print(f"systematic errors: {'on' if args.systematic else 'off'} (the cruises' true mean crust sound speed "
          f"and density {'drawn per seed' if args.systematic else 'exactly the assumed'})", flush=True)
    constants = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    start = time.perf_counter()
    model = train_model(args.out)
    runs = []
    for seed in range(1, args.seeds + 1):
        runs.append(run_seed(seed, args.out, model, args.minutes, constants, systematic=args.systematic,
                             scenario=args.scenario))
        result = write_result(runs, args.out, time.perf_counter() - start, args.systematic)
        print(f"seed {seed} ({args.scenario}): {seed_line(runs[-1])}; {result['seconds']:.0f} s", flush=True)
    print(json.dumps(result, indent=1, default=float))
    return result


if __name__ == "__main__":
    main()
