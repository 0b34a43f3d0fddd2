"""End to end on this machine (issues #9, #18): `crustflow process` on a simulated full-rate dive against the floor
(reading the dive's arrays once), a rerun on the finished cruise, scaling with dive length and with workers,
ingest against a plain copy, peak memory per worker, the fixed cost of a run (the local cluster; a temporary
Prefect server with ``--prefect``), and the peers of the three kernels.

    python -m benchmarks.bench_e2e [--minutes 60] [--repeats 3] [--work benchmarks/work]

Every figure is the median of ``--repeats`` runs; ratios are of figures measured in this run.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from crustflow.store import layout

from .bench_sections import fixed_cost
from .runs import cli, cli_env, ingested, median, reset, timed_cpu

CRUISE = "BE"


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def dive(work: Path, minutes: float, decimate: int, seed: int = 3, scenario: str = "default") -> Path:
    """A simulated full-rate (``decimate`` = 1) one-dive cruise on the ``scenario``'s ground, kept between runs."""
    ground = "" if scenario == "default" else f"-{scenario}"
    folder = work / f"{CRUISE}{ground}-{minutes:g}min-d{decimate}" / CRUISE
    if not (folder / "cruise.toml").exists():
        from crustflow.simulate import simulate_cruise

        shutil.rmtree(folder.parent, ignore_errors=True)
        simulate_cruise(folder.parent, CRUISE, dives=1, minutes=minutes, seed=seed, decimate=decimate, labels=True,
                        scenario=scenario)
    return folder


def process_seconds(store: Path, repeats: int, *extra) -> tuple[float, list[dict], float]:
    """Median wall time of `crustflow process` from scratch, the records of the last run, and the median CPU
    seconds of its process tree."""
    times, cpu = [], []
    for _ in range(repeats):
        reset(store)
        wall, used = timed_cpu(cli("process", "--store", store, "--model", "quick", *extra), cli_env())
        times.append(wall)
        cpu.append(used)
    records = [json.loads(p.read_text()) for p in layout.records(store).rglob("*.json")]
    return median(times), records, median(cpu)


def floor_seconds(store: Path, repeats: int) -> float:
    """Reading every array of the dive's points and pings from the store once (what any processing must do)."""
    from crustflow.store import CruiseStore

    def read_all() -> None:
        s = CruiseStore(store)
        for d in s.dives():
            for kind in ("points", "pings"):
                for entry in s.entries(d, kind):
                    part = s._open(entry["part"])
                    for name in part.data_vars:
                        np.asarray(part[name].values)

    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        read_all()
        times.append(time.perf_counter() - started)
    return median(times)


