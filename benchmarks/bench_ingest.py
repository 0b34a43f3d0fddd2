"""What ingest's hardening costs (issue #15: within 10 % of ingest time): one simulated full-rate dive ingested
into a fresh store, as `crustflow ingest` does it (a fresh Python process each time), with the plausibility
checks as shipped and with them switched off (``check_probe``, ``check_in_nav_time``, ``check_near_track``,
``check_same_crs`` replaced by no-ops), the two interleaved; and a plain copy of the same files.

    python -m benchmarks.bench_ingest [--minutes 10] [--repeats 3] [--decimate 1] [--work benchmarks/work]

Every figure is the median of ``--repeats`` runs; the ratios are of figures measured in this run. What is not
switched off is measured with it in both: regular-file checks (one ``lstat``), hashing bounded by the size,
duplicate lookups, the nav-row speed check inside the reader.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from .bench_e2e import _folder_bytes, copy_seconds, dive
from .runs import median

CHECKS = {"crustflow.stages.ingest_parts": ("check_probe", "check_in_nav_time", "check_near_track"),
          "crustflow.stages.ingest": ("check_same_crs",)}


def _ingest_once(folder: str, store: str, checks: bool) -> None:
    """One ingest in this process (the child of :func:`ingest_seconds`), the checks switched off unless ``checks``."""
    import importlib

    if not checks:
        for module, names in CHECKS.items():
            loaded = importlib.import_module(module)
            for name in names:
                setattr(loaded, name, lambda *a, **k: None)
    from crustflow.stages.ingest import ingest

    [report] = ingest(folder, store, settle_s=0.0)
    if report.quarantined or report.pending:
        raise SystemExit(f"ingest of the benchmark dive was not clean: {report.quarantined or report.pending}")


def ingest_seconds(folder: Path, store: Path, checks: bool) -> float:
    shutil.rmtree(store, ignore_errors=True)
    code = f"from benchmarks.bench_ingest import _ingest_once; _ingest_once({str(folder)!r}, {str(store)!r}, {checks})"
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode:
        raise RuntimeError(f"ingest failed:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}")
    shutil.rmtree(store, ignore_errors=True)
    return seconds


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0, help="dive length at full rate")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--decimate", type=int, default=1, help="1 = full rate")
    parser.add_argument("--work", type=Path, default=Path("benchmarks/work"))
    args = parser.parse_args(argv)
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    folder = dive(work, args.minutes, args.decimate)
    raw = _folder_bytes(folder)
    with_checks, without = [], []
    for _ in range(args.repeats):                       # interleaved: a load that changes affects both alike
        with_checks.append(ingest_seconds(folder, work / "ingest-checked.zarr", True))
        without.append(ingest_seconds(folder, work / "ingest-unchecked.zarr", False))
    copy = copy_seconds(folder, work, args.repeats)
    checked_s, unchecked_s = median(with_checks), median(without)
    out = {"minutes": args.minutes, "bytes": raw, "repeats": args.repeats, "checked_s": checked_s,
           "unchecked_s": unchecked_s, "checks_ratio": checked_s / unchecked_s, "copy_s": copy,
           "vs_copy": checked_s / copy, "runs": {"checked": with_checks, "unchecked": without}}
    print(json.dumps(out, indent=1))
    return out


def lines(b: dict) -> list[str]:
    return [f"- ingest of a {b['minutes']:g}-minute full-rate dive ({b['bytes'] / 1e9:.2f} GB): {b['checked_s']:.1f} s "
            f"with the plausibility checks, {b['unchecked_s']:.1f} s without: {b['checks_ratio']:.3f}x (target <= 1.10); "
            f"a plain copy {b['copy_s']:.1f} s, ingest {b['vs_copy']:.1f}x the copy"]


if __name__ == "__main__":
    main()
