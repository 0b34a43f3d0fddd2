"""The fixed cost of a run split into its parts (issue #18): `crustflow process` from scratch in this process, each
part's CPU and wall seconds, and inside each part the CPU of the imports it triggered and of numba's loading of
kernels (from the on-disk cache, or compiling them). No profiler: the figures are the run's own.

    python -m benchmarks.bench_profile --fixed-cost --store benchmarks/work/empty-1200s/EM01.zarr [--sequential]

On a dive of nearly empty sections (``bench_sections.fixed_cost``'s) the stages' parts are the per-section cost
(39 section stages on the 1,200 s dive); imports, kernels, model, maps, summary and consolidation are the cost of
the run. With the threads of the default mode the parts overlap and their CPU (all threads') is not theirs alone:
split with ``--sequential``, and time the default mode on its own for the total.
"""
from __future__ import annotations

import importlib
import importlib._bootstrap as bootstrap
import os
import time
from pathlib import Path

from .runs import reset


OUTSIDE = "the CLI and the rest (outside the parts)"


class Split:
    """CPU and wall seconds per part, a part's own (the parts called inside it are theirs), with the CPU of the
    imports and of numba's kernel loading done inside it."""

    def __init__(self) -> None:
        self.parts: dict[str, dict[str, float]] = {}
        self.stack: list[str] = []
        self.depth = {"imports": 0, "numba": 0}
        self.after_import: dict = {}              # module name -> called with the module once it is imported

    def _row(self, name: str) -> dict[str, float]:
        return self.parts.setdefault(name, {"calls": 0, "cpu_s": 0.0, "wall_s": 0.0, "imports_cpu_s": 0.0,
                                            "numba_cpu_s": 0.0})

    def part(self, name: str, fn):
        def timed(*args, **kwargs):
            self.stack.append(name)
            c0, w0 = time.process_time(), time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.stack.pop()
                cpu, wall = time.process_time() - c0, time.perf_counter() - w0
                row = self._row(name)
                row["calls"] += 1
                row["cpu_s"] += cpu
                row["wall_s"] += wall
                if self.stack:                        # not the caller's own
                    self._row(self.stack[-1])["cpu_s"] -= cpu
                    self._row(self.stack[-1])["wall_s"] -= wall
        return timed

    def inside(self, kind: str, fn):
        """``fn`` (an import, a kernel's first call) charged to the part running it, outermost calls only."""
        def charged(*args, **kwargs):
            if self.depth[kind]:
                return fn(*args, **kwargs)
            self.depth[kind] += 1
            c0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.depth[kind] -= 1
                self._row(self.stack[-1] if self.stack else OUTSIDE)[f"{kind}_cpu_s"] += \
                    time.process_time() - c0
                if kind == "imports":
                    import sys

                    for name in [n for n in self.after_import if n in sys.modules]:
                        self.after_import.pop(name)(sys.modules[name])
        return charged


def _stage_module(stage: str):
    return importlib.import_module(f"crustflow.stages.{stage}")


def _stage_run(stage: str):
    return lambda *args, **kwargs: _stage_module(stage).run(*args, **kwargs)


def fixed_cost_split(store_path: Path, *, sequential: bool = True) -> dict:
    """Process ``store_path`` from scratch (model ``quick``) through the CLI's ``process`` in this process."""
    split = Split()
    reset(store_path)
    c0, w0 = time.process_time(), time.perf_counter()
    find_and_load = bootstrap._find_and_load
    bootstrap._find_and_load = split.inside("imports", find_and_load)
    try:
        cli = split.part("import crustflow.cli", lambda: __import__("crustflow.cli", fromlist=["app"]))()
        from numba.core.dispatcher import Dispatcher

        from crustflow import pipeline
        from crustflow.products import summary
        from crustflow.store import CruiseStore

        patches = [(Dispatcher, "_compile_for_args", split.inside("numba", Dispatcher._compile_for_args)),
                   (pipeline, "pending_work", split.part("deciding the mode (records)", pipeline.pending_work)),
                   (summary, "run_waves", split.part("waves: plan, keys, records", pipeline.run_waves)),
                   (pipeline, "_model", split.part("loading the model", pipeline._model)),
                   (pipeline, "write_record", split.part("writing records", pipeline.write_record)),
                   (summary, "_summary_once", split.part("summary", summary._summary_once)),
                   (CruiseStore, "consolidate", split.part("consolidated metadata", CruiseStore.consolidate))]
        originals = [(obj, name, getattr(obj, name)) for obj, name, _ in patches]
        for obj, name, value in patches:
            setattr(obj, name, value)
        # the stages' modules are imported by their first section, as in a run (their imports are that part's)
        pipeline.RUNNERS.update({stage: split.part(f"sections' {stage} stage", _stage_run(stage))
                                 for stage in pipeline.STAGES})
        maps = split.part("dive maps", lambda *args: _stage_module("fusion")._write_dive_maps_unsplit(*args))
        split.after_import["crustflow.stages.fusion"] = lambda module: (
            setattr(module, "_write_dive_maps_unsplit", module.write_dive_maps), setattr(module, "write_dive_maps", maps))
        try:
            cli.app(["process", "--store", str(store_path), "--model", "quick", *(["--sequential"] * sequential)],
                    standalone_mode=False)
        finally:
            for obj, name, value in originals:
                setattr(obj, name, value)
            pipeline.RUNNERS.clear()
            fusion = _stage_module("fusion")
            fusion.write_dive_maps = getattr(fusion, "_write_dive_maps_unsplit", fusion.write_dive_maps)
    finally:
        bootstrap._find_and_load = find_and_load
    total = {"cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - w0}
    total["imports_cpu_s"] = sum(p["imports_cpu_s"] for p in split.parts.values())
    total["numba_cpu_s"] = sum(p["numba_cpu_s"] for p in split.parts.values())
    rest = split._row(OUTSIDE)
    rest["cpu_s"] = total["cpu_s"] - sum(p["cpu_s"] for name, p in split.parts.items() if name != OUTSIDE)
    rest["wall_s"] = total["wall_s"] - sum(p["wall_s"] for name, p in split.parts.items() if name != OUTSIDE)
    parts = dict(sorted(split.parts.items(), key=lambda kv: -kv[1]["cpu_s"]))
    return {"store": str(store_path), "sequential": sequential, "parts": parts, "total": total,
            "load": os.getloadavg()}


def lines(out: dict) -> list[str]:
    """Markdown table of :func:`fixed_cost_split`."""
    rows = ["| part | calls | CPU s (own) | wall s | of which imports, CPU s | of which numba kernels, CPU s |",
            "| --- | --- | --- | --- | --- | --- |"]
    for name, p in out["parts"].items():
        rows.append(f"| {name} | {p['calls']:.0f} | {p['cpu_s']:.2f} | {p['wall_s']:.2f} | {p['imports_cpu_s']:.2f} | "
                    f"{p['numba_cpu_s']:.2f} |")
    t = out["total"]
    rows.append(f"| **whole run** | | {t['cpu_s']:.2f} | {t['wall_s']:.2f} | {t['imports_cpu_s']:.2f} | "
                f"{t['numba_cpu_s']:.2f} |")
    return rows
