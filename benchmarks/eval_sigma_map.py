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
  sigma without its sound-speed part;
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
