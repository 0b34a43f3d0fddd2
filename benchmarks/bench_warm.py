"""Scaling with dive length in a process that outlives its runs, as ``crustflow watch`` is (issue #18).

``bench_e2e`` times ``crustflow process`` as a new process per run: each run pays ~2.3 s that does not grow with
the dive (imports, numba's kernels, the model, planning), and that fixed part alone holds the log-log slope of
wall time against dive length under 0.9 between 15 and 60 minutes. A watcher imports and loads once and then
processes each dive the ship delivers in the same process. This benchmark does what such a process does: it
imports crustflow once, processes a small dive to load the kernels, then processes fresh stores of dives of
several lengths on the threads of this process (``crustflow.products.watch.process_on_threads``, what ``watch``
runs per tick), each run from scratch with nothing of an earlier run kept (``crustflow.store.kept.clear``), and
fits the slope over the runs of this one process.

    python -m benchmarks.bench_warm [--minutes 15 60] [--repeats 3] [--work benchmarks/work]

The dives are those of ``bench_e2e`` (full rate, seed 3), ingested here; the model is ``--model``, else
``benchmarks/work/model`` (``bench_e2e`` fits it), else one fitted here.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from .bench_e2e import dive
from .bench_targets import loglog_slope
from .runs import ingested, median, reset


def warm_runs(stores: dict[float, Path], repeats: int) -> list[dict]:
    """Per dive length: the median wall and CPU seconds (of this process, every thread) of processing it from
    scratch in this process, and the stages' own seconds from the records."""
    from crustflow.products.watch import process_on_threads
    from crustflow.store import CruiseStore, kept, read_record

    out = []
    for minutes, store in stores.items():
        walls, cpus = [], []
        for _ in range(repeats):
            reset(store)
            kept.clear()                          # a new dive: nothing read of it yet
            cruise = CruiseStore(store)
            cpu, wall = time.process_time(), time.perf_counter()
            result = process_on_threads(str(store), cruise.usable_dives(), str(store / "models" / "quick"))
            walls.append(time.perf_counter() - wall)
            cpus.append(time.process_time() - cpu)
            if result["failures"] or result["summary"] is None:
                raise SystemExit(f"{store}: the run failed: {result['failures'][:3]}")
        records = [read_record(cruise, d, stage, k) for d in cruise.usable_dives()
                   for k in range(cruise.n_sections(d)) for stage in ("visual", "acoustic", "fusion")]
        out.append({"minutes": minutes, "seconds": median(walls), "cpu_s": median(cpus), "runs_s": walls,
                    "section_work_s": sum(r["seconds"] for r in records)})
        print(json.dumps(out[-1]), flush=True)
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, nargs="+", default=[15.0, 60.0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--decimate", type=int, default=1, help="1 = full rate")
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    parser.add_argument("--model", type=Path, default=None, help="a model folder (default: WORK/model, else fit one)")
    args = parser.parse_args(argv)
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    model = args.model or (work / "model" if (work / "model" / "zarr.json").exists() else None)
    stores = {}
    for minutes in [min(args.minutes)] + sorted(args.minutes):
        if minutes not in stores:
            stores[minutes], _ = ingested(work, dive(work, minutes, args.decimate), f"warm-{minutes:g}.zarr", model)
            model = model or stores[minutes] / "models" / "quick"
    started = time.perf_counter()
    warm_runs({min(args.minutes): stores[min(args.minutes)]}, 1)          # imports, kernels: once per process
    warm_up_s = time.perf_counter() - started
    runs = warm_runs(stores, args.repeats)
    out = {"cores": os.cpu_count(), "repeats": args.repeats, "warm_up_s": warm_up_s, "runs": runs,
           **{f"loglog_slope{suffix}": loglog_slope(runs, field, 0.0, float("inf"))
              for suffix, field in (("", "seconds"), ("_cpu", "cpu_s"), ("_section_work", "section_work_s"))},
           "load_end": os.getloadavg()}
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
