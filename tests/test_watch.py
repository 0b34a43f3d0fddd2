"""The watcher (``crustflow watch``): per-dive failures recorded and retried, a dive waiting for a model,
--train-on, the heartbeat; then the command itself on a folder the ship fills in stages."""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from crustflow.errors import CrustflowError, ExitCode
from crustflow.products.status import store_status
from crustflow.products.watch import Watcher, WatchOptions, trained_model_name
from crustflow.products.watch_state import backoff_s, read_watch_state, watcher_status
from crustflow.store import CruiseStore, StoreLock, layout
from tests.builders import age, build_cruise, synthetic_model
from tests.processes import REPO, clean_env, cli, stop, wait_for

EVERY_S = 10.0


class Clock:
    def __init__(self):
        self.now = 1.8e9

    def __call__(self) -> float:
        return self.now


class FakeProcess:
    """Stands in for the processing run: counts calls, fails as told."""

    def __init__(self):
        self.calls: list[tuple[str, str]] = []
        self.fail: BaseException | None = None
        self.section_failures = 0

    def __call__(self, store: str, dives: list[str], model_path: str) -> dict:
        self.calls += [(dive, Path(model_path).name) for dive in dives]
        if self.fail is not None:
            raise self.fail
        failures = [{"dive": dives[0], "section": 0, "stage": "acoustic", "error": "no pings"}] * self.section_failures
        return {"counts": {"done": 3, "skipped": 0, "failed": len(failures)}, "failures": failures, "sections": 1}


@pytest.fixture()
def ship(tmp_path):
    """A cruise of two short dives, not complete yet."""
    return build_cruise(tmp_path / "in", cruise="W01", dives=("W01-D01", "W01-D02"), complete=False, seconds=60,
                        points_per_tile=500, ping_files=1)


def _states(store_path: Path) -> dict:
    return read_watch_state(CruiseStore(store_path))["dives"]


def test_a_dive_without_a_model_waits_then_a_failure_backs_off_and_a_new_model_retries_at_once(ship, tmp_path):
    store_path, clock, process = tmp_path / "W01.zarr", Clock(), FakeProcess()
    watcher = Watcher(ship, store_path, WatchOptions(every_s=EVERY_S), process=process, clock=clock)
    watcher.tick()
    assert _states(store_path) == {} and process.calls == []                  # nothing complete yet
    (ship / "W01-D01" / "COMPLETE").touch()
    watcher.tick()
    assert _states(store_path)["W01-D01"]["state"] == "waiting for a model" and process.calls == []
    facts = store_status(CruiseStore(store_path))
    assert facts["dives"][0]["watch"]["state"] == "waiting for a model" and facts["dives"][1]["watch"] is None
    assert facts["watcher"]["alive"] and facts["watcher"]["pid"] == os.getpid()

    synthetic_model(CruiseStore(store_path).model_path("m1"), "m1")          # a model arrives: processed next tick
    process.fail = CrustflowError("W01-D01/nav.csv: row 3: expected increasing time")
    watcher.tick()
    first = _states(store_path)["W01-D01"]
    assert process.calls == [("W01-D01", "m1")]
    assert first["state"] == "failed" and first["attempts"] == 1 and "row 3" in first["error"]
    assert first["exit_code"] == ExitCode.BAD_INPUT and first["next_try"] == clock.now + backoff_s(1, EVERY_S, 3600)
    watcher.tick()                                                           # same inputs, same model: backoff
    assert len(process.calls) == 1
    clock.now = first["next_try"]
    process.fail = RuntimeError("disk on fire")                              # not ours: recorded all the same
    watcher.tick()
    second = _states(store_path)["W01-D01"]
    assert len(process.calls) == 2 and second["attempts"] == 2 and second["error"] == "unexpected RuntimeError: disk on fire"
    assert second["next_try"] - clock.now == 4 * EVERY_S

    process.fail = None
    time.sleep(0.01)
    synthetic_model(CruiseStore(store_path).model_path("m1"), "m1")          # the model rewritten: retried at once
    watcher.tick()
    assert len(process.calls) == 3 and _states(store_path)["W01-D01"]["state"] == "processed"
    watcher.tick()
    assert len(process.calls) == 3                                           # done: not again


