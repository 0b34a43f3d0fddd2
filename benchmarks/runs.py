"""What the benchmarks share: running the CLI in a subprocess and timing it, a fresh store with a model."""
from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from crustflow.store import layout


def median(values) -> float:
    return float(np.median(values))


def timed(args: list[str], env: dict | None = None) -> float:
    started = time.perf_counter()
    done = subprocess.run(args, capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(f"{' '.join(map(str, args))} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return time.perf_counter() - started


def children_cpu() -> float:
    """User + system CPU seconds of this process's finished children (and theirs, when they waited for them)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed_cpu(args: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the subprocess tree): the CPU time hardly depends on the machine's load."""
    before = children_cpu()
    wall = timed(args, env)
    return wall, children_cpu() - before


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "crustflow.cli", *map(str, args)]


def cli_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
    env.update(PREFECT_SERVER_ANALYTICS_ENABLED="false", PREFECT_LOGGING_LEVEL="WARNING")
    return env


def ingested(work: Path, folder: Path, name: str, model_from: Path | None = None) -> tuple[Path, float]:
    """A fresh store of ``folder`` (seconds to ingest it), with a quick model."""
    from crustflow.store import CruiseStore
    from tests.builders import quick_model

    store = work / name
    shutil.rmtree(store, ignore_errors=True)
    seconds = timed(cli("ingest", folder, "--store", store))
    if model_from is None:
        quick_model(CruiseStore(store), CruiseStore(store).dives()[0], "quick", n=3000)
    else:
        shutil.copytree(model_from, layout.model(store, "quick"))
    return store, seconds


def reset(store: Path) -> None:
    for sub in (layout.RECORDS, layout.RESULTS):
        shutil.rmtree(store / sub, ignore_errors=True)
