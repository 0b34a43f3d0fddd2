"""The flows with real components on loopback: a dask scheduler and workers started here, a worker and
`crustflow process` killed mid-run, the session's Prefect server (tests/processes.py) running the flow and
serving the ingest."""
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from crustflow.stages.fusion import dive_results
from crustflow.stages.ingest import ingest
from crustflow.store import layout
from tests.builders import T0, age, build_cruise, dive_start, make_pings
from tests.conftest import fresh_store
from tests.processes import REPO, clean_env, cli, stop, wait_for

pytestmark = pytest.mark.timeout(900)


def _done_records(store) -> list[Path]:
    return [p for p in layout.records(store.path).rglob("*.json") if json.loads(p.read_text())["status"] == "done"]


def _same_results(a, b) -> None:
    for dive in a.dives():
        cells_a, win_a = dive_results(a, dive)
        cells_b, win_b = dive_results(b, dive)
        oa, ob = np.lexsort((cells_a.iy.values, cells_a.ix.values)), np.lexsort((cells_b.iy.values, cells_b.ix.values))
        for name in ("class_code", "thickness_mm", "cover_pct", "mass_kg_m2"):
            assert np.array_equal(cells_a[name].values[oa], cells_b[name].values[ob], equal_nan=True), (dive, name)
        ta, tb = np.argsort(win_a.time.values), np.argsort(win_b.time.values)
        for name in ("ping_thickness_mm", "cover_pct", "mass_kg_m2"):
            assert np.array_equal(win_a[name].values[ta], win_b[name].values[tb], equal_nan=True), (dive, name)
    sa = json.loads(a.summary_path.read_text())
    sb = json.loads(b.summary_path.read_text())
    assert sa["mass_t"] == sb["mass_t"] and sa["transects"] == sb["transects"]


@pytest.fixture(scope="module")
def local_run(sim_cruise, sim_model, prefect_server_session, tmp_path_factory):
    """The reference: `crustflow process` as the Prefect flow (PREFECT_API_URL: the session's server) on the
    default local dask cluster, uninterrupted; the other runs here go without a server."""
    root = tmp_path_factory.mktemp("local")
    store, _ = fresh_store(sim_cruise, root, "local")
    run = subprocess.run(cli("process", "--store", store.path, "--model", sim_model),
                         env=clean_env(root, prefect_server_session.api_url), capture_output=True, text=True,
                         timeout=600, cwd=REPO)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 failed" in run.stdout and "0 already done" in run.stdout
    return store


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, workers: int, env: dict):
    """A `dask scheduler` and ``workers`` `dask worker` processes on loopback; yields (address, worker procs)."""
    from distributed import Client

    scheduler_file = tmp_path / "scheduler.json"
    dask = str(Path(sys.executable).with_name("dask"))
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(scheduler_file)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        wait_for(scheduler_file.exists, 60, "the scheduler file")
        address = json.loads(scheduler_file.read_text())["address"]
        worker_procs = [subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                          "--no-dashboard", "--name", f"w{i}"], env=env, cwd=REPO,
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
                        for i in range(workers)]
        procs += worker_procs
        with Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)
        yield address, worker_procs
    finally:        # each in its own process group, with whatever it started (a worker's temporary Prefect server)
        for proc in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


