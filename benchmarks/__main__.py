"""Run every benchmark and write benchmarks/RESULTS.md (figures measured in this run)."""
from __future__ import annotations

import datetime
import platform
from pathlib import Path

from . import bench_simulate


def main() -> None:
    import crustflow

    lines = [f"# Benchmark results", "",
             f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, crustflow {crustflow.__version__}, "
             f"Python {platform.python_version()}, {platform.machine()}, {__import__('os').cpu_count()} cores", ""]
    sim = bench_simulate.main(["--minutes", "60", "--repeats", "1"])
    for r in sim:
        lines.append(f"- simulator, one dive-hour at full rate: {r['seconds']:.1f} s (target < 180 s), "
                     f"peak RSS {r['peak_rss_mib']:.0f} MiB, {r['bytes_written'] / 1e9:.2f} GB of ship files")
    Path(__file__).with_name("RESULTS.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
