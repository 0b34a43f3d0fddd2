"""Peak memory per worker and where 1 -> 2 workers loses time (issue #18): `crustflow process` from scratch on a
store, in each mode asked for, with every process of its tree watched.

    python -m benchmarks.bench_memory STORE [--modes threads workers-1 workers-2] [--repeats 1] [--code DIR ...]
    python -m benchmarks.bench_memory STORE --sections       (one process, section after section: what each holds)

"Per worker" is measured so in each mode:
- threads (the default): the CLI's process runs the sections on a thread per core, so its peak resident memory
  (``ru_maxrss``) is the figure for all its section threads together; it is given whole, and per thread;
- ``--workers N`` (a local dask cluster): each worker process's own ``ru_maxrss``, which every section record
  holds (``peak_rss_mib``), the highest of them; the CLI's process (client and scheduler) is given beside it.

``max_rss_mib`` is exact: the largest ``ru_maxrss`` of the CLI's process and its children (on threads, the CLI's
process). CPU is user + system of each process, sampled every 0.1 s (a process that ends is counted at its last sample; the
tree's total is exact, from ``getrusage(RUSAGE_CHILDREN)``). From the records: when the first section stage started
and the last ended, so the run's wall time splits into the section waves and what the CLI's process does alone
before and after them (imports, planning, starting the cluster, maps, summary). ``--code DIR`` runs another
checkout's crustflow (e.g. ``git archive main``) in the same run, alternated with this one, for before/after.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .runs import children_cpu, cli, cli_env, median, reset

MODES = {"threads": [], "sequential": ["--sequential"], "workers-1": ["--workers", "1"],
         "workers-2": ["--workers", "2"]}


def watched(args: list[str], env: dict, cwd: Path | None = None) -> dict:
    """Run ``args`` (in ``cwd``); its wall time, the tree's CPU, and each process's CPU and peak RSS as sampled."""
    import psutil

    cpu0, started = children_cpu(), time.perf_counter()
    errors = tempfile.TemporaryFile("w+")        # not a pipe: a long run's progress output would fill it
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=errors, text=True, cwd=cwd)
    root, seen, usage = psutil.Process(proc.pid), {}, None
    while usage is None:
        try:
            tree = [root, *root.children(recursive=True)]
        except psutil.Error:
            tree = []
        for p in tree:
            try:
                with p.oneshot():
                    cpu, rss = sum(p.cpu_times()[:2]), p.memory_info().rss
                    e = seen.setdefault(p.pid, {"parent": p.ppid(), "cpu_s": 0.0, "rss_mib": 0.0})
                    e["cpu_s"], e["rss_mib"] = cpu, max(e["rss_mib"], rss / 2 ** 20)
            except psutil.Error:
                pass
        time.sleep(0.1)
        pid, status, rusage = os.wait4(proc.pid, os.WNOHANG)
        if pid:                  # its exact peak: the largest of the process's and its waited-for children's
            usage, proc.returncode = rusage, os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - started
    if proc.returncode:
        errors.seek(0)
        raise RuntimeError(f"{' '.join(map(str, args))} failed:\n{errors.read()[-3000:]}")
    cli_pid = proc.pid
    workers = [e for pid, e in seen.items() if pid != cli_pid and e["cpu_s"] > 0.5]
    return {"wall_s": wall, "cpu_s": children_cpu() - cpu0, "max_rss_mib": usage.ru_maxrss / 1024,
            "cli_cpu_s": seen.get(cli_pid, {}).get("cpu_s"),
            "cli_rss_mib": seen.get(cli_pid, {}).get("rss_mib"),
            "workers_cpu_s": [round(e["cpu_s"], 2) for e in workers],
            "workers_rss_sampled_mib": [round(e["rss_mib"]) for e in workers]}


def waves(store: Path) -> dict:
    """From the section records: the span of the section waves, the sum of the stages' own seconds, the peak
    RSS a record holds (its process's ``ru_maxrss``), and the last wave's tail (its last section's end after the
    wave's next-to-last one, the imbalance of the last batch)."""
    records = [json.loads(p.read_text()) for p in (store / "records").rglob("*.json")]
    records = [r for r in records if r.get("status") == "done" and "seconds" in r and "stage" in r]
    spans = {}
    for r in records:
        end, start = r["finished_at"], r["finished_at"] - r["seconds"]
        lo, hi, ends = spans.get(r["stage"], (start, end, []))
        spans[r["stage"]] = (min(lo, start), max(hi, end), [*ends, end])
    tails = {st: (sorted(e)[-1] - sorted(e)[-2]) if len(e) > 1 else 0.0 for st, (_, _, e) in spans.items()}
    first, last = min(s for s, _, _ in spans.values()), max(e for _, e, _ in spans.values())
    return {"waves_s": last - first, "waves_started_at": first, "waves_ended_at": last,
            "stage_seconds": round(sum(r["seconds"] for r in records), 2),
            "tails_s": {k: round(v, 2) for k, v in tails.items()},
            "peak_rss_mib_records": round(max(r.get("peak_rss_mib", 0) for r in records))}


def one_run(store: Path, mode: str, code: Path | None) -> dict:
    reset(store)
    env = cli_env()
    if code is not None:                  # ``python -m`` puts the working directory first on the path
        env["PYTHONPATH"] = str(code)
    started = time.time()
    out = watched(cli("process", "--store", store, "--model", "quick", *MODES[mode]), env, code)
    w = waves(store)
    out.update(w, before_waves_s=w.pop("waves_started_at") - started,
               after_waves_s=started + out["wall_s"] - w.pop("waves_ended_at"))
    out["threads"] = 0 if mode != "threads" else os.cpu_count()
    return {k: round(v, 2) if isinstance(v, float) else v for k, v in out.items()}


def sections(store: Path) -> list[dict]:
    """In this process, section after section (``--sequential``'s calls): each stage's peak resident memory above
    what the process held before it (the kernel's high-water mark, reset per section), what it still holds after,
    and the decoded tiles kept; then what the caches and freed-but-kept heap hold at the end."""
    import ctypes
    import gc

    from crustflow import pipeline
    from crustflow.products.lifecycle import one_malloc_arena
    from crustflow.store import CruiseStore, kept

    one_malloc_arena()
    reset(store)

    def mib(field: str) -> float:
        line = next(x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith(field))
        return int(line.split()[1]) / 1024

    s = CruiseStore(store)
    s.prepare_results(s.usable_dives())
    model = pipeline.resolve_model(s, "quick")
    rows = []
    for stage in ("visual", "acoustic", "fusion"):
        for dive, k in pipeline.plan(s):
            before, c0 = mib("VmRSS"), time.process_time()
            Path("/proc/self/clear_refs").write_text("5")           # resets the high-water mark (VmHWM)
            pipeline.process_section(s, dive, k, stage, model=model)
            rows.append({"stage": stage, "section": k, "cpu_s": round(time.process_time() - c0, 2),
                         "rss_before_mib": round(before), "peak_above_mib": round(mib("VmHWM") - before),
                         "rss_after_mib": round(mib("VmRSS")),
                         "tiles_mib": round(kept.decoded_bytes("points") / 2 ** 20)})
    gc.collect()
    held: dict[str, int] = {}
    for key, value in kept._MEMO.items():      # what the process keeps for the run, by kind of memo entry
        held[key[1]] = held.get(key[1], 0) + _array_bytes(value)
    rows.append({"memo_mib": {k: round(v / 2 ** 20, 1) for k, v in held.items() if v}, "memo_entries": len(kept._MEMO)})
    end = mib("VmRSS")
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    trimmed = mib("VmRSS")
    kept.clear()
    from crustflow.stages import acoustic

    acoustic._FRAMES.clear()
    gc.collect()
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    rows.append({"end_rss_mib": round(end), "after_malloc_trim_mib": round(trimmed),
                 "after_caches_cleared_mib": round(mib("VmRSS"))})
    return rows


def _array_bytes(value, seen: set | None = None) -> int:
    """The bytes of the numpy arrays a memoised value holds (xarray datasets, tuples, dicts, objects)."""
    import numpy as np

    seen = set() if seen is None else seen
    if id(value) in seen:
        return 0
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        return _array_bytes(value.base, seen) if isinstance(value.base, np.ndarray) else value.nbytes
    if hasattr(value, "variables") and hasattr(value, "data_vars"):          # an xarray Dataset, loaded parts only
        data = [v._data for v in value.variables.values()]
        return sum(_array_bytes(d, seen) for d in data if isinstance(d, np.ndarray))
    if isinstance(value, dict):
        return sum(_array_bytes(v, seen) for v in value.values())
    if isinstance(value, (list, tuple)):
        return sum(_array_bytes(v, seen) for v in value)
    return _array_bytes(vars(value), seen) if hasattr(value, "__dict__") else 0


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("store", type=Path, help="a store with a model named 'quick' (its records are reset)")
    parser.add_argument("--modes", nargs="+", default=["threads", "workers-1", "workers-2"], choices=list(MODES))
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--code", type=Path, nargs="*", default=[],
                        help="other checkouts' crustflow to run too, alternated with this one")
    parser.add_argument("--sections", action="store_true", help="section after section in this process")
    args = parser.parse_args(argv)
    if args.sections:
        rows = sections(args.store.resolve())
        for row in rows:
            print(json.dumps(row), flush=True)
        return {"sections": rows}
    out: dict = {"store": str(args.store), "load_start": os.getloadavg(), "runs": []}
    for _ in range(args.repeats):
        for code in [None, *args.code]:
            for mode in args.modes:
                run = {"code": str(code or "this"), "mode": mode, **one_run(args.store.resolve(), mode, code),
                       "load": os.getloadavg()[0]}
                print(json.dumps(run), flush=True)
                out["runs"].append(run)
    out["efficiency"] = {}
    for code in {r["code"] for r in out["runs"]}:
        one = [r["wall_s"] for r in out["runs"] if r["code"] == code and r["mode"] == "workers-1"]
        two = [r["wall_s"] for r in out["runs"] if r["code"] == code and r["mode"] == "workers-2"]
        if one and two:
            out["efficiency"][code] = median(one) / (2 * median(two))
    out["load_end"] = os.getloadavg()
    print(json.dumps({k: out[k] for k in ("efficiency", "load_start", "load_end")}))
    return out


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
