"""Cruise estimates against the simulator's truth, on a processed store (e.g. after `make demo`).

    python -m benchmarks.eval_fusion --store stores/demo/DEMO01.zarr --truth stores/demo/incoming/DEMO01-truth
"""
from __future__ import annotations

import argparse
from pathlib import Path


def main(argv=None) -> dict:
    from crustflow.products.summary import cruise_summary
    from crustflow.store import CruiseStore

    from .eval_uncertainty import score
    from .truth import samples_truth, surveyed_truth

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--store", required=True)
    parser.add_argument("--truth", required=True)
    args = parser.parse_args(argv)
    store = CruiseStore(args.store)
    facts = cruise_summary(store)
    true = surveyed_truth(store, Path(args.truth), store.config())
    est = {"cover_pct": facts["cover_pct"], "thickness_mm": facts["thickness_mm"], "mass_t": facts["mass_t"]}
    for key in ("cover_pct", "thickness_mm", "mass_t"):
        e = est[key]
        value = e["mean"] if "mean" in e else e["value"]
        inside = abs(value - true[key]) <= e["uncertainty"]
        print(f"{key:>12}: estimated {value:.2f} ± {e['uncertainty']:.2f}, true {true[key]:.2f} "
              f"({'inside' if inside else 'OUTSIDE'} the uncertainty)")
    print(f"{true['cells_with_truth']} surveyed cells with truth of {true['cells_surveyed']}; true tonnes from the "
          f"vertical column {true['mass_t']:.2f} t (from the normal thickness {true['mass_t_normal_thickness']:.2f} t)")
    truth = {**true, "samples": samples_truth(Path(args.truth))}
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