def test_failed_sections_are_a_failure_with_their_exit_code_and_new_files_retry(ship, tmp_path):
    store_path, clock, process = tmp_path / "W01.zarr", Clock(), FakeProcess()
    model = synthetic_model(tmp_path / "elsewhere" / "older-cruise")
    watcher = Watcher(ship, store_path, WatchOptions(every_s=EVERY_S, model=str(model)), process=process, clock=clock)
    (ship / "W01-D02" / "COMPLETE").touch()
    process.section_failures = 2
    watcher.tick()
    state = _states(store_path)["W01-D02"]
    assert state["state"] == "failed" and state["exit_code"] == ExitCode.SECTION_FAILED
    assert state["error"].startswith("2 section stage(s) failed, first acoustic section 0: no pings")
    process.section_failures = 0
    from crustflow.io.writers import write_pings_nc
    from tests.builders import dive_start, make_pings

    write_pings_nc(ship / "W01-D02" / "pings" / "pings_009.nc", make_pings(dive_start(1) + 30, seed=9))   # a re-sent file
    age(ship)
    watcher.tick()
    assert _states(store_path)["W01-D02"]["state"] == "processed" and len(process.calls) == 2


def test_train_on_waits_for_its_dive_trains_once_and_processes_every_complete_dive(ship, tmp_path):
    store_path, process, trained = tmp_path / "W01.zarr", FakeProcess(), []

    def train(store, dive, cv_dive, name, search):
        trained.append((dive, cv_dive, name, search))
        return str(synthetic_model(store.model_path(name), name))

    options = WatchOptions(every_s=EVERY_S, train_on="W01-D01", cv_dive="W01-D02")
    watcher = Watcher(ship, store_path, options, process=process, train=train, clock=Clock())
    (ship / "W01-D02" / "COMPLETE").touch()
    watcher.tick()
    waiting = _states(store_path)["W01-D02"]
    assert waiting["state"] == "waiting for a model" and waiting["reason"] == "training on W01-D01 once W01-D01 is complete"
    assert trained == [] and process.calls == []
    (ship / "W01-D01" / "COMPLETE").touch()
    watcher.tick()
    name = trained_model_name("W01-D01")
    assert trained == [("W01-D01", "W01-D02", name, "quick")]
    assert sorted(process.calls) == [("W01-D01", name), ("W01-D02", name)]
    again = Watcher(ship, store_path, options, process=process, train=train, clock=Clock())   # a restart
    again.tick()
    assert len(trained) == 1 and len(process.calls) == 2                     # the trained model is found again


def test_a_failed_training_is_recorded_and_the_dives_keep_waiting(ship, tmp_path):
    store_path, clock, process = tmp_path / "W01.zarr", Clock(), FakeProcess()

    def train(store, dive, cv_dive, name, search):
        raise CrustflowError(f"{store.path}: dive {dive!r} has no labels.geojson; train on a labelled dive")

    watcher = Watcher(ship, store_path, WatchOptions(every_s=EVERY_S, train_on="W01-D01"), process=process,
                      train=train, clock=clock)
    (ship / "W01-D01" / "COMPLETE").touch()
    watcher.tick()
    facts = store_status(CruiseStore(store_path))
    assert facts["training"]["attempts"] == 1 and "no labels.geojson" in facts["training"]["error"]
    assert facts["dives"][0]["watch"]["state"] == "waiting for a model" and process.calls == []


def test_one_watcher_per_store_and_a_stopped_watcher_is_not_alive(ship, tmp_path):
    store_path = tmp_path / "W01.zarr"
    first = Watcher(ship, store_path, WatchOptions(every_s=EVERY_S), process=FakeProcess())
    first.claim(store_path)
    first.tick()
    second = Watcher(ship, store_path, WatchOptions(every_s=EVERY_S), process=FakeProcess())
    with pytest.raises(CrustflowError, match="another watch is using this store"):
        second.claim(store_path)
    assert second.tick() == []                                               # a tick skips the held store
    first.close()
    beat = watcher_status(CruiseStore(store_path))
    assert beat["state"] == "stopped" and not beat["alive"]
    with StoreLock(store_path, what="watch"):                                # released
        pass


def test_a_heartbeat_whose_pid_is_gone_is_not_alive(ship, tmp_path):
    store_path = tmp_path / "W01.zarr"
    Watcher(ship, store_path, WatchOptions(every_s=EVERY_S), process=FakeProcess()).tick()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    path = layout.watch_heartbeat(store_path)
    path.write_text(json.dumps({**json.loads(path.read_text()), "pid": dead.pid}))
    beat = watcher_status(CruiseStore(store_path))
    assert beat["state"] == "sleeping" and not beat["alive"]


