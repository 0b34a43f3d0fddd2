"""The profile that guided issue #18: `crustflow process --sequential`'s calls under cProfile, one profile per
stage (the sections' ``run`` of visual, acoustic and fusion, then the dives' maps and the summary), so that the
top costs of each stage are its own.

    python -m benchmarks.bench_profile [--minutes 10] [--decimate 1] [--top 12] [--work benchmarks/work]
    python -m benchmarks.bench_profile --minutes 10 --steps-only      # CPU of each step of the acoustic frame
    python -m benchmarks.bench_profile --variogram-import             # what the summary's variogram fit imports
    python -m benchmarks.bench_profile --fixed-cost --store S [--threads]   # a run's parts (benchmarks.fixed_split)

CPU seconds (``time.process_time``) are given next to wall seconds: on a shared machine the wall time depends
on the load, the CPU time hardly. cProfile adds its own overhead (~1.5-2x on Python-heavy code, little on
numba and C); its shares, not its absolute seconds, are what the profile says.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

from .runs import ingested, reset

# where a function's own time goes, by the file it is defined in (first match wins)
BUCKETS = (("numba (loading or compiling kernels)", ("/numba/", "/llvmlite/")),
           ("zarr / numcodecs (store IO, codecs)", ("/zarr/", "/numcodecs/")),
           ("xarray", ("/xarray/",)), ("pandas", ("/pandas/",)), ("scipy", ("/scipy/",)),
           ("scikit-image", ("/skimage/",)), ("scikit-learn", ("/sklearn/",)), ("numpy", ("/numpy/",)),
           ("crustflow (numba kernels and numpy calls inside)", ("/crustflow/",)),
           ("file system, json, threads (builtins)", ("{built-in", "~")))


def _bucket(filename: str, function: str) -> str:
    if "_thread.lock" in function:           # cProfile sees the main thread only: zarr decodes in its IO thread
        return "zarr's IO thread (CPU while the main thread waits on it)"
    for name, marks in BUCKETS:
        if any(m in filename for m in marks):
            return name
    return "other Python"


def summarise(profile: cProfile.Profile, top: int) -> dict:
    """Own time per library bucket, and the crustflow functions with the largest cumulative time."""
    stats = pstats.Stats(profile)
    buckets: dict[str, float] = {}
    rows, own_rows = [], []
    for (filename, line, name), (_, calls, own, cumulative, _) in stats.stats.items():
        buckets[_bucket(filename, name)] = buckets.get(_bucket(filename, name), 0.0) + own
        own_rows.append({"function": f"{_short(filename)}:{line}:{name}", "calls": calls, "own_s": own})
        if "/crustflow/" in filename:
            where = filename.split("/crustflow/")[-1]
            rows.append({"function": f"{where}:{name}", "calls": calls, "cumulative_s": cumulative, "own_s": own})
    rows.sort(key=lambda r: -r["cumulative_s"])
    own_rows.sort(key=lambda r: -r["own_s"])
    return {"buckets": dict(sorted(buckets.items(), key=lambda kv: -kv[1])), "top": rows[:top],
            "top_own": own_rows[:top]}


def _short(filename: str) -> str:
    return filename.split("site-packages/")[-1].split("/crustflow/")[-1]


class StageProfiles:
    """Wraps each stage's ``run`` (and the maps and summary writers) in a profiler of its own."""

    def __init__(self) -> None:
        self.profiles: dict[str, cProfile.Profile] = {}
        self.cpu: dict[str, float] = {}
        self.wall: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name: str, fn):
        def profiled(*args, **kwargs):
            profile = self.profiles.setdefault(name, cProfile.Profile(time.process_time))    # CPU, not wall
            c0, w0 = time.process_time(), time.perf_counter()
            try:
                return profile.runcall(fn, *args, **kwargs)
            finally:
                self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
                self.wall[name] = self.wall.get(name, 0.0) + time.perf_counter() - w0
                self.calls[name] = self.calls.get(name, 0) + 1
        return profiled


