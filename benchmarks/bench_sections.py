"""Fixed costs of `crustflow process` (issue #18): per section and stage, per run, and of a rerun.

- section length: the demo cruise (three 6-minute dives, decimated by 8) cut into 10 m and into 1 m sections,
  the same points and pings, processed from scratch with ``--sequential`` and in the default mode (a thread per
  core of the CLI's process, no cluster), the two stores' runs alternating; the extra time of the 1 m run over its extra sections and stages is
  the fixed cost of one (wall and CPU; each run also gives the load average it ended at: the machine is shared);
- a rerun on the finished cruise (everything up to date), which starts no cluster;
- :func:`fixed_cost`, the fixed cost of a run (the default mode, and the local cluster asked for with
  ``--workers``, against ``--sequential`` on a dive of nearly empty sections), is measured by ``bench_e2e`` with it.

    python -m benchmarks.bench_sections [--repeats 1] [--work benchmarks/work]

Ratios are of figures measured in this run.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

from .runs import cli, cli_env, ingested, median, reset, timed_cpu

CRUISE = "DEMO01"


def demo_stores(work: Path, dives: int = 3, minutes: float = 6, decimate: int = 8,
                model: Path | None = None) -> dict[float, Path]:
    """The demo cruise ingested twice, with 10 m and with 1 m sections, and a quick model in each (a copy of
    ``model`` when given)."""
    from crustflow.simulate import simulate_cruise
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore
    from tests.builders import quick_model

    name = f"demo-{dives}x{minutes:g}min-d{decimate}"
    folder = work / name / CRUISE
    if not (folder / "cruise.toml").exists():
        shutil.rmtree(folder.parent, ignore_errors=True)
        simulate_cruise(folder.parent, CRUISE, dives=dives, minutes=minutes, seed=1, decimate=decimate, labels=True)
    stores = {}
    for length in (10.0, 1.0):
        store = work / f"{name}-{length:g}m.zarr"
        if not (store / "models" / "quick").exists():
            copy = work / f"{name}-{length:g}m-in" / CRUISE
            shutil.rmtree(copy.parent, ignore_errors=True)
            shutil.copytree(folder, copy)
            with open(copy / "cruise.toml", "a") as stream:
                stream.write(f"\n[constants]\nsection_length_m = {length}\n")
            shutil.rmtree(store, ignore_errors=True)
            ingest(copy, store)
            if model is None:
                quick_model(CruiseStore(store), f"{CRUISE}-D{min(dives, 2):02d}", "quick", n=3000)
            else:
                shutil.copytree(model, store / "models" / "quick")
        stores[length] = store
    return stores


def process_times(store: Path, repeats: int, *extra, rerun: bool = True) -> tuple[float, int, float | None, float]:
    """(median seconds from scratch, number of section stages, seconds of a rerun on the finished cruise, median
    CPU seconds of the process tree from scratch)."""
    runs = []
    for _ in range(repeats):
        reset(store)
        runs.append(timed_cpu(cli("process", "--store", store, "--model", "quick", *extra), cli_env()))
    wall, cpu = median([w for w, _ in runs]), median([c for _, c in runs])
    stages = sum(1 for p in (store / "records").rglob("s*.json") if json.loads(p.read_text())["status"] == "done")
    if not rerun:
        return wall, stages, None, cpu
    again = median([timed_cpu(cli("process", "--store", store, "--model", "quick", *extra), cli_env())[0]
                    for _ in range(repeats)])
    return wall, stages, again, cpu


def alternating_times(stores: dict[float, Path], repeats: int, *extra) -> dict[float, dict]:
    """:func:`process_times` of each store, the stores' runs alternating (10 m, 1 m, 10 m, 1 m, ...), then their
    reruns: a ratio between two stores is then not the machine's drift between two blocks of runs (the same code
    moved by up to 18 % between blocks of runs on the idle machine, session 8)."""
    runs: dict[float, list] = {length: [] for length in stores}
    for _ in range(repeats):
        for length, store in stores.items():
            reset(store)
            runs[length].append(timed_cpu(cli("process", "--store", store, "--model", "quick", *extra), cli_env()))
    out = {}
    for length, store in stores.items():
        stages = sum(1 for p in (store / "records").rglob("s*.json") if json.loads(p.read_text())["status"] == "done")
        out[length] = {"seconds": median([w for w, _ in runs[length]]), "cpu_s": median([c for _, c in runs[length]]),
                       "runs_s": [w for w, _ in runs[length]], "section_stages": stages}
    reruns: dict[float, list] = {length: [] for length in stores}
    for _ in range(repeats):
        for length, store in stores.items():
            reruns[length].append(timed_cpu(cli("process", "--store", store, "--model", "quick", *extra), cli_env())[0])
    for length in stores:
        out[length]["rerun_s"] = median(reruns[length])
    return out


def fixed_cost(work: Path, repeats: int, model: Path, *, seconds: float = 300.0, prefect: bool = False) -> dict:
    """The fixed cost of a run: the default mode (a local dask cluster) against ``--sequential`` on a dive of
    nearly empty sections (a few points and pings each), and with ``prefect`` as the Prefect flow with a
    temporary server."""
    from crustflow.store import CruiseStore
    from tests.builders import build_cruise

    root = work / f"empty-{seconds:g}s"
    if not (root / "EM01.zarr" / "models" / "quick").exists():
        shutil.rmtree(root, ignore_errors=True)
        folder = build_cruise(root, cruise="EM01", dives=("EM01-D01",), seconds=seconds, points_per_tile=600)
        ingested(root, folder, "EM01.zarr", model_from=model)
    store = root / "EM01.zarr"
    stages = CruiseStore(store).sections("EM01-D01").sizes["section"] * 3
    # a few pings per section: the summary says the pings are missing (exit 3), which is what this dive is
    partial = "--allow-partial"
    default, _, _, default_cpu = process_times(store, repeats, partial, rerun=False)
    sequential, _, _, sequential_cpu = process_times(store, repeats, "--sequential", partial, rerun=False)
    # the local cluster itself, asked for: the default mode runs a dive this small on threads of its own process
    cluster, _, _, cluster_cpu = process_times(store, repeats, "--workers", str(os.cpu_count() or 1), partial,
                                               rerun=False)
    out = {"stages": stages, "default_s": default, "sequential_s": sequential, "per_run_s": default - sequential,
           "per_stage_s": (default - sequential) / stages, "default_cpu_s": default_cpu,
           "sequential_cpu_s": sequential_cpu, "per_run_cpu_s": default_cpu - sequential_cpu,
           "cluster_s": cluster, "cluster_cpu_s": cluster_cpu, "per_run_cluster_cpu_s": cluster_cpu - sequential_cpu}
    if prefect:
        try:
            out["prefect_s"], _, _, out["prefect_cpu_s"] = process_times(store, repeats, "--prefect", partial,
                                                                         rerun=False)
        except RuntimeError as exc:     # the temporary server may not start in time on a loaded machine: say so
            out["prefect_error"] = str(exc).strip().splitlines()[-1].split(" - ")[-1][:300]
            return out
        out["prefect_server_s"] = out["prefect_s"] - default
        out["prefect_server_cpu_s"] = out["prefect_cpu_s"] - default_cpu
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    parser.add_argument("--dives", type=int, default=3, help="of the demo cruise")
    parser.add_argument("--minutes", type=float, default=6.0, help="per dive")
    parser.add_argument("--decimate", type=int, default=8)
    parser.add_argument("--model", type=Path, default=None, help="a model folder to use (default: fit a quick one)")
    parser.add_argument("--modes", nargs="+", choices=("sequential", "default"), default=["sequential", "default"])
    args = parser.parse_args(argv)
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    stores = demo_stores(work, args.dives, args.minutes, args.decimate, args.model)
    out: dict = {"repeats": args.repeats, "modes": {}}
    for mode in args.modes:
        extra = ("--sequential",) if mode == "sequential" else ()
        runs = alternating_times(stores, args.repeats, *extra)
        for length in runs:
            runs[length]["load"] = round(os.getloadavg()[0], 2)
        fine, coarse = runs[1.0], runs[10.0]
        extra_stages = fine["section_stages"] - coarse["section_stages"]
        out["modes"][mode] = {"runs": runs, "ratio": fine["seconds"] / coarse["seconds"],
                              "per_section_stage_s": (fine["seconds"] - coarse["seconds"]) / max(1, extra_stages),
                              "cpu_ratio": fine["cpu_s"] / coarse["cpu_s"],
                              "per_section_stage_cpu_s": (fine["cpu_s"] - coarse["cpu_s"]) / max(1, extra_stages)}
        print(json.dumps({mode: out["modes"][mode]}, indent=1), flush=True)
    print(json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
