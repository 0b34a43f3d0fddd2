"""Every target of issue #18 in one table (target, measured, met or missed, what bounds it), from the outputs
of bench_e2e, bench_warm, bench_sections, bench_profile, peer_acoustic and reference_chain, and the profile's
table.

    python -m benchmarks.bench_targets [--minutes 60] [--repeats 1] [--no-sections]

runs those parts (the sizes below; ``make bench`` runs them at its own) and writes the section "Issue #18
targets" of benchmarks/RESULTS.md in place. Wall times depend on the machine's load, which is recorded with
them; CPU seconds (user + system of the process tree) hardly do, and CPU / cores bounds the wall time from
below on an idle machine.
"""
from __future__ import annotations

import argparse
import datetime
import os
import re
from pathlib import Path

import numpy as np

HEADING = "## Issue #18 targets"


def _verdict(ok: bool | None) -> str:
    return "not measured" if ok is None else ("met" if ok else "**missed**")


def _runs(m: dict) -> tuple[dict, dict]:
    runs = m["runs"]
    return runs.get(10.0, runs.get("10.0")), runs.get(1.0, runs.get("1.0"))


def loglog_slope(runs: list[dict], key: str, lo: float = 15.0, hi: float = 60.0) -> float | None:
    """The log-log slope of ``key`` against the runs' dive minutes within [lo, hi] (None with fewer than two)."""
    inside = [r for r in runs if lo - 1e-9 <= r["minutes"] <= hi + 1e-9]
    if len(inside) < 2:
        return None
    return float(np.polyfit(np.log([r["minutes"] for r in inside]), np.log([r[key] for r in inside]), 1)[0])


