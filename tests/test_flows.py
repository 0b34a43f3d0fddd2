"""The flows with real components on loopback: a dask scheduler and workers started here, a worker and
the whole `crustflow process` killed mid-run, a Prefect server serving the ingest deployment."""
import contextlib
import json
import os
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
from tests.builders import T0, age, build_cruise, make_nav, make_pings, make_tile
from tests.conftest import fresh_store

pytestmark = pytest.mark.timeout(900)
REPO = Path(__file__).resolve().parents[1]


def _env(tmp_path: Path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update(PREFECT_HOME=str(tmp_path / "prefect-home"), PREFECT_SERVER_ANALYTICS_ENABLED="false",
               PREFECT_LOGGING_LEVEL="WARNING", **extra)
    return env


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "crustflow.cli", *map(str, args)]


def _wait(condition, timeout_s: float, what: str, poll_s: float = 0.5, log: Path | None = None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    tail = log.read_text()[-3000:] if log is not None and log.exists() else ""
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}" + (f"; its log ends:\n{tail}" if tail else ""))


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
def local_run(sim_cruise, sim_model, tmp_path_factory):
    """The reference: `crustflow process` as the Prefect flow (a temporary server) on the default local dask
    cluster, uninterrupted; the other runs here go straight on dask, without Prefect (no PREFECT_API_URL)."""
    root = tmp_path_factory.mktemp("local")
    store, _ = fresh_store(sim_cruise, root, "local")
    run = subprocess.run(_cli("process", "--store", store.path, "--model", sim_model, "--prefect"), env=_env(root),
                         capture_output=True, text=True, timeout=600, cwd=REPO)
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
        _wait(scheduler_file.exists, 60, "the scheduler file")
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
    env = _env(tmp_path)
    store, _ = fresh_store(sim_cruise, tmp_path, "remote")
    with dask_cluster(tmp_path, 3, env) as (address, workers):
        proc = subprocess.Popen(_cli("process", "--store", store.path, "--model", sim_model, "--scheduler", address),
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
        _wait(lambda: len(_done_records(store)) >= 2 or proc.poll() is not None, 300, "the first sections")
        os.killpg(workers[0].pid, signal.SIGKILL)            # a worker dies mid-run
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, out + err
        assert workers[0].wait(timeout=10) == -signal.SIGKILL
    _same_results(local_run, store)


def test_a_killed_process_is_resumed_exactly(sim_cruise, sim_model, local_run, tmp_path):
    env = _env(tmp_path)
    store, _ = fresh_store(sim_cruise, tmp_path, "killed")
    proc = subprocess.Popen(_cli("process", "--store", store.path, "--model", sim_model), env=env, cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    _wait(lambda: len(_done_records(store)) >= 4 or proc.poll() is not None, 300, "four sections done")
    os.killpg(proc.pid, signal.SIGKILL)                      # the CLI, its cluster and its Prefect server
    proc.wait(timeout=30)
    time.sleep(1)
    done_before = len(_done_records(store))
    n_sections = sum(store.sections(d).sizes["section"] for d in store.dives())
    assert 4 <= done_before < 3 * n_sections
    rerun = subprocess.run(_cli("process", "--store", store.path, "--model", sim_model), env=env, cwd=REPO,
                           capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    computed = 3 * n_sections - done_before
    assert f"{computed} computed, {done_before} already done, 0 failed" in rerun.stdout
    _same_results(local_run, store)


def test_a_prefect_server_serves_the_ingest_deployment(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    api = f"http://127.0.0.1:{port}/api"
    env = _env(tmp_path, PREFECT_API_URL=api)
    cruise = build_cruise(tmp_path / "incoming", cruise="W01", dives=("W01-D01",), complete=False)
    store_path = tmp_path / "W01.zarr"
    prefect = str(Path(sys.executable).with_name("prefect"))
    server = subprocess.Popen([prefect, "server", "start", "--host", "127.0.0.1", "--port", str(port)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    watch = None
    try:
        import urllib.request

        def healthy():
            try:
                return urllib.request.urlopen(f"{api}/health", timeout=2).status == 200
            except OSError:
                return False

        _wait(healthy, 120, "the Prefect server")
        watch_log = open(tmp_path / "watch.log", "w")
        watch = subprocess.Popen(_cli("watch", cruise, "--store", store_path, "--every", "3s", "--no-process"),
                                 env=env, cwd=REPO, stdout=watch_log, stderr=subprocess.STDOUT,
                                 start_new_session=True)

        def manifest():
            try:
                return json.loads((store_path / layout.MANIFEST).read_text())
            except (OSError, ValueError):
                return None

        _wait(lambda: (m := manifest()) and len(m["dives"].get("W01-D01", {}).get("files", {})) >= 8, 120,
              "the first scheduled ingest", log=tmp_path / "watch.log")
        dive = cruise / "W01-D01"
        from crustflow.io.writers import write_pings_nc, write_ply

        write_pings_nc(dive / "pings" / "pings_009.nc", make_pings(T0 + 200, seed=9))
        write_ply(dive / "points" / "tile_009.ply", make_tile(make_nav(), T0 + 100, T0 + 200, 3000, seed=9))
        age(cruise)
        files = _wait(lambda: (m := manifest()) and {"pings/pings_009.nc", "points/tile_009.ply"}
                      <= set(m["dives"]["W01-D01"]["files"]) and m["dives"]["W01-D01"]["files"], 120,
                      "the new ping file and tile in the store")
        assert files["pings/pings_009.nc"]["n"] == 20 and files["points/tile_009.ply"]["n"] == 3000
    finally:
        for proc in (watch, server):
            if proc is not None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)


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
    write_pings_nc(cruise / "R01-D02" / "pings" / "pings_009.nc", make_pings(T0 + 100, seed=4))
    age(cruise)
    later = ingest(cruise, tmp_path / "R01.zarr")[0]
    assert later.ready_dives() == ["R01-D01"]                            # new file on a complete dive only


def test_deploy_files_load_and_point_at_real_flows():
    import inspect

    import yaml
    from prefect.flows import load_flow_from_entrypoint

    doc = yaml.safe_load((REPO / "deploy" / "prefect.yaml").read_text())
    names = {d["name"] for d in doc["deployments"]}
    assert {"ingest-every", "process-on-demand"} <= names
    for deployment in doc["deployments"]:
        flow = load_flow_from_entrypoint(str(REPO / deployment["entrypoint"].split(":")[0]) + ":" +
                                         deployment["entrypoint"].split(":")[1], use_placeholder_flow=False)
        accepted = set(inspect.signature(flow.fn).parameters)
        assert set(deployment.get("parameters", {})) <= accepted, deployment["name"]
        assert deployment["work_pool"]["name"] == "crustflow"
    ingest_every = next(d for d in doc["deployments"] if d["name"] == "ingest-every")
    assert ingest_every["schedules"][0]["interval"] > 0
    assert ingest_every["parameters"]["process_deployment"] == "process/process-on-demand"
    slurm = yaml.safe_load((REPO / "deploy" / "dask-slurm.yaml").read_text())["jobqueue"]["slurm"]
    assert {"cores", "processes", "memory", "walltime"} <= set(slurm) and slurm["cores"] % slurm["processes"] == 0
    k8s = yaml.safe_load((REPO / "deploy" / "dask-kubernetes.yaml").read_text())
    assert k8s["apiVersion"] == "kubernetes.dask.org/v1" and k8s["kind"] == "DaskCluster"
    worker = k8s["spec"]["worker"]["spec"]["containers"][0]
    assert worker["args"][:2] == ["dask", "worker"] and "--nthreads" in worker["args"]   # tests/test_deploy.py checks the options
    ports = {p["port"] for p in k8s["spec"]["scheduler"]["service"]["ports"]}
    assert 8786 in ports
    compile((REPO / "deploy" / "slurm_cluster.py").read_text(), "slurm_cluster.py", "exec")


def test_a_crustflow_error_inside_the_flow_prints_once_with_its_exit_code(tmp_path):
    from crustflow.store import CruiseStore, StoreLock
    from tests.builders import synthetic_model

    cruise = build_cruise(tmp_path / "in", cruise="E01", dives=("E01-D01",), seconds=60, points_per_tile=500,
                          ping_files=1)
    ingest(cruise, tmp_path / "E01.zarr")
    synthetic_model(CruiseStore(tmp_path / "E01.zarr").model_path("m1"), "m1")
    with StoreLock(tmp_path / "E01.zarr", what="process"):      # the flow's process_cruise cannot take the lock
        out = subprocess.run(_cli("process", "--store", tmp_path / "E01.zarr"), env=_env(tmp_path), cwd=REPO,
                             capture_output=True, text=True, timeout=600)
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("another process is using this store") == 1, out.stderr
    assert "Traceback" not in out.stderr + out.stdout and "Encountered exception" not in out.stderr + out.stdout
