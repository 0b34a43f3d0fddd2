"""Cruise estimates against the simulator's truth, on a processed store (e.g. after `make demo`).

    python -m benchmarks.eval_fusion --store stores/demo/DEMO01.zarr --truth stores/demo/incoming/DEMO01-truth
"""
from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None) -> dict:
    from crustflow.products.summary import cruise_summary
    from crustflow.store import CruiseStore
    from crustflow.simulate.truth import read_truth_table

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--store", required=True)
    parser.add_argument("--truth", required=True)
    args = parser.parse_args(argv)
    store = CruiseStore(args.store)
    config = store.config()
    facts = cruise_summary(store)
    from crustflow.stages.visual import open_section_cells

    surveyed = set()
    for dive in store.dives():
        for k in range(store.sections(dive).sizes["section"]):
            cells = open_section_cells(store, dive, k)[["class_code"]].load()
            ok = cells.class_code.values >= 0
            surveyed |= set(zip(cells.ix.values[ok].tolist(), cells.iy.values[ok].tolist()))
    truth = {}
    for dive in store.dives():
        t = read_truth_table(args.truth, dive, "cells")
        truth.update(zip(zip(t["ix"].tolist(), t["iy"].tolist()), zip(t["class"].tolist(), t["thickness_mm"].tolist())))
    rows = [truth[c] for c in surveyed if c in truth]
    cls = np.array([r[0] for r in rows])
    thick = np.array([r[1] for r in rows])
    crust = cls == 0
    true = {"cover_pct": 100 * crust.mean(), "thickness_mm": float(np.nanmean(thick[crust])),
            "mass_t": float(config.density_kg_m3 * np.nansum(thick[crust]) / 1000 * config.cell_size_m ** 2 / 1000)}
    est = {"cover_pct": facts["cover_pct"], "thickness_mm": facts["thickness_mm"], "mass_t": facts["mass_t"]}
    for key in ("cover_pct", "thickness_mm", "mass_t"):
        e = est[key]
        value = e["mean"] if "mean" in e else e["value"]
        inside = abs(value - true[key]) <= e["uncertainty"]
        print(f"{key:>12}: estimated {value:.2f} ± {e['uncertainty']:.2f}, true {true[key]:.2f} "
              f"({'inside' if inside else 'OUTSIDE'} the uncertainty)")
    print(f"{len(rows)} surveyed cells with truth of {len(surveyed)}")
    from pathlib import Path

    from .eval_uncertainty import score

    samples = json.loads((Path(args.truth) / "samples_truth.json").read_text())
    truth = {**true, "samples": dict(zip(samples["sample_id"], samples["thickness_mm_true"]))}
    data = score([{"facts": facts, "truth": truth}])            # #16: intervals and verdicts against truth
    boot, cover = facts["bootstrap"], facts["cover_corrected"]
    print(f"90 % bootstrap interval {boot['interval_t'][0]:.2f}-{boot['interval_t'][1]:.2f} t "
          f"({boot['blocks']} blocks of {boot['block_m']:.1f} m): {'holds' if data['coverage_bootstrap'] else 'MISSES'} "
          f"the true {true['mass_t']:.2f} t")
    if cover.get("correctable"):
        print(f"cover corrected for the classifier {cover['corrected_pct']:.1f} % (raw {cover['raw_pct']:.1f} %, true "
              f"{true['cover_pct']:.1f} %); total {facts['total_corrected']['total_t']:.2f} t")
    print(f"sample verdicts [right, wrong] (right: estimate within 10 mm of the sample's true thickness): "
          f"{data['verdicts']}")
    return {"true": true, "estimated": est, "uncertainty": data}


if __name__ == "__main__":
    main()