def profile_process(store_path: Path, top: int = 12) -> dict:
    """Process the store from scratch in this process, as ``--sequential`` does, one profile per stage."""
    from crustflow import pipeline
    from crustflow.products import summary
    from crustflow.stages import fusion
    from crustflow.store import CruiseStore

    reset(store_path)
    profiles = StageProfiles()
    runners = {stage: profiles.wrap(stage, pipeline.RUNNERS[stage]) for stage in pipeline.STAGES}
    originals = (dict(pipeline.RUNNERS), fusion.write_dive_maps, summary.summarise_store)
    pipeline.RUNNERS.update(runners)
    fusion.write_dive_maps = profiles.wrap("maps", originals[1])     # pipeline imports it when the maps are due
    summary.summarise_store = profiles.wrap("summary", originals[2])
    try:
        c0, w0 = time.process_time(), time.perf_counter()
        result = summary.process_cruise(CruiseStore(store_path), model="quick")
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        pipeline.RUNNERS.update(originals[0])
        fusion.write_dive_maps, summary.summarise_store = originals[1], originals[2]
    stages = {name: {"calls": profiles.calls[name], "cpu_s": profiles.cpu[name], "wall_s": profiles.wall[name],
                     **summarise(p, top)} for name, p in profiles.profiles.items()}
    inside = sum(s["cpu_s"] for s in stages.values())
    return {"cpu_s": cpu, "wall_s": wall, "outside_stages_cpu_s": cpu - inside, "counts": result["counts"],
            "stages": stages, "load": os.getloadavg()}


def terrain_reads(store_path: Path, repeats: int = 3) -> dict:
    """The acoustic stage's terrain read of every frame (points within the section margin), all the points'
    variables then x, y, z (before #18's change) against x, y, z only, interleaved in one process: CPU seconds
    (medians), and whether both give the same arrays."""
    import numpy as np

    from crustflow.stages.acoustic import frame_table
    from crustflow.store import CruiseStore

    store = CruiseStore(store_path)
    dive, c = store.dives()[0], store.config()
    frames = frame_table(store, dive, c)
    ranges = [(f0 - c.section_margin_s, f1 + c.section_margin_s) for f0, f1 in zip(frames.t_start, frames.t_end)]
    reads = {"all_then_xyz": lambda a, b: store.points(dive, a, b)[["x", "y", "z"]].load(),
             "xyz_only": lambda a, b: store.points(dive, a, b, ["x", "y", "z"]).load()}
    cpu: dict[str, list[float]] = {k: [] for k in reads}
    same = True
    for _ in range(repeats):
        got = {}
        for name, read in reads.items():
            c0 = time.process_time()
            got[name] = [read(a, b) for a, b in ranges]
            cpu[name].append(time.process_time() - c0)
        same &= all(np.array_equal(x[k].values, y[k].values) for x, y in zip(*got.values()) for k in "xyz")
    return {"frames": len(ranges), "identical": bool(same), **{f"{k}_cpu_s": float(np.median(v)) for k, v in cpu.items()}}


