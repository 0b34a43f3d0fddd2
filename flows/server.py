"""A temporary Prefect server for one run that cannot outlive it.

``crustflow process --prefect`` without ``PREFECT_API_URL`` needs a server for its flow and task runs.
Prefect's own (``SubprocessASGIServer``) is a plain child process: when the run is killed with SIGKILL
nothing stops it, and it keeps its port and its database open until someone finds it. This one runs the
same app (Prefect's ephemeral server, without its UI, as ``SubprocessASGIServer`` starts it) as
``python -m flows.server PARENT_PID UVICORN_ARGS...``, with a thread that stops it once its parent is gone.

It keeps its own database in a temporary folder, not the user's ``~/.prefect/prefect.db``: a database that
another Prefect version migrated stops the server at start-up ("Can't locate revision ..."), which made
``--prefect`` fail on a machine where two Prefect versions had run (found in session 4).
"""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Iterator

PARENT_POLL_S = 1.0          # how often the server looks for its parent
GRACE_S = 10.0               # uvicorn's graceful stop, after which the orphaned server exits anyway


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _command(port: int) -> list[str]:
    import prefect

    return [sys.executable, "-m", "flows.server", str(os.getpid()),
            "--app-dir", str(Path(prefect.__file__).resolve().parent.parent), "--factory",
            "prefect.server.api.server:create_app", "--host", "127.0.0.1", "--port", str(port),
            "--log-level", "error", "--lifespan", "on"]


def _environment(home: Path) -> dict[str, str]:
    from prefect.settings import get_current_settings

    return {**os.environ, "PREFECT_UI_ENABLED": "0", "PREFECT__SERVER_EPHEMERAL": "1", "PREFECT__SERVER_FINAL": "1",
            **get_current_settings().to_environment_variables(exclude_unset=True),
            "PREFECT_HOME": str(home), "PREFECT_API_DATABASE_CONNECTION_URL": f"sqlite+aiosqlite:///{home / 'prefect.db'}"}


def _last_line(log: Path) -> str:
    lines = [line for line in log.read_text(errors="replace").splitlines() if line.strip()] if log.exists() else []
    return lines[-1].strip() if lines else "no output"


def _healthy(api_url: str) -> bool:
    try:
        with urllib.request.urlopen(f"{api_url}/health", timeout=2) as answer:
            return answer.status == 200
    except OSError:
        return False


@contextlib.contextmanager
def temporary_server(timeout_s: float) -> Iterator[str]:
    """Start the server on a free loopback port, with its own database in a temporary folder, and yield its API
    URL once it answers; stop it and remove the folder on the way out. A server that does not come up is a
    CrustflowError naming the server's last log line."""
    from crustflow.errors import CrustflowError

    port = _free_port()
    api_url = f"http://127.0.0.1:{port}/api"
    with tempfile.TemporaryDirectory(prefix="crustflow-prefect-") as folder:
        home, log = Path(folder), Path(folder) / "server.log"
        with open(log, "wb") as err:
            proc = subprocess.Popen(_command(port), env=_environment(home), stderr=err)
        try:
            deadline = time.monotonic() + timeout_s
            while not _healthy(api_url):
                if proc.poll() is not None:
                    raise CrustflowError(f"the temporary Prefect server on {api_url} exited ({proc.returncode}) "
                                         f"before it answered: {_last_line(log)}")
                if time.monotonic() > deadline:
                    raise CrustflowError(f"the temporary Prefect server on {api_url} did not answer within "
                                         f"{timeout_s:g} s: {_last_line(log)}")
                time.sleep(0.2)
            yield api_url
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=GRACE_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _stop_when_orphaned(parent: int) -> None:
    """Once this process is no longer ``parent``'s child (it died, even of SIGKILL, and init adopted this one),
    stop uvicorn as SIGTERM does, and exit if that takes longer than ``GRACE_S``."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(GRACE_S)
    os._exit(1)


def main(argv: list[str]) -> None:
    """``python -m flows.server PARENT_PID UVICORN_ARGS...``: uvicorn here, watching for its parent."""
    threading.Thread(target=_stop_when_orphaned, args=(int(argv[0]),), name="parent-watch", daemon=True).start()
    from uvicorn.main import main as uvicorn

    uvicorn(argv[1:], prog_name="uvicorn")


if __name__ == "__main__":
    main(sys.argv[1:])
