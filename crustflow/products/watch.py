"""The watcher behind ``crustflow watch``: ingest the ship's incoming folder on an interval, train when
asked, process each complete dive, and survive every per-dive failure.

One tick, per cruise store: ingest; find the model to use (``--model``, a model trained here from
``--train-on``, else the store's newest); process every complete dive that is due. A dive is due when it
was never processed, when its files or the model changed since its last run, or when it failed and its
backoff has passed. A complete dive without a model to use is *waiting for a model*, not failed. Each
failure is one log line and a state in ``watch/dives.json``; only Ctrl-C or SIGTERM stop the loop.

How a dive is processed is passed in (``process``): in this process, on a thread per core
(:func:`process_on_threads`, the default without a Prefect server) or one section after another
(:func:`process_here`), or on a dask cluster (``flows/``, which this library never imports).
"""
from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..errors import CrustflowError, ExitCode, NoModelError, StoreLockedError, exit_code
from ..pipeline import current_key
from ..stages.ingest import cruise_stores, ingest_cruise
from ..stages.training import load_model, model_id, resolve_model, train_model
from ..store import CruiseStore, StoreLock, layout, read_record
from .lifecycle import sigterm_stops, stopped
from .summary import process_cruise
from .watch_state import (FAILED, INTERRUPTED, PROCESSED, PROCESSING, WAITING_FOR_MODEL, backoff_s, inputs_key,
                          model_key, read_heartbeat, read_watch_state, write_heartbeat, write_watch_state)

log = logging.getLogger("crustflow.watch")

BEAT_DURING_RUN_S = 30.0            # the heartbeat's longest silence while a dive is being processed

ProcessRun = Callable[[str, list[str], str], dict[str, Any]]   # (store, dives, model path) -> process_cruise result
Train = Callable[[CruiseStore, str, "str | None", str, str], str]   # (store, dive, cv dive, name, search) -> path


def process_here(store: str, dives: list[str], model_path: str) -> dict[str, Any]:
    """Process dives in this process, one section after another (``watch --sequential``)."""
    return process_cruise(CruiseStore(store), dives, model=model_path)


def process_on_threads(store: str, dives: list[str], model_path: str) -> dict[str, Any]:
    """Process dives on a thread per core of this process, as ``crustflow process`` does by default: no cluster
    started per tick (#18). One section after another on one core, or when numba's threading layer is not
    thread-safe (``crustflow.products.modes``)."""
    from . import modes

    cruise = CruiseStore(store)
    mode = modes.choose(pending_stages=1, pending_dive_s=0.0)
    run_stage = modes.in_threads(cruise, mode.threads) if mode.kind == "threads" else None
    return process_cruise(cruise, dives, model=model_path, run_stage=run_stage)


def train_here(store: CruiseStore, dive: str, cv_dive: str | None, name: str, search: str) -> str:
    """Train as ``crustflow train`` does; returns the stored model's folder."""
    train_model(store, dive, cv_dive=cv_dive, name=name, search=search,
                progress=lambda message: log.debug("train %s: %s", dive, message))
    return str(store.model_path(name))


def trained_model_name(dive: str) -> str:
    """The name of the model ``--train-on DIVE`` trains (found again by a restarted watcher)."""
    return f"watch-{dive}"


@dataclass(frozen=True)
class WatchOptions:
    every_s: float
    process_ready: bool = True
    model: str | None = None           # a name in each store or a model's folder
    train_on: str | None = None        # a labelled dive to train on once it is complete
    cv_dive: str | None = None         # its cross-validation dive (same store)
    search: str = "quick"
    settle_s: float = 2.0              # as `crustflow ingest --settle`
    lock_wait_s: float = 60.0          # wait for another ingest holding the store's write lock
    backoff_max_s: float = 3600.0
    pid: int | None = None             # the pid the heartbeat names (default: this process)
    claim: bool = True                 # hold each store's watch lock: one watcher per store


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, CrustflowError) else f"unexpected {type(exc).__name__}: {text}"


def _log_failure(what: str, exc: BaseException) -> None:
    """One line; the traceback at debug only (``--verbose``)."""
    log.error("%s: %s", what, _one_line(exc))
    log.debug("%s: traceback", what, exc_info=exc)