def frame_steps(store_path: Path, truth_dir: Path | None = None) -> dict:
    """CPU seconds of each step of the acoustic frame's compute (``crustflow.acoustic.thickness``, stacked picker)
    summed over the dive's frames, the frames read first (not timed), the kernels warm; footprint classes from
    the simulator's truth (``truth_dir``) or all crust."""
    import numpy as np

    from crustflow.acoustic import thickness as th
    from crustflow.io.pings import default_pulse
    from crustflow.stages.acoustic import dive_pose, frame_table, range_terrain
    from crustflow.store import CruiseStore

    store = CruiseStore(store_path)
    dive, c = store.dives()[0], store.config()
    pose = dive_pose(store, dive)
    if truth_dir is not None:
        from crustflow.simulate.truth import truth_classifier
        classify = truth_classifier(truth_dir, dive)
    else:
        classify = lambda x, y: np.zeros(len(x), np.int8)                                     # noqa: E731
    frames = []
    for f0, f1 in zip(frame_table(store, dive, c).t_start, frame_table(store, dive, c).t_end):
        p, part = store.pings(dive, f0, f1).load(), store.ping_part(dive, f0)
        fs = float(part.attrs["sample_rate_hz"])
        pulse = part["pulse"].values if "pulse" in part else default_pulse(fs, float(part.attrs["pulse_frequency_hz"]),
                                                                          c.pulse_length_s)
        frames.append((p.amplitude.values, p.time.values, p.gimbal_roll.values, p.gimbal_pitch.values, pulse, fs,
                       float(part.attrs["record_delay_s"]), range_terrain(store, dive, f0, f1, c)))
    cpu: dict[str, float] = {}

    def step(name, fn, *args, **kwargs):
        c0 = time.process_time()
        out = fn(*args, **kwargs)
        cpu[name] = cpu.get(name, 0.0) + time.process_time() - c0
        return out

    def frame(amplitude, t, roll, pitch, pulse, fs, delay, terrain):
        e = step("1 band filter (first echo, despike, CSD)", th.band_filter, amplitude, pulse, fs, c)
        r = step("2 signal region (3x3 median, Otsu, closing, peaks)", th.signal_region, e, ~(e.dropped | e.empty), fs,
                 delay, c)
        feet = step("3 footprints", th.ping_footprints, r, t, roll, pitch, pose, terrain, c)
        at = np.isfinite(feet["hit"][:, 0])
        classes = np.full(len(t), -1, np.int8)
        classes[at] = classify(feet["hit"][at, 0], feet["hit"][at, 1])
        prof = step("4 depth profiles (5x1 median)", th.depth_profiles, e, r, feet["echo"], c)
        spatial, cols, trace = step("5 spatial frame", th.spatial_frame, feet["hit"], feet["echo"], prof, c, corrected=False)
        picks = step("6 interface (picking.py)", th.interface, spatial, cols, trace, classes, prof,
                     feet["echo"] & (classes >= 0), "stacked", c)
        return step("7 ping table", th.ping_table, t, e, r, feet, classes, picks, "stacked", c)

    frame(*frames[0])                                                                          # kernels loaded
    cpu.clear()
    pings = [frame(*f) for f in frames]
    thickness = np.concatenate([p.thickness_mm.values for p in pings])
    return {"frames": len(frames), "pings": len(thickness), "steps_cpu_s": cpu, "total_cpu_s": sum(cpu.values()),
            "with_thickness": int(np.isfinite(thickness).sum()), "thickness_mm_mean": float(np.nanmean(thickness))}


# in a fresh process, after the summary's own imports: correlation_length on a series too short to fit, then
# twice on 1 m window averages along two transects of 600 and 400 m (the first fit pays any import)
_VARIOGRAM = """
import json, sys, time
import numpy as np
import crustflow.products.summary
from crustflow.fusion.bootstrap import correlation_length
rng = np.random.default_rng(0)
s = [np.arange(6000) * 0.1, np.arange(4000) * 0.1]
v = [np.convolve(rng.normal(0, 1, len(x) + 9), np.ones(10) / 10, 'valid')[:len(x)] for x in s]
out = {}
for name, args in (('too_short', ([s[0][:2]], [v[0][:2]])), ('first_fit', (s, v)), ('second_fit', (s, v))):
    c = time.process_time()
    fitted = correlation_length(*args, step_m=0.1)['fitted']
    out[name] = {'cpu_s': time.process_time() - c, 'fitted': fitted, 'gstools_imported': 'gstools' in sys.modules}
print(json.dumps(out))
"""


def variogram_import(repeats: int = 2) -> list[dict]:
    """CPU seconds of the summary's variogram fit (``correlation_length``) in fresh processes: whether a call
    imports gstools, and what the first fit costs against the second (the difference is the import)."""
    return [json.loads(subprocess.run([sys.executable, "-c", _VARIOGRAM], capture_output=True, text=True,
                                      check=True).stdout) for _ in range(repeats)]


