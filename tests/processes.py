"""Tests that run crustflow as a user does: the CLI and a loopback Prefect server as subprocesses, the
environment they get, waiting on them and stopping them.

One Prefect server serves every test that needs one (the ``prefect_server`` fixture, session-scoped,
started on first use): starting one takes 10-30 s on a loaded 2-core machine. Each test that uses it gets
it through ``prefect_api``, which deletes every deployment, flow run and work pool at the end of the test,
so that no scheduled run of one test is picked up by the next (the served watch and ``prefect deploy``
both make ``process/process-on-demand``).
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, TypeVar

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SERVER_START_S = 180.0
T = TypeVar("T")


def cli(*args) -> list[str]:
    """``crustflow ARGS...`` with this interpreter."""
    return [sys.executable, "-m", "crustflow.cli", *map(str, args)]


def clean_env(tmp_path: Path, api_url: str | None = None, **extra: str) -> dict[str, str]:
    """This environment without any PREFECT_ setting of the developer's, a Prefect home of the test's own,
    Prefect's logs at WARNING, and ``PREFECT_API_URL`` when a server is given."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update(PREFECT_HOME=str(tmp_path / "prefect-home"), PREFECT_SERVER_ANALYTICS_ENABLED="false",
               PREFECT_LOGGING_LEVEL="WARNING", PYTHONPATH=str(REPO), **extra)
    if api_url:
        env["PREFECT_API_URL"] = api_url
    return env


def wait_for(condition: Callable[[], T], timeout_s: float, what: str, *, proc: subprocess.Popen | None = None,
             log: Path | None = None, poll_s: float = 0.3) -> T:
    """The first truthy value of ``condition()``; fails when ``timeout_s`` passes or ``proc`` exits first,
    with the end of ``log`` in the message."""
    deadline = time.monotonic() + timeout_s
    while True:
        if proc is not None and proc.poll() is not None:
            _fail(f"the process exited ({proc.returncode}) while waiting for {what}", log)
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            _fail(f"timed out after {timeout_s:g} s waiting for {what}", log)
        time.sleep(poll_s)


def _fail(message: str, log: Path | None) -> None:
    tail = log.read_text(errors="replace")[-3000:] if log is not None and log.exists() else ""
    raise AssertionError(message + (f"; its log ends:\n{tail}" if tail else ""))


def stop(proc: subprocess.Popen | None, *, group: bool = False, timeout_s: float = 30.0) -> int | None:
    """SIGTERM, then SIGKILL after ``timeout_s``; returns the exit code. With ``group`` (a process started with
    ``start_new_session``) the signals go to its whole process group, also when the process itself is gone."""
    if proc is None:
        return None

    def send(sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            if group:
                os.killpg(proc.pid, sig)
            elif proc.poll() is None:
                proc.send_signal(sig)

    send(signal.SIGTERM)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        send(signal.SIGKILL)
        return proc.wait(timeout=timeout_s)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the loopback Prefect server ------------------------------------------------------
@dataclass
class PrefectServer:
    api_url: str
    home: Path
    proc: subprocess.Popen

    def call(self, method: str, route: str, body: dict | None = None, *, tries: int = 5):
        """One request to the server's REST API; the decoded JSON answer (None when empty). A busy server
        (5xx: its SQLite database locked by a run being written) is asked again, a second apart."""
        request = urllib.request.Request(f"{self.api_url}/{route}", method=method,
                                         data=None if body is None else json.dumps(body).encode(),
                                         headers={"Content-Type": "application/json"})
        for attempt in range(tries):
            try:
                with urllib.request.urlopen(request, timeout=30) as answer:
                    text = answer.read()
                return json.loads(text) if text else None
            except urllib.error.HTTPError as exc:
                if exc.code == 404 and method == "DELETE":
                    return None                     # gone already (a flow run deleted with its deployment)
                if exc.code < 500 or attempt == tries - 1:
                    raise
            time.sleep(1.0)

    def healthy(self) -> bool:
        try:
            return self.call("GET", "health") is True
        except (OSError, ValueError):
            return False

    def deployments(self) -> list[dict]:
        return self.call("POST", "deployments/filter", {})

    def forget_everything(self) -> None:
        """Delete every deployment, flow run and work pool (but Prefect's default pool), as a fresh server."""
        for deployment in self.deployments():
            self.call("DELETE", f"deployments/{deployment['id']}")
        while runs := self.call("POST", "flow_runs/filter", {"limit": 200}):
            for run in runs:
                self.call("DELETE", f"flow_runs/{run['id']}")
        for pool in self.call("POST", "work_pools/filter", {}):
            if not pool["name"].startswith("default"):
                self.call("DELETE", f"work_pools/{pool['name']}")


@contextlib.contextmanager
def prefect_server(home: Path) -> Iterator[PrefectServer]:
    """``prefect server start`` on a free loopback port, with its own PREFECT_HOME (its database) under
    ``home``, in a process group of its own; stopped with the group."""
    port = free_port()
    api_url = f"http://127.0.0.1:{port}/api"
    log = home / "server.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([str(BIN / "prefect"), "server", "start", "--host", "127.0.0.1", "--port", str(port)],
                                env=clean_env(home), stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    server = PrefectServer(api_url, home / "prefect-home", proc)
    try:
        wait_for(server.healthy, SERVER_START_S, "the Prefect server's /api/health", proc=proc, log=log, poll_s=0.5)
        yield server
    finally:
        stop(proc, group=True)


@pytest.fixture(scope="session")
def prefect_server_session(tmp_path_factory) -> Iterator[PrefectServer]:
    """The one loopback Prefect server of the session (started by the first test that asks)."""
    with prefect_server(tmp_path_factory.mktemp("prefect-server")) as server:
        yield server


@pytest.fixture()
def prefect_api(prefect_server_session: PrefectServer) -> Iterator[PrefectServer]:
    """The session's Prefect server, emptied of deployments, flow runs and work pools after the test."""
    assert prefect_server_session.proc.poll() is None, "the session's Prefect server died"
    yield prefect_server_session
    prefect_server_session.forget_everything()