def up_to_date(store: CruiseStore, dive: str, model_path: str) -> bool:
    """Every stage of every section done with the current inputs and model, and the dive's maps written
    (what ``crustflow process`` would skip): no need to start a run."""
    model_ref = model_id(load_model(store, model_path))
    for k in range(store.n_sections(dive)):
        for stage in layout.STAGES:
            record = read_record(store, dive, stage, k)
            if not record or record["status"] != "done" or record["key"] != current_key(store, dive, k, stage, model_ref):
                return False
    return (store.path / layout.maps(dive) / "zarr.json").exists()


class Watcher:
    """The watch loop's state between ticks: the stores it holds and the model it trained."""

    def __init__(self, incoming: str | Path, store: str | Path, options: WatchOptions, *,
                 process: ProcessRun = process_here, train: Train = train_here, clock: Callable[[], float] = time.time):
        self.incoming, self.store, self.options = Path(incoming), Path(store), options
        self.process, self.train, self.clock = process, train, clock
        self.started = clock()
        self.ticks = 0
        self.trained: str | None = None            # the --train-on model, once trained (any store of the folder)
        self._locks: dict[Path, StoreLock] = {}

    # --- one tick -------------------------------------------------------------
    def tick(self) -> list[dict[str, Any]]:
        """Ingest, train, process what is due; one log line per store. Never raises a per-dive failure."""
        self.ticks += 1
        try:
            pairs = cruise_stores(self.incoming, self.store)
        except Exception as exc:                # noqa: BLE001 - the incoming folder is unreadable or empty for now
            _log_failure(f"{self.incoming}", exc)
            return []
        lines = []
        for cruise_dir, store_path in pairs:
            if not self._claim(store_path):
                continue
            try:
                line = self._tick_store(cruise_dir, store_path)
            except Exception as exc:            # noqa: BLE001 - e.g. a --model that is no model name, a full disk
                _log_failure(f"{store_path.name}: tick failed", exc)
                continue
            if line is not None:
                lines.append(line)
        return lines

    def _tick_store(self, cruise_dir: Path, store_path: Path) -> dict[str, Any] | None:
        files = {"ingested": 0, "pending": 0, "quarantined": 0}
        try:
            report = ingest_cruise(cruise_dir, store_path, settle_s=self.options.settle_s,
                                   wait_s=self.options.lock_wait_s)
            files = {"ingested": len(report.ingested), "pending": len(report.pending),
                     "quarantined": len(report.quarantined)}
        except Exception as exc:                # noqa: BLE001 - a failed ingest is logged; the loop goes on
            _log_failure(f"{store_path.name}: ingest failed", exc)
        try:
            store = CruiseStore(store_path)
        except CrustflowError:
            return None                         # nothing ingested yet: no store to process or beat into
        processed_now = self._process_store(store) if self.options.process_ready else 0
        dives = read_watch_state(store)["dives"]
        line = {"store": store_path.name, **files, "processed": processed_now,
                **{key: sum(d["state"] == state for d in dives.values())
                   for key, state in (("dives_processed", PROCESSED), ("waiting", WAITING_FOR_MODEL), ("failed", FAILED))}}
        log.info("%s: files %d ingested, %d pending, %d quarantined; dives %d processed (%d now), "
                 "%d waiting for a model, %d failed", line["store"], line["ingested"], line["pending"],
                 line["quarantined"], line["dives_processed"], line["processed"], line["waiting"], line["failed"])
        self._beat(store, "sleeping", last_tick=line)
        return line

    # --- the model ------------------------------------------------------------
    def _model(self, store: CruiseStore, state: dict[str, Any], complete: list[str]) -> tuple[str | None, str]:
        """The model folder to process with, or None and why not."""
        if self.options.train_on:
            return self._trained_model(store, state, complete)
        try:
            return resolve_model(store, self.options.model), ""
        except NoModelError as exc:
            return None, str(exc)

    def _trained_model(self, store: CruiseStore, state: dict[str, Any], complete: list[str]) -> tuple[str | None, str]:
        dive, cv_dive = self.options.train_on, self.options.cv_dive
        name = trained_model_name(dive)
        if (store.model_path(name) / "zarr.json").exists():
            return str(store.model_path(name)), ""
        if self.trained:
            return self.trained, ""
        missing = [d for d in (dive, cv_dive) if d and d not in complete]
        if missing:
            return None, f"training on {dive} once {' and '.join(missing)} {'is' if len(missing) == 1 else 'are'} complete"
        inputs = "|".join(inputs_key(store, d) for d in (dive, cv_dive) if d)
        last = state.get("training")
        if last and last["inputs"] == inputs and self.clock() < last["next_try"]:
            return None, f"training on {dive} failed: {last['error']} (next try in {last['next_try'] - self.clock():.0f} s)"
        self._beat(store, f"training on {dive}")
        log.info("%s: training on %s%s (search %s)", store.path.name, dive, f", cross-validating on {cv_dive}" if cv_dive
                 else "", self.options.search)
        try:
            self.trained = self.train(store, dive, cv_dive, name, self.options.search)
        except Exception as exc:                # noqa: BLE001 - recorded with its backoff, the loop goes on
            attempts = (last["attempts"] if last and last["inputs"] == inputs else 0) + 1
            delay = backoff_s(attempts, self.options.every_s, self.options.backoff_max_s)
            _log_failure(f"{store.path.name}: training on {dive} failed (attempt {attempts}, retry in {delay:.0f} s)", exc)
            state["training"] = {"inputs": inputs, "error": _one_line(exc), "attempts": attempts,
                                 "next_try": self.clock() + delay, "exit_code": int(exit_code(exc))}
            write_watch_state(store, state)
            return None, f"training on {dive} failed: {_one_line(exc)}"
        state["training"] = None
        log.info("%s: trained model %s", store.path.name, name)
        return self.trained, ""

    # --- the dives ------------------------------------------------------------
    def _process_store(self, store: CruiseStore) -> int:
        """Process every due complete dive; returns how many were processed now."""
        state = read_watch_state(store)
        manifest = store.manifest()
        complete = sorted(d for d, info in manifest["dives"].items() if info["complete"])
        model_path, why = self._model(store, state, complete)
        processed = 0
        for dive in complete:
            entry, inputs = state["dives"].get(dive), inputs_key(store, dive)
            if model_path is None:
                if not entry or entry["state"] != WAITING_FOR_MODEL or entry.get("reason") != why:
                    log.warning("%s: complete, waiting for a model (%s)", dive, why)
                state["dives"][dive] = {"state": WAITING_FOR_MODEL, "reason": why, "inputs": inputs, "model": None,
                                        "at": self.clock()}
                continue
            mkey = model_key(model_path)
            if not self._due(entry, inputs, mkey):
                continue
            state["dives"][dive] = self._process_dive(store, state, dive, model_path, entry, inputs, mkey)
            processed += state["dives"][dive]["state"] == PROCESSED
            write_watch_state(store, state)
        write_watch_state(store, state)
        return processed

    def _due(self, entry: dict[str, Any] | None, inputs: str, mkey: str | None) -> bool:
        if entry is None or entry.get("inputs") != inputs or entry.get("model") != mkey:
            return True
        return entry["state"] in (FAILED, INTERRUPTED, PROCESSING) and self.clock() >= entry.get("next_try", 0.0)

    def _process_dive(self, store: CruiseStore, state: dict[str, Any], dive: str, model_path: str,
                      entry: dict[str, Any] | None, inputs: str, mkey: str | None) -> dict[str, Any]:
        same = entry and entry.get("inputs") == inputs and entry.get("model") == mkey
        attempts = entry.get("attempts", 0) if same and entry["state"] in (FAILED, INTERRUPTED, PROCESSING) else 0
        base = {"inputs": inputs, "model": mkey, "model_path": model_path, "at": self.clock()}
        try:
            if up_to_date(store, dive, model_path):
                return {**base, "state": PROCESSED, "note": "already processed with these inputs and this model"}
            state["dives"][dive] = {**base, "state": PROCESSING, "attempts": attempts}
            write_watch_state(store, state)
            log.info("%s: processing with %s", dive, Path(model_path).name)
            with self._beating(store, f"processing {dive}"):
                result = self.process(str(store.path), [dive], model_path)
        except NoModelError as exc:             # the model went away between finding and loading it
            log.warning("%s: complete, waiting for a model (%s)", dive, exc)
            return {**base, "state": WAITING_FOR_MODEL, "reason": str(exc), "model": None}
        except Exception as exc:                # noqa: BLE001 - a failed dive is recorded, the loop goes on
            return self._failed(dive, base, attempts, _one_line(exc), int(exit_code(exc)), exc)
        except BaseException:                   # Ctrl-C or SIGTERM: say so for the next watcher, then stop
            state["dives"][dive] = {**base, "state": INTERRUPTED, "attempts": attempts, "next_try": 0.0}
            write_watch_state(store, state)
            log.warning("%s: processing interrupted; the next watcher resumes it", dive)
            raise
        if result["failures"]:
            first = result["failures"][0]
            message = (f"{len(result['failures'])} section stage(s) failed, first {first['stage']} section "
                       f"{first['section']}: {first['error']} (`crustflow status` lists them)")
            return self._failed(dive, base, attempts, message, int(ExitCode.SECTION_FAILED), None)
        c = result["counts"]
        log.info("%s: processed (%d sections: %d computed, %d already done)", dive, result["sections"], c["done"],
                 c["skipped"])
        return {**base, "state": PROCESSED}

    def _failed(self, dive: str, base: dict[str, Any], attempts: int, message: str, code: int,
                exc: BaseException | None) -> dict[str, Any]:
        attempts += 1
        delay = backoff_s(attempts, self.options.every_s, self.options.backoff_max_s)
        log.error("%s: processing failed (attempt %d; retried when its files or the model change, else in %.0f s): %s",
                  dive, attempts, delay, message)
        if exc is not None:
            log.debug("%s: traceback", dive, exc_info=exc)
        return {**base, "state": FAILED, "error": message, "exit_code": code, "attempts": attempts,
                "next_try": self.clock() + delay}

    # --- stores, heartbeat, stop ----------------------------------------------
    def claim(self, store_path: Path) -> None:
        """Hold the store's watch lock (:class:`StoreLockedError` when another watcher has it)."""
        if self.options.claim and store_path not in self._locks:
            lock = StoreLock(store_path, what="watch")
            lock.__enter__()
            self._locks[store_path] = lock

    def _claim(self, store_path: Path) -> bool:
        try:
            self.claim(store_path)
        except StoreLockedError as exc:
            _log_failure(f"{store_path.name}: skipped", exc)
            return False
        return True

    def _beat(self, store: CruiseStore, what: str, last_tick: dict[str, Any] | None = None) -> None:
        if last_tick is None:
            last_tick = (read_heartbeat(store) or {}).get("last_tick")
        write_heartbeat(store, pid=self.options.pid or os.getpid(), started=self.started, every_s=self.options.every_s,
                        incoming=str(self.incoming), state=what, tick=self.ticks, last_tick=last_tick, now=self.clock())

    @contextlib.contextmanager
    def _beating(self, store: CruiseStore, what: str):
        """Beat now and then every interval (at least every ``BEAT_DURING_RUN_S``) while a long run works, so
        that ``status`` on another host does not take a watcher deep in a dive for dead."""
        stop = threading.Event()
        period = min(max(self.options.every_s, 1.0), BEAT_DURING_RUN_S)

        def beat():
            while not stop.wait(period):
                with contextlib.suppress(CrustflowError, OSError):
                    self._beat(store, what)

        self._beat(store, what)
        thread = threading.Thread(target=beat, name="crustflow-heartbeat", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()

    def close(self) -> None:
        """Say "stopped" in every store's heartbeat and release the watch locks."""
        for store_path, lock in list(self._locks.items()):
            with contextlib.suppress(CrustflowError, OSError):
                self._beat(CruiseStore(store_path), "stopped")
            lock.__exit__(None, None, None)
        self._locks.clear()


# --- the loop ---------------------------------------------------------------------
def run(watcher: Watcher, *, ticks: int | None = None, sleep: Callable[[float], None] = time.sleep) -> None:
    """Tick every ``every_s`` until Ctrl-C or SIGTERM (or ``ticks`` ticks), then stop cleanly."""
    with sigterm_stops() as stop:
        try:
            while (ticks is None or watcher.ticks < ticks) and not stop.requested:
                started = time.monotonic()
                watcher.tick()
                if not stop.requested:
                    sleep(max(0.0, watcher.options.every_s - (time.monotonic() - started)))
            if stop.requested:
                log.info("stopping (%s)", stop.why)
        except BaseException as exc:            # Ctrl-C, SIGTERM, or what a run raised for them
            if not stop.stops(exc):
                raise
            log.info("stopping (%s)", stop.why)
        finally:
            watcher.close()
            stopped()