def lines(p: dict, what: str) -> list[str]:
    """Markdown of a profile: one table row per stage, its own-time buckets and its top crustflow functions."""
    out = [f"Profile of {what}: {p['cpu_s']:.1f} s CPU, {p['wall_s']:.1f} s wall under cProfile, load average "
           f"{p['load'][0]:.1f}; outside the stages (records, keys, planning) {p['outside_stages_cpu_s']:.1f} s CPU.", "",
           *([f"The terrain read of the acoustic stage ({p['terrain_reads']['frames']} frames, interleaved, medians of 3): "
              f"every variable of the points then x, y, z {p['terrain_reads']['all_then_xyz_cpu_s']:.2f} s CPU, x, y, z "
              f"only {p['terrain_reads']['xyz_only_cpu_s']:.2f} s CPU; the same arrays: {p['terrain_reads']['identical']}.",
              ""] if "terrain_reads" in p else []),
           "| stage | calls | CPU s | own time by library | top crustflow functions (cumulative CPU s) | "
           "top functions by own CPU s |", "| --- | --- | --- | --- | --- | --- |"]
    for name, s in p["stages"].items():
        total = sum(s["buckets"].values()) or 1.0
        buckets = "; ".join(f"{k} {100 * v / total:.0f} %" for k, v in list(s["buckets"].items())[:4])
        tops = "; ".join(f"`{r['function']}` {r['cumulative_s']:.2f}" for r in s["top"][1:7])
        own = "; ".join(f"`{r['function']}` {r['own_s']:.2f}" for r in s["top_own"][:5])
        out.append(f"| {name} | {s['calls']} | {s['cpu_s']:.1f} | {buckets} | {tops} | {own} |")
    return out


def main(argv=None) -> dict:
    from .bench_e2e import dive

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--decimate", type=int, default=1, help="1 = full rate")
    parser.add_argument("--top", type=int, default=12)
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    parser.add_argument("--model", type=Path, default=None, help="a model folder to use (default: fit a quick one)")
    parser.add_argument("--store", type=Path, default=None, help="profile this store (model 'quick') instead")
    parser.add_argument("--steps-only", action="store_true", help="only the CPU of each step of the acoustic frame")
    parser.add_argument("--variogram-import", action="store_true", help="only the summary's variogram fit and imports")
    parser.add_argument("--fixed-cost", action="store_true",
                        help="a run of --store from scratch split into its parts, without a profiler (fixed_split)")
    parser.add_argument("--threads", action="store_true", help="with --fixed-cost: the default mode, not --sequential")
    args = parser.parse_args(argv)
    if args.fixed_cost:
        from .fixed_split import fixed_cost_split
        from .fixed_split import lines as split_lines

        out = fixed_cost_split(args.store.resolve(), sequential=not args.threads)
        print("\n".join(split_lines(out)))
        print(json.dumps(out, indent=1, default=float))
        return out
    if args.variogram_import:
        out = variogram_import()
        print(json.dumps(out, indent=1))
        return {"variogram_import": out}
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    if args.store is None:
        folder = dive(work, args.minutes, args.decimate)
        store = work / f"profile-{args.minutes:g}min-d{args.decimate}.zarr"
        if not (store / "models" / "quick").exists():
            store, _ = ingested(work, folder, store.name, args.model)
    else:
        store = args.store
    if args.steps_only:
        truth = folder.parent / f"{folder.name}-truth" if args.store is None else None
        out = frame_steps(store, truth)
        print("\n".join(f"| {k} | {v:.2f} |" for k, v in out["steps_cpu_s"].items()))
        print(json.dumps(out, indent=1, default=float))
        return out
    out = profile_process(store, args.top)
    out["terrain_reads"] = terrain_reads(store)
    out["what"] = f"`crustflow process --sequential`, {args.minutes:g}-minute dive, decimate {args.decimate}"
    print("\n".join(lines(out, out["what"])))
    print(json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
