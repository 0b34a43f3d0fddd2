"""Run every benchmark and write benchmarks/RESULTS.md (figures measured in this run)."""
from __future__ import annotations

import datetime
import os
import platform
from pathlib import Path

from . import bench_simulate, bench_visual, eval_acoustic


def main() -> None:
    import crustflow

    lines = ["# Benchmark results", "",
             f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, crustflow {crustflow.__version__}, "
             f"Python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores", ""]
    for r in bench_simulate.main(["--minutes", "60", "--repeats", "1"]):
        lines.append(f"- simulator, one dive-hour at full rate: {r['seconds']:.1f} s (target < 180 s), "
                     f"peak RSS {r['peak_rss_mib']:.0f} MiB, {r['bytes_written'] / 1e9:.2f} GB of ship files")
    v = bench_visual.main(["--minutes", "5", "--repeats", "3"])
    lines.append(f"- cell features: {v['points_per_s'] / 1e6:.1f} M points/s, {v['cells_per_s']:,.0f} cells/s "
                 f"({v['points']:,} points, median of 3)")
    lines.append(f"- inference, folded poly-2 vs scikit-learn predict on {v['inference_cells']:,} cells "
                 f"({v['support_vectors']} support vectors): {v['speedup']:.0f}x (target >= 10x)")
    a = eval_acoustic.main(["--minutes", "10"])
    for key, s in a.items():
        if key == "csd":
            continue
        noise, picker = key
        lines.append(f"- thickness, noise {noise:g} counts, {picker}: within ±3 mm {100 * s['within_3mm']:.1f} % of "
                     f"{s['crust_pings']} crust pings, median |error| {s['median_abs_error_mm']:.2f} mm, detection "
                     f"{100 * s['detection']:.1f} %, false thickness {100 * s['false_thickness_non_crust']:.2f} %, "
                     f"{s['pings_per_s']:.0f} pings/s")
    c = a["csd"]
    lines.append(f"- CSD kernel {c['kernel_pings_per_s']:,.0f} pings/s vs scipy.fft window peer "
                 f"{c['peer_pings_per_s']:,.0f} pings/s: {c['ratio']:.1f}x")
    Path(__file__).with_name("RESULTS.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