def test_a_long_processing_run_keeps_beating(ship, tmp_path, monkeypatch):
    """The heartbeat is refreshed while a dive is processed, not only between ticks."""
    import crustflow.products.watch as watch

    monkeypatch.setattr(watch, "BEAT_DURING_RUN_S", 0.05)
    store_path, clock = tmp_path / "W01.zarr", Clock()
    (ship / "W01-D01" / "COMPLETE").touch()
    beats = []

    def slow_process(store, dives, model_path):
        for _ in range(5):                                      # the run's clock moves on as it works
            time.sleep(0.1)
            clock.now += 10.0
            beats.append(watcher_status(CruiseStore(store_path))["time"])
        return FakeProcess()(store, dives, model_path)

    model = synthetic_model(tmp_path / "older" / "svm-older")
    Watcher(ship, store_path, WatchOptions(every_s=EVERY_S, model=str(model)), process=slow_process, clock=clock).tick()
    assert _states(store_path)["W01-D01"]["state"] == "processed"
    assert len(set(beats)) >= 3 and beats[-1] > beats[0], beats     # beats with the run's later times


# --- the command, as the ship runs it ------------------------------------------------
def _status(store_path: Path, env: dict) -> dict | None:
    out = subprocess.run(cli("status", "--store", store_path, "--json"), env=env, capture_output=True, text=True)
    return json.loads(out.stdout) if out.returncode == 0 else None


def _dive_watch(store_path: Path) -> dict:
    try:
        return json.loads(layout.watch_dives(store_path).read_text())["dives"].get("W01-D01") or {}
    except (OSError, ValueError):
        return {}


def _copy(src: Path, dst: Path, names: list[str]) -> None:
    for name in names:
        for path in sorted(src.glob(name)):
            target = dst / path.relative_to(src)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)              # keeps the mtime: the copy is settled


