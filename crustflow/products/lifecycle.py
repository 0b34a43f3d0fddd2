"""How a long-running command (``crustflow watch``) lives and stops: one log line per event, SIGTERM taken
as Ctrl-C, and no child process left behind."""
from __future__ import annotations

import contextlib
import logging
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

log = logging.getLogger("crustflow.watch")


def log_to(log_file: str | Path | None, verbose: bool = False) -> None:
    """One line per event, UTC time first, to stdout or appended to ``log_file``: crustflow's and the flows'
    loggers, and Python's warnings (a dive's numpy warnings land in the log, not on a lost terminal). Debug
    lines (tracebacks of failures) only when ``verbose``. Set up in each process that ticks: the watcher's,
    and a served tick's flow run."""
    handler = logging.FileHandler(log_file, encoding="utf-8") if log_file else logging.StreamHandler(sys.stdout)
    formatter = logging.Formatter("%(asctime)sZ %(levelname)-7s %(message)s", "%Y-%m-%dT%H:%M:%S")
    formatter.converter = time.gmtime
    handler.setFormatter(formatter)
    logging.captureWarnings(True)
    for name in ("crustflow", "flows", "py.warnings"):
        logger = logging.getLogger(name)
        logger.handlers[:] = [handler]
        logger.setLevel(logging.DEBUG if verbose else logging.INFO)
        logger.propagate = False


@dataclass
class StopRequest:
    """Set by SIGTERM; :meth:`stops` says whether an exception is the end of the loop rather than a bug."""
    requested: bool = False
    why: str = "Ctrl-C"

    def stops(self, exc: BaseException) -> bool:
        return isinstance(exc, KeyboardInterrupt) or self.requested or getattr(exc, "signal", None) == signal.SIGTERM


@contextlib.contextmanager
def sigterm_stops():
    """SIGTERM (systemd's stop, ``kill``) ends the loop as Ctrl-C does: a KeyboardInterrupt in the main thread,
    so every ``finally`` (the Prefect server, the dask cluster, the heartbeat) runs. Yields the
    :class:`StopRequest`.

    Not while an exception is already unwinding: Prefect turns a SIGTERM inside a flow run into its own
    exception and sends the signal again on the way out; a KeyboardInterrupt raised then would cut short the
    cleanup of the dask cluster. The request is only noted, and the exception in flight ends the loop."""
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def interrupt(signum, frame):
        stop.requested, stop.why = True, "SIGTERM"
        if sys.exc_info()[1] is None:
            raise KeyboardInterrupt("SIGTERM")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait until the block has ended, then reach whoever handled them before (the
    watcher's stop, Prefect's, the default): the block's work is not cut in half."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: caught.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            signal.raise_signal(caught[0])


def stop_children(timeout_s: float = 5.0) -> list[int]:
    """Terminate (then kill) any child process still running; returns their pids, so the log can say what was
    left over. The direct children first (a served tick's flow run), so that each can close what it started
    (its dask cluster) within ``timeout_s``; then whatever of theirs is still running. Python's
    multiprocessing resource tracker is left alone: it ignores SIGTERM and ends with this process."""
    import psutil

    me = psutil.Process()
    everyone = [child for child in me.children(recursive=True) if not _resource_tracker(child)]
    _terminate([child for child in me.children() if child in everyone], timeout_s)
    _terminate([child for child in everyone if child.is_running()], timeout_s)
    return [child.pid for child in everyone]


def _terminate(processes: list, timeout_s: float) -> None:
    """SIGTERM, then SIGKILL for those still running after ``timeout_s``."""
    import psutil

    for process in processes:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.terminate()
    _, alive = psutil.wait_procs(processes, timeout=timeout_s)
    for process in alive:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.kill()


def _resource_tracker(process) -> bool:
    import psutil

    try:
        return "multiprocessing.resource_tracker" in " ".join(process.cmdline())
    except psutil.Error:
        return False


def stopped() -> None:
    """The last step of a stop: any child still running is stopped (:func:`stop_children`), the log names
    them, then says "stopped"."""
    left = stop_children()
    if left:
        log.warning("stopped %d child process(es) left running: %s", len(left), ", ".join(map(str, left)))
    log.info("stopped")


# glibc's mallopt parameter (malloc.h): the most malloc arenas a process creates
M_ARENA_MAX = -8


def one_malloc_arena() -> bool:
    """This process's threads allocate from one glibc malloc arena, as ``MALLOC_ARENA_MAX=1`` would set (#18).

    By default glibc gives each thread its own arena, and memory a section thread frees stays in its arena:
    two section threads kept ~200-350 MiB more resident at full rate than one arena does, with no more CPU
    (measured in ``benchmarks/RESULTS.md``). It must be set before the process starts threads (zarr's IO
    thread is one): threads already on an arena keep it. An explicit ``MALLOC_ARENA_MAX`` is left as it is.
    Returns whether it was set (False also where the C library is not glibc)."""
    import ctypes
    import os

    if "MALLOC_ARENA_MAX" in os.environ:
        return False
    try:
        libc = ctypes.CDLL(None)            # the C library this process has loaded (find_library runs ldconfig)
        return bool(libc.mallopt(M_ARENA_MAX, 1))
    except (OSError, AttributeError):           # no such library or no mallopt (not glibc)
        return False
