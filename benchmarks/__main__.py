"""Run every benchmark and write benchmarks/RESULTS.md (figures measured in this run)."""
from __future__ import annotations

import datetime
import os
import platform
from pathlib import Path

from . import (bench_e2e, bench_ingest, bench_profile, bench_sections, bench_simulate, bench_targets, bench_visual,
               bench_warm, eval_acoustic, eval_block, peer_acoustic, reference_chain)


def e2e_lines(e: dict) -> list[str]:
    p, i, w, sc, o, pe = e["process"], e["ingest"], e["workers"], e["scaling"], e["overhead"], e["peers"]
    out = [f"- `crustflow process`, one {e['minutes']:g}-minute dive at full rate ({p['sections']} sections, "
           f"{e['cores']} workers): {p['seconds']:.1f} s, {p['realtime_factor']:.1f}x real time (target >= 60x)",
           f"- floor, reading the dive's points and pings from the store once: {p['floor_seconds']:.1f} s; end to end "
           f"= {p['vs_floor']:.1f}x the floor (target < 3x)",
           f"- time inside the sections, summed: visual {p['stage_seconds']['visual']:.1f} s, acoustic "
           f"{p['stage_seconds']['acoustic']:.1f} s, fusion {p['stage_seconds']['fusion']:.1f} s",
           f"- peak resident memory per worker: {p['peak_rss_mib_per_worker']:.0f} MiB (target < 2 GiB)",
           f"- ingest: {i['bytes'] / 1e9:.2f} GB in {i['seconds']:.1f} s = {i['mb_s']:.0f} MB/s; plain copy of the same "
           f"files {i['copy_mb_s']:.0f} MB/s; ingest takes {i['vs_copy']:.1f}x the copy",
           f"- workers: 1 worker {w['one_s']:.1f} s, {w['cores']} workers {w['all_s']:.1f} s, parallel efficiency "
           f"{100 * w['efficiency']:.0f} % (target >= 80 %)"]
    for r in sc["runs"]:
        out.append(f"- scaling, {r['minutes']:g}-minute dive: {r['seconds']:.1f} s wall, {r['per_dive_hour_s']:.0f} s per "
                   f"dive-hour, {r['section_work_s']:.1f} s inside sections, peak {r['peak_rss_mib']:.0f} MiB per worker")
    out.append(f"- scaling, log-log slope of wall time against dive length {sc['loglog_slope']:.2f}, of the time "
               f"inside sections {sc['loglog_slope_section_work']:.2f} (target 0.9-1.1)")
    out.append(f"- rerun on the finished cruise: {p['rerun_seconds']:.1f} s (target <= 3 s)")
    out.append(f"- fixed cost of a run: {o['stages']} nearly empty section stages, default mode (threads of one process) "
               f"{o['default_s']:.1f} s vs the same in one process (`--sequential`) {o['sequential_s']:.1f} s: "
               f"{o['per_run_s']:.1f} s per run (target <= 3 s); as the Prefect flow with a temporary server "
               f"(`--prefect`) {o['prefect_s']:.1f} s, the server {o['prefect_server_s']:.1f} s more")
    out.append(f"- peers on {pe['points']:,} points: cell features {pe['features_vs_pandas']:.0f}x a pandas groupby "
               f"({pe['features_s']:.2f} s vs {pe['pandas_s']:.1f} s); folded inference "
               f"{pe['inference_vs_sklearn']:.0f}x scikit-learn predict; CSD {pe['csd_vs_scipy']:.1f}x the scipy.fft "
               f"window peer (targets >= 10x)")
    return out


def sections_lines(b: dict) -> list[str]:
    out = []
    for mode, m in b["modes"].items():
        coarse, fine = m["runs"][10.0], m["runs"][1.0]
        out.append(f"- demo cruise, `{mode}`: 10 m sections {coarse['seconds']:.1f} s ({coarse['section_stages']} section "
                   f"stages), 1 m sections {fine['seconds']:.1f} s ({fine['section_stages']}): {m['ratio']:.2f}x (target "
                   f"<= 1.5x), {1000 * m['per_section_stage_s']:.0f} ms per extra section stage (target <= 50 ms); "
                   f"reruns {coarse['rerun_s']:.1f} s and {fine['rerun_s']:.1f} s (target <= 3 s)")
    return out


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
        scenario, picker = key
        lines.append(f"- thickness, {scenario} scenario, {picker}: within ±3 mm {100 * s['within_3mm']:.1f} % of "
                     f"{s['crust_pings']} crust pings, MAE {s['mae_mm']:.2f} mm, median |error| {s['median_abs_error_mm']:.2f} mm, detection "
                     f"{100 * s['detection']:.1f} %, false thickness {100 * s['false_thickness_non_crust']:.2f} %, "
                     f"{s['pings_per_s']:.0f} pings/s")
    c = a["csd"]
    lines.append(f"- CSD kernel {c['kernel_pings_per_s']:,.0f} pings/s vs scipy.fft window peer "
                 f"{c['peer_pings_per_s']:,.0f} pings/s: {c['ratio']:.1f}x")
    e = bench_e2e.main(["--repeats", "3", "--scaling", str(10 / 60), "0.25", "0.5"])      # 10, 15, 30 and 60 minutes
    e["warm"] = bench_warm.main(["--minutes", "15", "60", "--repeats", "3"])   # the same dives, in one process
    lines += ["", "## End to end (issues #9, #18), medians of 3 runs", ""] + e2e_lines(e)
    lines += ["", "## Ingest hardening (issue #15), medians of 3 interleaved runs", ""] + bench_ingest.lines(
        bench_ingest.main(["--repeats", "3"]))
    s = bench_sections.main(["--repeats", "3"])
    lines += ["", "## Fixed costs (issue #18)", ""] + sections_lines(s)
    profile = bench_profile.main(["--minutes", "10"])
    peer = peer_acoustic.main(["--minutes", "10", "--decimate", "8", "--repeats", "3"])
    chain = reference_chain.main(["--minutes", "10", "--decimate", "8"])
    lines += [""] + bench_targets.section(e, s, profile, peer, chain, [
        "python -m benchmarks (make bench): bench_e2e --repeats 3 --scaling 0.1667 0.25 0.5; bench_warm --minutes 15 60 "
        "--repeats 3; bench_sections --repeats 3; "
        "bench_profile --minutes 10; peer_acoustic --minutes 10 --decimate 8 --repeats 3; reference_chain --minutes 10 "
        "--decimate 8"], f"Load average {os.getloadavg()[0]:.1f} at the end.")
    lines += ["", "## Block estimate against truth (issue #19)", ""] + eval_block.main(["--seeds", "10"])["lines"]
    results = Path(__file__).with_name("RESULTS.md")
    kept = bench_targets.history(results.read_text()) if results.exists() else ""     # earlier sessions' tables
    results.write_text("\n".join(lines) + "\n" + ("\n" + kept if kept else ""))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
