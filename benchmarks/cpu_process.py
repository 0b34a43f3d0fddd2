"""CPU seconds of the whole chain in one process (`--sequential`'s calls), from scratch and then as a rerun on the
finished cruise (issue #18). CPU time, unlike wall time, hardly depends on what else the machine is running.

    python -m benchmarks.cpu_process STORE [STORE ...]      (stores with a model named "quick"; records reset)
"""
from __future__ import annotations

import shutil
import sys
import time

from crustflow.products.summary import process_cruise
from crustflow.store import CruiseStore, layout


def cpu_seconds(path: str) -> dict:
    for sub in (layout.RECORDS, layout.RESULTS):
        shutil.rmtree(f"{path}/{sub}", ignore_errors=True)
    store = CruiseStore(path)
    c0, w0 = time.process_time(), time.perf_counter()
    first = process_cruise(store, model="quick")
    c1, w1 = time.process_time(), time.perf_counter()
    again = process_cruise(store, model="quick")
    c2, w2 = time.process_time(), time.perf_counter()
    return {"store": path, "section_stages": first["counts"]["done"], "cpu_s": c1 - c0, "wall_s": w1 - w0,
            "rerun_cpu_s": c2 - c1, "rerun_wall_s": w2 - w1, "rerun_skipped": again["counts"]["skipped"]}


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(cpu_seconds(p), flush=True)