def rows(e: dict, s: dict | None, a: dict, r: dict, cores: int) -> list[tuple[str, str, bool | None, str]]:
    """(target, measured, met, what bounds it) per target of the issue."""
    p, o, pe, sc = e["process"], e["overhead"], e.get("peers"), e["scaling"]["runs"]
    st = p["stage_seconds"]
    out = [("one full-rate dive-hour end to end ≤ 40 s (≥ 90× real time)",
            f"{e['minutes']:g}-minute dive: {p['seconds']:.1f} s wall ({p['realtime_factor']:.0f}× real time), "
            f"{p['cpu_s']:.0f} s CPU", e["minutes"] >= 60 and p["seconds"] <= 40,
            f"CPU / {cores} cores = {p['cpu_s'] / cores:.0f} s, the wall time of an idle machine at best; the "
            f"sections' own time: visual {st['visual']:.0f} s, acoustic {st['acoustic']:.0f} s, fusion "
            f"{st['fusion']:.0f} s (see the profile)"),
           ("… and ≤ 4× the read floor", f"floor {p['floor_seconds']:.1f} s; end to end {p['vs_floor']:.1f}× it",
            p["vs_floor"] <= 4, "the sections' compute and their result writes, not reads (profile)")]
    ten = next((x for x in sc if abs(x["minutes"] - 10) < 1e-6), None)
    out.append(("a 10-minute full-rate dive ≤ 10 s",
                "not run" if ten is None else f"{ten['seconds']:.1f} s wall, {ten['cpu_s']:.1f} s CPU",
                None if ten is None else ten["seconds"] <= 10,
                "" if ten is None else f"CPU / {cores} cores = {ten['cpu_s'] / cores:.1f} s; it runs on threads of the "
                f"CLI's process (a local cluster would cost {o.get('per_run_cluster_cpu_s', o['per_run_cpu_s']):.0f} s "
                f"CPU more)"))
    out.append(("a rerun on a finished cruise ≤ 3 s", f"{p['rerun_seconds']:.1f} s wall, {p['rerun_cpu_s']:.1f} s CPU",
                p["rerun_cpu_s"] <= 3 and p["rerun_seconds"] <= 3,
                "the CLI's imports (typer, numpy, zarr) and reading the records; no science, dask or xarray is "
                "imported"))
    if s is not None:
        for mode, m in s["modes"].items():
            coarse, fine = _runs(m)
            out.append((f"fixed cost per section and stage ≤ 50 ms: demo cruise at 1 m within 1.5× of 10 m, `{mode}`",
                        f"{fine['section_stages']} vs {coarse['section_stages']} section stages: {m['cpu_ratio']:.2f}× "
                        f"CPU ({1000 * m['per_section_stage_cpu_s']:.0f} ms CPU per extra section stage), "
                        f"{m['ratio']:.2f}× wall ({1000 * m['per_section_stage_s']:.0f} ms)",
                        m["cpu_ratio"] <= 1.5 and m["per_section_stage_cpu_s"] <= 0.05,
                        "the extra stages' Python: records and keys (read again by the summary), the result groups' "
                        "files (1.6–2.3 ms CPU each), xarray; on threads it holds the GIL (fusion per batch and the "
                        "consolidation by crustflow since session 6)"))
    out.append(("fixed cost per run (server, cluster, kernels) ≤ 3 s",
                f"{o['stages']} nearly empty section stages: default mode {o['default_cpu_s']:.1f} s CPU / "
                f"{o['default_s']:.1f} s wall, `--sequential` {o['sequential_cpu_s']:.1f} s CPU / {o['sequential_s']:.1f} s:"
                f" the default mode {o['per_run_cpu_s']:.1f} s CPU" + (
                    f"; the local cluster (`--workers`) {o['per_run_cluster_cpu_s']:.1f} s CPU" if "cluster_cpu_s" in o
                    else "") + (
                    f"; `--prefect` (temporary server) {o['prefect_server_cpu_s']:.1f} s CPU more" if "prefect_cpu_s" in o
                    else f"; `--prefect` failed: {o['prefect_error']}" if "prefect_error" in o else ""),
                o["per_run_cpu_s"] <= 3,
                "a run goes on threads of the CLI's process; its own parts (`bench_profile --fixed-cost`): imports "
                "~2 s CPU, numba's first kernel ~0.5 s, the dive maps' read of every section's results, the "
                "consolidated metadata, and the sections' own cost per stage; the local cluster, started when asked "
                "for, is a nanny and a worker process per core, each importing the scientific stack"))
    wall_slope, cpu_slope = loglog_slope(sc, "seconds"), loglog_slope(sc, "cpu_s")
    sizes = ", ".join(f"{x['minutes']:g} min {x['seconds']:.0f} s ({x['cpu_s']:.0f} s CPU)" for x in sc)
    out.append(("scaling: log-log slope of wall time against dive length 0.9–1.1 between 15 and 60 minutes",
                "not run" if wall_slope is None else f"{sizes}: slope {wall_slope:.2f} wall, {cpu_slope:.2f} CPU",
                None if wall_slope is None else 0.9 <= wall_slope <= 1.1,
                "" if wall_slope is None else "the fixed cost per run flattens it below 1" if wall_slope < 0.9
                else f"the machine's load changed between the runs (wall); the CPU slope is {cpu_slope:.2f}"))
    warm = e.get("warm")
    if warm is not None:            # bench_warm: the same dives processed by one process that outlives its runs
        wslope = loglog_slope(warm["runs"], "seconds")
        wsizes = ", ".join(f"{x['minutes']:g} min {x['seconds']:.1f} s ({x['cpu_s']:.1f} s CPU)" for x in warm["runs"])
        out.append(("… the same slope in a process that outlives its runs (`watch`; `bench_warm`)",
                    "not run" if wslope is None else f"{wsizes}: slope {wslope:.2f} wall, "
                    f"{loglog_slope(warm['runs'], 'cpu_s'):.2f} CPU", None if wslope is None else 0.9 <= wslope <= 1.1,
                    "imports, kernels and the model are paid once by the process (its warm-up, "
                    f"{warm['warm_up_s']:.0f} s); what is left per run is planning, the dive's maps and the summary"))
    w = e.get("workers")
    out.append(("1 → 2 workers ≥ 85 % efficient", "not run" if w is None else
                f"1 worker {w['one_s']:.0f} s, {w['cores']} workers {w['all_s']:.0f} s: {100 * w['efficiency']:.0f} %",
                None if w is None else w["efficiency"] >= 0.85,
                f"load average {e['process']['load'][0]:.1f} on {cores} cores: a second worker finds no idle core"))
    out.append(("peak memory per worker < 1 GiB at full rate", f"{p['peak_rss_mib_per_worker']:.0f} MiB",
                p["peak_rss_mib_per_worker"] < 1024, ""))
    out.append(("cell features ≥ 30× a pandas groupby",
                "not run" if pe is None else f"{pe['features_vs_pandas']:.0f}× on {pe['points']:,} points",
                None if pe is None else pe["features_vs_pandas"] >= 30,
                "a wall-time ratio: the numba kernel's threads compete with the machine's load, the pandas peer's "
                "single thread less"))
    out.append(("whole acoustic stage ≥ 10× a plain scipy/numpy implementation (`peer_acoustic`)",
                f"{a['ratio']:.1f}× CPU ({a['stage_cpu_s']:.1f} vs {a['peer_cpu_s']:.1f} s), {a['wall_ratio']:.1f}× wall, "
                f"{a['pings']:,} pings; the same thickness on {100 * a['within_0_1mm']:.1f} % of the pings both measure "
                f"(within 0.1 mm), same detection {100 * a['same_detection']:.1f} %", a["ratio"] >= 10,
                "reading the pings (zstd of the ping files, and joining a frame's files) is a quarter of the stage's "
                "CPU and the peer pays it too; the rest is spread over a dozen kernels (first echo and CSD the largest)"))
    c, ref = r["crustflow"], r["reference"]
    out.append(("the whole chain against a plain sequential numpy/pandas/scikit-learn script (`reference_chain`)",
                f"script {r['cpu_ratio']:.2f}× the CPU of `crustflow process --sequential` ({r['reference_cpu_s']:.1f} vs "
                f"{r['crustflow_cpu_s']:.1f} s); cover {c['cover_pct_mean']:.2f} vs {ref['cover_pct_mean']:.2f} %, thickness "
                f"{c['thickness_mm_mean']:.2f} vs {ref['thickness_mm_mean']:.2f} mm, {c['total_t']:.3f} vs {ref['total_t']:.3f} t",
                None, "crustflow also writes every result, records and the summary's uncertainty (bootstrap, "
                "variogram), which the script does not; no target ratio was set"))
    return out