def copy_seconds(folder: Path, work: Path, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        target = work / "copy"
        shutil.rmtree(target, ignore_errors=True)
        started = time.perf_counter()
        shutil.copytree(folder, target)
        os.sync()
        times.append(time.perf_counter() - started)
        shutil.rmtree(target, ignore_errors=True)
    return median(times)


def rerun_seconds(store: Path, repeats: int) -> tuple[float, float]:
    """`crustflow process` again on the finished cruise (everything up to date: decided from the records):
    median wall and CPU seconds."""
    runs = [timed_cpu(cli("process", "--store", store, "--model", "quick"), cli_env()) for _ in range(repeats)]
    return median([w for w, _ in runs]), median([c for _, c in runs])


def peers(minutes: float, repeats: int, store: Path) -> dict:
    """The three kernels against the way a script would do it, on the same data in this run."""
    from benchmarks.bench_visual import main as visual
    from benchmarks.bench_visual import pandas_peer
    from benchmarks.eval_acoustic import csd_comparison
    from crustflow.store import CruiseStore

    features = pandas_peer(minutes, repeats)
    v = visual(["--minutes", str(minutes), "--repeats", str(repeats)])
    pings = CruiseStore(store).pings(f"{CRUISE}-D01")
    csd = csd_comparison(pings.isel(ping=slice(0, min(2400, pings.sizes["ping"]))).load().amplitude.values, repeats)
    return {**features, "inference_vs_sklearn": v["speedup"], "csd_vs_scipy": csd["ratio"], "csd": csd}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=60.0, help="dive length of the main run (the 1x of scaling)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--decimate", type=int, default=1, help="1 = full rate")
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    parser.add_argument("--model", type=Path, default=None, help="a model folder to use (default: fit a quick one)")
    parser.add_argument("--peer-minutes", type=float, default=1.0, help="minutes of full-rate points for the peers")
    parser.add_argument("--scaling", type=float, nargs="+", default=[0.25, 0.5],
                        help="the other dive lengths of the scaling runs, as fractions of --minutes")
    parser.add_argument("--empty-seconds", type=float, default=1200.0,
                        help="length of the nearly empty dive of the fixed-cost runs")
    parser.add_argument("--prefect", action=argparse.BooleanOptionalAction, default=True,
                        help="also time the fixed cost as the Prefect flow with a temporary server")
    args = parser.parse_args(argv)
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    out: dict = {"minutes": args.minutes, "decimate": args.decimate, "repeats": args.repeats, "cores": os.cpu_count()}

    folder = dive(work, args.minutes, args.decimate)
    raw = _folder_bytes(folder)
    ingest_times = []
    for i in range(args.repeats):
        store, seconds = ingested(work, folder, "main.zarr", args.model if i == 0 else work / "model")
        if i == 0:
            shutil.rmtree(work / "model", ignore_errors=True)
            shutil.copytree(layout.model(store, "quick"), work / "model")
        ingest_times.append(seconds)
    out["ingest"] = {"bytes": raw, "seconds": median(ingest_times), "mb_s": raw / 1e6 / median(ingest_times)}
    copy = copy_seconds(folder, work, args.repeats)
    out["ingest"].update(copy_seconds=copy, copy_mb_s=raw / 1e6 / copy, vs_copy=median(ingest_times) / copy)

    wall, records, cpu = process_seconds(store, args.repeats)
    rerun, rerun_cpu = rerun_seconds(store, args.repeats)
    floor = floor_seconds(store, args.repeats)
    section_s = {st: sum(r["seconds"] for r in records if r["stage"] == st) for st in ("visual", "acoustic", "fusion")}
    out["process"] = {"seconds": wall, "realtime_factor": args.minutes * 60 / wall, "floor_seconds": floor,
                      "vs_floor": wall / floor, "peak_rss_mib_per_worker": max(r["peak_rss_mib"] for r in records),
                      "stage_seconds": section_s, "sections": len(records) // 3, "rerun_seconds": rerun,
                      "cpu_s": cpu, "rerun_cpu_s": rerun_cpu, "load": os.getloadavg()}
    print(json.dumps(out["process"], indent=1))

    one, one_records, one_cpu = process_seconds(store, args.repeats, "--workers", "1")
    cores = os.cpu_count() or 1
    # the main run went on threads of the CLI's process (#18): 1 -> N workers compares two local clusters; a
    # record's peak_rss_mib is its process's ru_maxrss: the CLI's process (every section thread) on threads, the
    # worker's own on a cluster
    every, every_records, every_cpu = process_seconds(store, args.repeats, "--workers", str(cores))
    out["workers"] = {"one_s": one, "cores": cores, "all_s": every, "efficiency": one / (cores * every),
                      "one_cpu_s": one_cpu, "all_cpu_s": every_cpu,
                      "peak_rss_mib_per_worker": max(r["peak_rss_mib"] for r in one_records + every_records)}
    scaling = []
    for factor in args.scaling:                 # fractions of the main dive (the 1x)
        minutes = args.minutes * factor
        f = dive(work, minutes, args.decimate)
        s, _ = ingested(work, f, f"scale-{minutes:g}.zarr", work / "model")
        seconds, recs, used = process_seconds(s, args.repeats)
        scaling.append({"minutes": minutes, "seconds": seconds, "cpu_s": used, "per_dive_hour_s": seconds * 60 / minutes,
                        "section_work_s": sum(r["seconds"] for r in recs),
                        "peak_rss_mib": max(r["peak_rss_mib"] for r in recs)})
        shutil.rmtree(s, ignore_errors=True)
    scaling.append({"minutes": args.minutes, "seconds": wall, "cpu_s": cpu, "per_dive_hour_s": wall * 60 / args.minutes,
                    "section_work_s": sum(r["seconds"] for r in records),
                    "peak_rss_mib": out["process"]["peak_rss_mib_per_worker"]})
    x = np.log([r["minutes"] for r in scaling])
    y = np.log([r["seconds"] for r in scaling])
    work_y = np.log([r["section_work_s"] for r in scaling])
    cpu_y = np.log([r["cpu_s"] for r in scaling])
    out["scaling"] = {"runs": scaling, "loglog_slope": float(np.polyfit(x, y, 1)[0]),
                      "loglog_slope_cpu": float(np.polyfit(x, cpu_y, 1)[0]),
                      "loglog_slope_section_work": float(np.polyfit(x, work_y, 1)[0])}
    out["overhead"] = fixed_cost(work, args.repeats, work / "model", seconds=args.empty_seconds,
                                 prefect=args.prefect)
    out["peers"] = peers(args.peer_minutes, args.repeats, store)
    out["load_end"] = os.getloadavg()
    print(json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