@pytest.mark.timeout(600)
def test_watch_on_a_folder_the_ship_fills_waits_for_a_model_survives_and_stops_without_children(tmp_path):
    import psutil

    ship = build_cruise(tmp_path / "ship", cruise="W01", dives=("W01-D01",), complete=False, seconds=60,
                        points_per_tile=500, ping_files=1)
    incoming, store_path, env, log_file = tmp_path / "incoming" / "W01", tmp_path / "W01.zarr", clean_env(tmp_path), tmp_path / "watch.log"
    incoming.mkdir(parents=True)
    model = synthetic_model(tmp_path / "older-cruise" / "models" / "svm-older")
    procs: list[subprocess.Popen] = []
    try:
        # 1. no model anywhere: the dive arrives in stages, waits, and the watcher stays up
        _copy(ship, incoming, ["cruise.toml", "samples.csv", "W01-D01/dive.toml", "W01-D01/nav.csv", "W01-D01/points/*"])
        procs.append(first := subprocess.Popen(cli("watch", incoming, "--store", store_path, "--every", "1s",
                                                    "--sequential", "--log-file", log_file), env=env, cwd=REPO))
        wait_for(lambda: (s := _status(store_path, env)) and s["dives"] and s["dives"][0]["files_ingested"] >= 5, 120,
                 "the first pieces in the store", proc=first, log=log_file)
        _copy(ship, incoming, ["W01-D01/pings/*", "W01-D01/labels.geojson"])
        (incoming / "W01-D01" / "COMPLETE").touch()
        wait_for(lambda: _dive_watch(store_path).get("state") == "waiting for a model", 120, "waiting for a model",
                 proc=first, log=log_file)
        time.sleep(2.5)                                                   # more ticks go by
        assert first.poll() is None
        text = subprocess.run(cli("status", "--store", store_path), env=env, capture_output=True, text=True).stdout
        assert "waiting for a model W01-D01" in text and "watcher: alive, pid " + str(first.pid) in text
        assert stop(first, timeout_s=60) == 0
        assert "stopped" in subprocess.run(cli("status", "--store", store_path), env=env, capture_output=True,
                                           text=True).stdout.split("watcher:")[1]
        lines = log_file.read_text().splitlines()
        assert any("waiting for a model" in line for line in lines) and not any("Traceback" in line for line in lines)
        assert any(" dives 0 processed (0 now), 1 waiting for a model, 0 failed" in line for line in lines)

        # 2. restarted with an earlier cruise's model, processing on a local dask cluster (--workers); SIGTERM
        # mid-run closes the cluster
        second_log = tmp_path / "watch-2.log"
        procs.append(second := subprocess.Popen(cli("watch", incoming, "--store", store_path, "--every", "1s",
                                                    "--model", model, "--workers", "2", "--log-file", second_log),
                                                env=env, cwd=REPO,
                                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        children = wait_for(lambda: (kids := psutil.Process(second.pid).children(recursive=True)) and len(kids) >= 3
                            and kids, 240, "the dask workers", proc=second, log=second_log)
        assert _dive_watch(store_path).get("state") == "processing"
        assert stop(second, timeout_s=60) == 0
        _, left = psutil.wait_procs(children, timeout=5)
        assert left == [], f"children left running after SIGTERM: {[c.cmdline() for c in left]}"
        assert _dive_watch(store_path)["state"] == "interrupted"
        assert "left running" not in second_log.read_text()          # the run closed its cluster itself

        # 3. restarted again with the model, in the default mode (a thread per core of the watcher, no cluster):
        # the interrupted dive is processed, status says so, SIGTERM is a clean stop with no child left
        procs.append(third := subprocess.Popen(cli("watch", incoming, "--store", store_path, "--every", "1s",
                                                    "--model", model), env=env, cwd=REPO,
                                               stdout=subprocess.DEVNULL))
        wait_for(lambda: _dive_watch(store_path).get("state") == "processed", 240, "the dive processed", proc=third)
        facts = _status(store_path, env)
        dive = facts["dives"][0]
        assert dive["watch"]["state"] == "processed" and dive["stages"]["fusion"]["done"] == dive["sections"] >= 1
        assert facts["watcher"]["alive"] and facts["watcher"]["pid"] == third.pid
        started = psutil.Process(third.pid).children(recursive=True)
        assert started == [], f"a cluster or other children in the default mode: {[c.cmdline() for c in started]}"
        assert stop(third, timeout_s=60) == 0
        assert psutil.wait_procs(started, timeout=5)[1] == []
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()


def test_the_sample_systemd_unit_runs_a_valid_watch_command():
    import configparser
    import shlex

    import typer

    from crustflow.cli import app

    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.read_string((REPO / "deploy" / "crustflow-watch.service").read_text().replace("\\\n", " "))
    args = shlex.split(unit["Service"]["ExecStart"])
    assert Path(args[0]).name == "crustflow" and args[1] == "watch"
    watch = typer.main.get_command(app).commands["watch"]
    known = {opt for param in watch.params for opt in param.opts}
    given = [a for a in args[2:] if a.startswith("--")]
    assert given and set(given) <= known, set(given) - known
    assert unit["Service"]["KillSignal"] == "SIGTERM" and unit["Service"]["Restart"] == "on-failure"


@pytest.mark.timeout(600)
def test_served_watch_records_a_failed_process_run_goes_on_and_processes_on_dask(prefect_api, tmp_path):
    """With PREFECT_API_URL: the tick runs as a served deployment, its dive processed on a dask cluster that the
    tick's flow run starts; a processing run that fails (the store's process lock held) is a recorded failure,
    the next ticks go on, the retry succeeds, and SIGTERM leaves no child behind."""
    import psutil

    env = clean_env(tmp_path, prefect_api.api_url)
    cruise = build_cruise(tmp_path / "incoming", cruise="W01", dives=("W01-D01",), seconds=60, points_per_tile=500,
                          ping_files=1)
    store_path, log = tmp_path / "W01.zarr", tmp_path / "watch.log"
    model = synthetic_model(tmp_path / "older-cruise" / "svm-older")
    watch = None
    lock = StoreLock(store_path, what="process")
    lock.__enter__()                                                      # the first process run cannot start
    try:
        watch = subprocess.Popen(cli("watch", cruise, "--store", store_path, "--every", "2s", "--model", model,
                                     "--log-file", log), env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, start_new_session=True)
        failed = wait_for(lambda: (w := _dive_watch(store_path)).get("state") == "failed" and w, 300,
                          "the failed process run recorded", proc=watch, log=log)
        assert "another process is using this store" in failed["error"] and failed["exit_code"] == ExitCode.BAD_INPUT
        lock.__exit__(None, None, None)
        wait_for(lambda: _dive_watch(store_path).get("state") == "processed", 300, "the retry processed", proc=watch,
                 log=log)
        facts = _status(store_path, env)
        assert facts["dives"][0]["stages"]["fusion"]["done"] == facts["dives"][0]["sections"] >= 1
        flows = {f["id"]: f["name"] for f in prefect_api.call("POST", "flows/filter", {})}
        runs = [(flows[r["flow_id"]], r["state_type"]) for r in prefect_api.call("POST", "flow_runs/filter", {})]
        assert ("process-sections", "COMPLETED") in runs, runs          # the tick's run processed on dask
        beat = watcher_status(CruiseStore(store_path))
        assert beat["alive"] and beat["pid"] == watch.pid
        lines = log.read_text().splitlines()                          # the ticks' runs log to --log-file too
        assert any("W01-D01: processing failed (attempt 1;" in line for line in lines), lines
        assert any("W01-D01: processed (" in line for line in lines) and not any("Traceback" in line for line in lines)
        children = psutil.Process(watch.pid).children(recursive=True)
        assert stop(watch, timeout_s=60) == 0
        _, left = psutil.wait_procs(children, timeout=10)
        assert left == [], f"children left running after SIGTERM: {[c.cmdline() for c in left]}"
    finally:
        with contextlib.suppress(Exception):
            lock.__exit__(None, None, None)
        stop(watch, group=True)