def table(e: dict, s: dict | None, a: dict, r: dict, cores: int) -> list[str]:
    lines = ["| target | measured | verdict | what bounds it |", "| --- | --- | --- | --- |"]
    for target, measured, ok, bound in rows(e, s, a, r, cores):
        cells = (text.replace("|", "/") for text in (target, measured, _verdict(ok), bound))   # a cell holds no pipe
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def section(e: dict, s: dict | None, profile: dict, a: dict, r: dict, commands: list[str], note: str = "") -> list[str]:
    """The markdown section: when, load, commands, the table, the profile."""
    from .bench_profile import lines as profile_lines

    cores = os.cpu_count() or 1
    out = [HEADING, "", f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, {cores} cores. " + note, "",
           "Commands (each under `nice -n 10`):", "", *[f"- `{c}`" for c in commands], "", *table(e, s, a, r, cores), "",
           "**The profile that guided the work**", "", *profile_lines(profile, profile["what"])]   # no ###: see history
    return out


HISTORY = "## Earlier measurements, by session"


def history(text: str) -> str:
    """The hand-written measurements of earlier sessions in a RESULTS.md: its ``### `` subsections after the
    "Issue #18 targets" table, under the heading ``HISTORY`` ("" when there are none)."""
    start = text.find(HEADING)
    if start < 0:
        return ""
    found = re.search(r"^### ", text[start:], re.M)
    if found is None:
        return ""
    kept = text[start + found.start():].rstrip("\n") + "\n"
    return kept if kept.startswith(HISTORY) else f"{HISTORY}\n\n{kept}"


def replace_section(results: Path, lines: list[str]) -> None:
    """RESULTS.md with its "Issue #18 targets" table (up to the next ``## `` or ``### ``: the earlier sessions'
    subsections stay) replaced or appended."""
    text = results.read_text() if results.exists() else "# Benchmark results\n"
    new = "\n".join(lines) + "\n"
    pattern = re.compile(rf"^{re.escape(HEADING)}\n.*?(?=^#{{2,3}} |\Z)", re.S | re.M)
    text = pattern.sub(lambda _: new + "\n", text) if pattern.search(text) else text.rstrip("\n") + "\n\n" + new
    results.write_text(text)


def main(argv=None) -> dict:
    from . import bench_e2e, bench_profile, bench_sections, bench_warm, peer_acoustic, reference_chain

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=60.0, help="the main dive of bench_e2e")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--sections", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    parser.add_argument("--model", type=Path, default=None)
    args = parser.parse_args(argv)
    model = ["--model", str(args.model)] if args.model else []
    work = ["--work", str(args.work)]
    commands = [f"python -m benchmarks.bench_profile --minutes 10 {' '.join(work + model)}",
                f"python -m benchmarks.peer_acoustic --minutes 10 --decimate 8 {' '.join(work)}",
                f"python -m benchmarks.reference_chain --minutes 10 --decimate 8 {' '.join(work + model)}",
                f"python -m benchmarks.bench_e2e --minutes {args.minutes:g} --repeats {args.repeats} --scaling "
                f"{10 / args.minutes} {15 / args.minutes} {' '.join(work + model)}"]
    profile = bench_profile.main(commands[0].split()[3:])
    a = peer_acoustic.main(commands[1].split()[3:])
    r = reference_chain.main(commands[2].split()[3:])
    e = bench_e2e.main(commands[3].split()[3:])
    commands.append(f"python -m benchmarks.bench_warm --minutes 15 {args.minutes:g} --repeats {args.repeats} "
                    f"{' '.join(work)}")
    e["warm"] = bench_warm.main(commands[-1].split()[3:])
    s = None
    if args.sections:
        commands.append(f"python -m benchmarks.bench_sections --repeats {args.repeats} {' '.join(work + model)}")
        s = bench_sections.main(commands[-1].split()[3:])
    lines = section(e, s, profile, a, r, commands, f"Load average {os.getloadavg()[0]:.1f} at the end.")
    replace_section(Path(__file__).with_name("RESULTS.md"), lines)
    print("\n".join(lines))
    return {"e2e": e, "sections": s, "profile": profile, "peer": a, "reference": r}


if __name__ == "__main__":
    main()
