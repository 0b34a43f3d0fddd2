"""Simulator throughput: one dive at full rate, wall time and peak memory, in a fresh process.

    python -m benchmarks.bench_simulate [--minutes 60] [--repeats 1]
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import json, resource, sys, time
from crustflow.simulate import simulate_cruise
minutes, out = float(sys.argv[1]), sys.argv[2]
simulate_cruise(out, "WARM", dives=1, minutes=0.1, seed=1)          # compile (or load cached kernels) first
started = time.perf_counter()
root = simulate_cruise(out, "BENCH", dives=1, minutes=minutes, seed=1)
elapsed = time.perf_counter() - started
print(json.dumps({"seconds": elapsed, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def run(minutes: float) -> dict:
    out = Path(tempfile.mkdtemp(prefix="crustflow-bench-sim-"))
    try:
        result = subprocess.run([sys.executable, "-c", CHILD, str(minutes), str(out)], capture_output=True, text=True, check=True)
        figures = json.loads(result.stdout.strip().splitlines()[-1])
        root = out / "BENCH" / "BENCH-D01"
        points = sum(p.stat().st_size for p in (root / "points").iterdir())
        pings = sum(p.stat().st_size for p in (root / "pings").iterdir())
        figures.update(minutes=minutes, bytes_written=points + pings,
                       seconds_per_dive_hour=figures["seconds"] * 60.0 / minutes)
        return figures
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    results = [run(args.minutes) for _ in range(args.repeats)]
    for r in results:
        print(f"simulate {r['minutes']:.0f} min full rate: {r['seconds']:.1f} s "
              f"({r['seconds_per_dive_hour']:.1f} s per dive-hour, target < 180), peak RSS {r['peak_rss_mib']:.0f} MiB, "
              f"{r['bytes_written'] / 1e9:.2f} GB written")
    return results


if __name__ == "__main__":
    main()