def test_a_real_scheduler_gives_the_local_results_even_when_a_worker_dies(sim_cruise, sim_model, local_run, tmp_path):
    env = clean_env(tmp_path)
    store, _ = fresh_store(sim_cruise, tmp_path, "remote")
    with dask_cluster(tmp_path, 3, env) as (address, workers):
        proc = subprocess.Popen(cli("process", "--store", store.path, "--model", sim_model, "--scheduler", address),
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
        wait_for(lambda: len(_done_records(store)) >= 2 or proc.poll() is not None, 300, "the first sections")
        os.killpg(workers[0].pid, signal.SIGKILL)            # a worker dies mid-run
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, out + err
        assert workers[0].wait(timeout=10) == -signal.SIGKILL
    _same_results(local_run, store)


def _session(sid: int) -> list:
    """The processes of session ``sid`` (the run started with ``start_new_session``)."""
    import psutil

    out = []
    for p in psutil.process_iter():
        try:
            if os.getsid(p.pid) == sid:
                out.append(p)
        except (ProcessLookupError, PermissionError):
            pass
    return out


def _with_env(name: str, value: str) -> list:
    """Every process whose environment has ``name=value``: what a test's run started, in its session or not (a
    process that left the session, or came up after the snapshot of the run's children)."""
    import psutil

    out = []
    for p in psutil.process_iter():
        try:
            if p.environ().get(name) == value:
                out.append(p)
        except (psutil.Error, OSError):
            pass
    return out


def _settled(store, quiet_s: float = 3.0, timeout_s: float = 60.0) -> list[Path]:
    """The done records once none has been added for ``quiet_s``."""
    deadline, last, since = time.monotonic() + timeout_s, None, time.monotonic()
    while time.monotonic() < deadline:
        now = sorted(_done_records(store))
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return now
        time.sleep(0.3)
    raise AssertionError(f"records still being written {timeout_s:g} s after the run was killed")


def test_a_killed_process_leaves_nothing_running_and_is_resumed_exactly(sim_cruise, sim_model, local_run, tmp_path):
    """`process --prefect` without a server (a temporary one for the run) killed with SIGKILL: its temporary
    Prefect server and its dask workers stop by themselves; a rerun computes exactly what was not done."""
    import psutil

    env = clean_env(tmp_path)
    store, _ = fresh_store(sim_cruise, tmp_path, "killed")
    proc = subprocess.Popen(cli("process", "--store", store.path, "--model", sim_model, "--prefect"), env=env,
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for(lambda: len(_done_records(store)) >= 4, 300, "four sections done", proc=proc)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert any("flows.server" in " ".join(c.cmdline()) for c in children), [c.cmdline() for c in children]
        proc.kill()                                          # the CLI alone: its children are on their own
        proc.wait(timeout=30)
        # every process of the run's session, also those started after the snapshot above (a worker that came up
        # late would otherwise write a record after done_before is counted)
        mine = [p for p in _with_env("PREFECT_HOME", env["PREFECT_HOME"]) if p.pid != os.getpid()]
        _, alive = psutil.wait_procs(_session(proc.pid) + children + mine, timeout=30)
        assert alive == [], f"left running after the CLI was killed: {[c.cmdline() for c in alive]}"
    finally:
        stop(proc, group=True)
    before = {p: json.loads(p.read_text()) for p in _settled(store)}
    done_before = len(before)
    n_sections = sum(store.sections(d).sizes["section"] for d in store.dives())
    assert 4 <= done_before < 3 * n_sections
    rerun = subprocess.run(cli("process", "--store", store.path, "--model", sim_model), env=env, cwd=REPO,
                           capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    computed = 3 * n_sections - done_before
    redone = {str(p.relative_to(store.path)): (rec["key"], rec["finished_at"], json.loads(p.read_text())["key"])
              for p, rec in before.items() if json.loads(p.read_text())["finished_at"] != rec["finished_at"]}
    said = [line for line in rerun.stdout.splitlines() if "computed," in line]
    assert f"{computed} computed, {done_before} already done, 0 failed" in rerun.stdout, (said, redone, done_before)
    _same_results(local_run, store)


def test_a_prefect_server_serves_the_ingest_deployment(prefect_api, tmp_path):
    env = clean_env(tmp_path, prefect_api.api_url)
    cruise = build_cruise(tmp_path / "incoming", cruise="W01", dives=("W01-D01",), complete=False)
    later = tmp_path / "tile_001.ply"                # a tile the ship copies later: held back until then
    (cruise / "W01-D01" / "points" / "tile_001.ply").rename(later)
    store_path = tmp_path / "W01.zarr"
    log = tmp_path / "watch.log"
    with open(log, "w") as out:
        watch = subprocess.Popen(cli("watch", cruise, "--store", store_path, "--every", "3s", "--no-process"),
                                 env=env, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        def manifest():
            try:
                return json.loads((store_path / layout.MANIFEST).read_text())
            except (OSError, ValueError):
                return None

        wait_for(lambda: (m := manifest()) and len(m["dives"].get("W01-D01", {}).get("files", {})) >= 7, 120,
                 "the first scheduled ingest", proc=watch, log=log)
        assert {d["name"] for d in prefect_api.deployments()} == {"watch-every", "process-on-demand"}
        dive = cruise / "W01-D01"
        from crustflow.io.writers import write_pings_nc

        write_pings_nc(dive / "pings" / "pings_009.nc", make_pings(T0 + 200, seed=9))
        # new data, not a copy of ingested times (an overlapping tile would be held as a duplicate of them)
        shutil.copyfile(later, dive / "points" / "tile_009.ply")
        age(cruise)
        files = wait_for(lambda: (m := manifest()) and {"pings/pings_009.nc", "points/tile_009.ply"}
                         <= set(m["dives"]["W01-D01"]["files"]) and m["dives"]["W01-D01"]["files"], 120,
                         "the new ping file and tile in the store", proc=watch, log=log)
        assert files["pings/pings_009.nc"]["n"] == 20 and files["points/tile_009.ply"]["n"] == 4000
        assert stop(watch) == 0, log.read_text()[-3000:]
    finally:
        stop(watch, group=True)


def test_ingest_hands_on_exactly_the_dives_it_made_ready(tmp_path):
    cruise = build_cruise(tmp_path / "in", cruise="R01", dives=("R01-D01", "R01-D02"), complete=False)
    first = ingest(cruise, tmp_path / "R01.zarr")[0]
    assert first.ready_dives() == []                                     # nothing complete yet
    (cruise / "R01-D01" / "COMPLETE").touch()
    second = ingest(cruise, tmp_path / "R01.zarr")[0]
    assert second.ready_dives() == ["R01-D01"] and second.completed == ["R01-D01"]
    assert ingest(cruise, tmp_path / "R01.zarr")[0].ready_dives() == []  # unchanged: not again
    from crustflow.io.writers import write_pings_nc

    write_pings_nc(cruise / "R01-D01" / "pings" / "pings_009.nc", make_pings(T0 + 100, seed=3))
    write_pings_nc(cruise / "R01-D02" / "pings" / "pings_009.nc", make_pings(dive_start(1) + 100, seed=4))
    age(cruise)
    later = ingest(cruise, tmp_path / "R01.zarr")[0]
    assert later.ready_dives() == ["R01-D01"]                            # new file on a complete dive only
    (cruise / "R01-D02" / "COMPLETE").touch()
    ingest(cruise, tmp_path / "R01.zarr")
    toml = (cruise / "cruise.toml").read_text()                       # a constant changed: every complete dive
    (cruise / "cruise.toml").write_text(toml.replace("[constants]", "[constants]\nmin_interface_snr = 7.0", 1))
    changed = ingest(cruise, tmp_path / "R01.zarr")[0]
    assert changed.constants_changed and changed.ready_dives() == ["R01-D01", "R01-D02"]
    from crustflow.stages.ingest_files import IngestReport      # a dive that cannot be processed is not handed on

    blocked = IngestReport(store="s", complete=["R01-D01", "R01-D02"], usable=["R01-D02"], constants_changed={"x": [1, 2]})
    assert blocked.ready_dives() == ["R01-D02"]


def test_a_store_in_use_fails_in_one_line_before_a_server_or_a_cluster_starts(tmp_path):
    from crustflow.store import CruiseStore, StoreLock
    from tests.builders import synthetic_model

    cruise = build_cruise(tmp_path / "in", cruise="E01", dives=("E01-D01",), seconds=60, points_per_tile=500,
                          ping_files=1)
    ingest(cruise, tmp_path / "E01.zarr")
    synthetic_model(CruiseStore(tmp_path / "E01.zarr").model_path("m1"), "m1")
    with StoreLock(tmp_path / "E01.zarr", what="process"):
        started = time.monotonic()
        out = subprocess.run(cli("process", "--store", tmp_path / "E01.zarr", "--prefect"), env=clean_env(tmp_path),
                             cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("another process is using this store") == 1, out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    assert not (tmp_path / "prefect-home" / "prefect.db").exists()          # no temporary server was started
    assert time.monotonic() - started < 120


FAILING_FLOW = """
import typer
from prefect import flow
from crustflow.cli import _call, _quiet_prefect
from crustflow.errors import NoModelError

@flow(name="fails")
def fails():
    raise NoModelError("S01.zarr: no model named 'nope' (crustflow models --store S01.zarr lists them)")

_quiet_prefect()
try:
    _call(fails)
except typer.Exit as exc:                # as the command line ends
    raise SystemExit(exc.exit_code)
"""


def test_a_crustflow_error_inside_a_flow_prints_once_with_its_exit_code(prefect_api, tmp_path):
    """The CLI's way of running a flow: Prefect's own log of the error (with its traceback) is debug only."""
    out = subprocess.run([sys.executable, "-c", FAILING_FLOW], env=clean_env(tmp_path, prefect_api.api_url),
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 3, out.stderr                                   # NoModelError: incomplete data
    assert (out.stdout + out.stderr).count("no model named 'nope'") == 1, out.stderr
    assert "Traceback" not in out.stderr + out.stdout and "Encountered exception" not in out.stderr + out.stdout
    [run] = prefect_api.call("POST", "flow_runs/filter", {})
    assert run["state_type"] == "FAILED"                                     # the flow did run, and failed


def test_each_local_worker_gets_its_share_of_the_cores_for_numba_kernels(monkeypatch):
    import distributed

    from flows import process

    made = {}
    monkeypatch.setattr(distributed, "LocalCluster", lambda **kw: made.update(kw))
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    for workers, threads in ((None, "1"), (1, "4"), (2, "2"), (3, "1"), (8, "1")):
        process.local_cluster(workers, {"PREFECT_API_URL": "http://127.0.0.1:1/api"})
        assert made["env"] == {"NUMBA_NUM_THREADS": threads, "PREFECT_API_URL": "http://127.0.0.1:1/api"}
        assert made["n_workers"] == (workers or 4) and made["threads_per_worker"] == 1
    monkeypatch.setenv("NUMBA_NUM_THREADS", "3")              # set by the user: the workers inherit it
    process.local_cluster(2)
    assert made["env"] == {}
