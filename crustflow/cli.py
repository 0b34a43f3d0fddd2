"""The ``crustflow`` command line."""
from __future__ import annotations

import datetime
from pathlib import Path
from typing import Optional

import enum

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from . import __version__
from .errors import CrustflowError, ExitCode, IncompleteDataError, StoreError, exit_code

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
LogLevel = enum.Enum("LogLevel", {name: name for name in LOG_LEVELS}, type=str)
Search = enum.Enum("Search", {"quick": "quick", "full": "full"}, type=str)
_log = {"level": "WARNING", "chosen": False}

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Maps and inventories of cobalt-rich manganese crust from AUV/ROV survey data.")
console = Console(soft_wrap=True)
err_console = Console(stderr=True, soft_wrap=True)


def _version(value: bool) -> None:
    if value:
        console.print(f"crustflow {__version__}")
        raise typer.Exit()


@app.callback()
def main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                      help="Print the version and exit."),
         log_level: Optional[LogLevel] = typer.Option(None, "--log-level", case_sensitive=False,
                                                      help="Level of crustflow's, Prefect's and dask's logs (default WARNING)."),
         verbose: bool = typer.Option(False, "-v", "--verbose", help="Log at INFO (Prefect's task runs, the cluster)."),
         quiet: bool = typer.Option(False, "-q", "--quiet", help="Print only errors (and --json output).")) -> None:
    """crustflow: ingest ship data, classify the seafloor, measure crust thickness, estimate tonnes.

    Exit codes: 0 done, 1 a bug (not a crustflow error), 2 bad input or usage, 3 incomplete or doubtful
    data (a dive not fully processed, files quarantined, a block estimate with warnings), 4 a section failed."""
    import logging
    import os

    from .products.lifecycle import one_malloc_arena

    one_malloc_arena()          # before any thread starts: the section threads share one malloc arena (#18)
    level = (log_level.value if log_level else ("INFO" if verbose else "ERROR" if quiet else "WARNING")).upper()
    _log.update(level=level, chosen=bool(log_level or verbose or quiet))
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger().setLevel(level)
    if _log["chosen"]:
        os.environ["PREFECT_LOGGING_LEVEL"] = level            # Prefect reads it when it starts
    console.quiet = quiet


def _fail(exc: Exception, code: int | None = None) -> None:
    err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)   # [dive] is text
    raise typer.Exit(code=int(code or (exit_code(exc) if isinstance(exc, CrustflowError) else ExitCode.BAD_INPUT)))


def _check_scheduler(address: str | None, timeout_s: float = 10.0) -> None:
    """A ``tcp://HOST:PORT`` scheduler must answer within ``timeout_s``, before any data is read."""
    import socket
    from urllib.parse import urlparse

    if not address or "://" not in address:
        return
    url = urlparse(address)
    try:
        with socket.create_connection((url.hostname, url.port or 8786), timeout=timeout_s):
            pass
    except (OSError, ValueError) as exc:
        _fail(CrustflowError(f"--scheduler {address}: no dask scheduler answers there within {timeout_s:g} s ({exc})"))


def _call(fn, *args, **kwargs):
    """Run a library call; a CrustflowError (or a file system's OSError) becomes a clear message and the exit
    code of its kind."""
    try:
        return fn(*args, **kwargs)
    except CrustflowError as exc:
        _fail(exc)
    except OSError as exc:       # a store on a read-only or full file system: one line, not a traceback
        _fail(CrustflowError(f"{exc.filename or 'store'}: {exc.strerror or exc}"))


def _printed_json(facts, as_json: bool) -> bool:
    from .products.completeness import dumps_strict

    if as_json:                                       # printed also with -q: it is the output asked for
        quiet, console.quiet = console.quiet, False
        console.print_json(dumps_strict(facts))       # strict JSON: null, never a bare NaN
        console.quiet = quiet
    return as_json


@app.command()
def simulate(out: Path = typer.Argument(..., help="Folder to write <cruise>/ (ship files) and <cruise>-truth/ into."),
             cruise: str = typer.Option("SIM01", "--cruise", help="Cruise id."),
             dives: int = typer.Option(2, min=1, max=50, help="Number of dives (every third is an ROV dive)."),
             minutes: float = typer.Option(5.0, min=0.1, max=600, help="Length of each dive in minutes."),
             seed: int = typer.Option(0, help="Seed: the same seed gives the same bytes."),
             decimate: int = typer.Option(1, min=1, max=64, help="Keep every K-th laser point across track."),
             labels: bool = typer.Option(False, "--labels", help="Write expert labels for the first two dives."),
             drift: float = typer.Option(0.0, min=0.0, help="Dead-reckoning drift of the logged track, m per hour."),
             noise: float = typer.Option(None, min=0.0, help="Acoustic receiver noise, ADC counts (1 sigma); "
                                                             "default: the scenario's (60, hard 120)."),
             scenario: str = typer.Option("default", help="Simulation scenario: 'default' or 'hard' (steep, noisy, "
                                                           "thick crust with a weak interface, pose faults)."),
             block_transects: int = typer.Option(0, "--block-transects", min=0, max=50,
                                                 help="Fly N dives as parallel transects across a block (overrides "
                                                      "--dives); write its polygon and truth (0: crossing dives)."),
             block_spacing: float = typer.Option(20.0, "--block-spacing", min=1.0, help="Block transect spacing, m."),
             ping_format: str = typer.Option("netcdf", "--ping-format", help="Ping files as netcdf (pings/*.nc) or segy "
                                                                            "(pings/*.sgy, with \\[pings.segy] in dive.toml).")
             ) -> None:
    """Write a simulated cruise in the ship formats, with ground truth beside it."""
    import time

    from .simulate import scenario as named_scenario
    from .simulate import simulate_cruise
    from .simulate.block import BlockPlan

    started = time.perf_counter()
    plan = BlockPlan(transects=block_transects, spacing_m=block_spacing) if block_transects else None
    try:
        _, _, acoustics = named_scenario(scenario, seed=seed, noise_counts=noise)
        folder = simulate_cruise(out, cruise, dives=block_transects or dives, minutes=minutes, seed=seed,
                                 decimate=decimate, labels=labels, drift_m_per_h=drift, acoustics=acoustics, block=plan,
                                 scenario=scenario, ping_format=ping_format,
                                 progress=lambda message: console.print(f"  {message}", highlight=False))
    except CrustflowError as exc:
        _fail(exc)
    console.print(f"wrote {folder} and {folder.parent / (folder.name + '-truth')} in {time.perf_counter() - started:.1f} s",
                  highlight=False)


def _defaulted(ctx: typer.Context, option: str) -> bool:
    """Whether ``option`` took its default (not given, nor from an environment variable)."""
    source = ctx.get_parameter_source(option)
    return source is not None and source.name in ("DEFAULT", "DEFAULT_MAP")


@app.command()
def ingest(ctx: typer.Context,
           incoming: Path = typer.Argument(..., help="A cruise folder, or a folder of cruise folders."),
           store: Path = typer.Option(Path("stores/cruise.zarr"), "--store",
                                      help="Store of the cruise (for a folder of cruises: folder of stores <cruise>.zarr)."),
           settle: float = typer.Option(2.0, help="Seconds a file must be unmodified before it is read (dives without COMPLETE)."),
           wait: float = typer.Option(0.0, help="Seconds to wait for another ingest holding the store's lock."),
           follow_symlinks: bool = typer.Option(False, "--follow-symlinks",
                                                help="Read what symbolic links point to (regular files only)."),
           as_json: bool = typer.Option(False, "--json", help="Print the report as JSON.")) -> None:
    """Ingest new and corrected ship files into the cruise store (safe to rerun, safe to kill)."""
    from .stages.ingest import ingest as run_ingest

    def progress(event: str, dive: str, name: str, detail: str) -> None:
        if not as_json:
            colour = {"ingested": "green", "rechecked": "green", "pending": "yellow", "quarantined": "red",
                      "withdrawn": "red"}.get(event, "yellow")
            console.print(f"[{colour}]{event:>11}[/] {escape(dive + '/' if dive else '')}{escape(name)}  {escape(detail)}",
                          highlight=False)

    if _defaulted(ctx, "store") and not as_json:             # no surprise where it went
        of_cruises = incoming.is_dir() and not (incoming / "cruise.toml").exists()
        console.print(f"store {store.resolve()} (the default --store"
                      + ("; for a folder of cruises, the folder of their stores <cruise>.zarr)" if of_cruises else ")"),
                      highlight=False)
    try:
        reports = run_ingest(incoming, store, settle_s=settle, wait_s=wait, progress=progress,
                             follow_symlinks=follow_symlinks)
    except CrustflowError as exc:
        _fail(exc)
    if not _printed_json([r.as_dict() for r in reports], as_json):
        for r in reports:
            console.print(f"{r.store}: {len(r.ingested)} ingested ({len(r.replaced)} replaced), {r.unchanged} unchanged, "
                          f"{len(r.pending)} pending, {len(r.quarantined)} quarantined, {len(r.skipped)} skipped, "
                          f"{len(r.duplicates)} duplicates, {len(r.rechecked)} judged again (a corrected nav, changed constants or checks), "
                          f"{len(r.withdrawn)} withdrawn", highlight=False)
            _print_constants_changed(r.constants_changed)
    quarantined = sum(len(r.quarantined) for r in reports)
    withdrawn = sum(len(r.withdrawn) for r in reports)
    if quarantined:                                   # the store holds less than the ship sent: say so in the code
        err_console.print(f"{quarantined} file(s) quarantined"
                          + (f", {withdrawn} of them corrections whose earlier version is withdrawn from use "
                             "(those dives' data is incomplete)" if withdrawn else "")
                          + ": `crustflow status` lists them", highlight=False)
        raise typer.Exit(code=int(ExitCode.INCOMPLETE))


def _print_constants_changed(changed: dict) -> None:
    """The constants whose values differ from those the store was ingested with (cruise.toml's [constants], or
    another crustflow's defaults), and what that does to the results."""
    if not changed:
        return
    said = "; ".join(f"{name}: {'unset' if old is None else old} -> {'unset' if new is None else new}"
                     for name, (old, new) in changed.items())
    console.print(f"[yellow]constants changed[/] since the store's last ingest: {escape(said)}. `crustflow process` "
                  "recomputes what reads them (the section stages whose constants they are, the maps, the summary: "
                  "README \"What a changed constant recomputes\"); until then `crustflow status` shows those "
                  "sections stale", highlight=False)


def _time(t: float | None) -> str:
    if t is None:
        return "-"
    return datetime.datetime.fromtimestamp(t, datetime.timezone.utc).strftime("%Y-%m-%d %H:%M")


def _stage_cell(counts) -> str:
    """``done`` sections, of them the stale ones in yellow, and the failed ones in red (pending = sections -
    done - failed)."""
    if not counts:
        return "-"
    return (f"{counts['done']}" + (f" [yellow]({counts['stale']} stale)[/]" if counts.get("stale") else "")
            + (f" [red]{counts['failed']} failed[/]" if counts["failed"] else ""))


def _print_stale(d: dict) -> None:
    """A dive's sections done on inputs that changed since, and what to run (the summary lists them as missing)."""
    if not d.get("stale_sections"):
        return
    stages = ", ".join(f"{stage} {c['stale']}" for stage, c in d["stages"].items() if c.get("stale"))
    console.print(f"[yellow]stale[/] {escape(d['dive'])}: {d['stale_sections']} of {d['sections']} sections done on "
                  f"inputs that changed after they were processed ({stages}; a constant in cruise.toml ingested "
                  "again, a re-ingested file, or another crustflow version): run `crustflow process` to compute them "
                  "again (until then `crustflow summary` lists them as missing and exits 3)", highlight=False)


@app.command()
def status(ctx: typer.Context,
           store: Path = typer.Option(Path("stores/cruise.zarr"), "--store", help="The cruise store."),
           as_json: bool = typer.Option(False, "--json", help="Print the same facts as JSON.")) -> None:
    """Per dive: files ingested / pending / quarantined, pings, points, time span, track length, sections, and
    per stage the sections done (of them stale: inputs changed since, `crustflow process` computes them again)
    and failed."""
    from .store import CruiseStore
    from .products.status import store_status

    if _defaulted(ctx, "store") and not (store / "zarr.json").exists():
        _fail(StoreError(f"{store}: not a crustflow store, and it is the default --store: name yours with "
                         "--store (ingest writes one)"))
    facts = _call(lambda: store_status(CruiseStore(store)))
    if _printed_json(facts, as_json):
        return
    table = Table(title=f"cruise {facts['cruise']}  ({facts['crs']}, config {facts['config_hash']}, "
                        f"{facts['samples']} samples)")
    for column in ("dive", "done", "files ok/pend/quar", "points", "pings", "start (UTC)", "minutes", "track m", "sections",
                   "visual", "acoustic", "fusion"):
        table.add_column(column, justify="left" if column == "dive" else "right", no_wrap=True)
    for d in facts["dives"]:
        span = "-" if d["t_start"] is None else f"{(d['t_end'] - d['t_start']) / 60:.1f}"
        table.add_row(d["dive"], "yes" if d["complete"] else "no",
                      f"{d['files_ingested']}/{d['files_pending']}/{d['files_quarantined']}",
                      f"{d['points']:,}", f"{d['pings']:,}", _time(d["t_start"]), span,
                      "-" if d["track_length_m"] is None else f"{d['track_length_m']:.1f}", str(d["sections"]),
                      *(_stage_cell(d["stages"].get(stage)) for stage in ("visual", "acoustic", "fusion")))
    Console(width=max(console.width, 140)).print(table)   # a table is unreadable squeezed into 80 columns
    for d in facts["dives"]:
        for name, reason in d["pending"].items():
            console.print(f"[yellow]pending[/] {escape(d['dive'])}/{escape(name)}: {escape(reason)}", highlight=False)
        for name, reason in d["quarantined"].items():
            if name in d.get("overlaps", {}):     # a copy of data already in: said as such, not as missing data
                console.print(f"[yellow]overlap[/] {escape(d['dive'])}/{escape(name)}: a copy of "
                              f"{escape(d['overlaps'][name])}'s data (ingested, counted once; not missing), left out: "
                              f"{escape(reason)}", highlight=False)
                continue
            console.print(f"[red]quarantined[/] {escape(d['dive'])}/{escape(name)}: {escape(reason)}", highlight=False)
        for name, reason in d.get("skipped", {}).items():
            console.print(f"[yellow]skipped[/] {escape(d['dive'])}/{escape(name)}: {escape(reason)}", highlight=False)
        for name, original in d.get("duplicates", {}).items():
            console.print(f"[yellow]duplicate[/] {escape(d['dive'])}/{escape(name)}: same content as {escape(original)}",
                          highlight=False)
        for f in d["failed_sections"]:
            console.print(f"[red]failed[/] {escape(d['dive'])} section {f['section']} {f['stage']}: {escape(f['error'])}",
                          highlight=False)
        _print_stale(d)
        if d.get("ping_gaps"):
            console.print(f"[yellow]ping gaps[/] {escape(d['dive'])}: {d['ping_gaps']} stretch(es) of navigated track "
                          f"without a ping, the longest {d['longest_ping_gap_s']:.0f} s: a ping file missing? "
                          "(`crustflow summary` says where)", highlight=False)
    for name, reason in {**facts["cruise_pending"], **facts["cruise_quarantined"]}.items():
        console.print(f"[red]cruise file[/] {escape(name)}: {escape(reason)}", highlight=False)
    _print_watch_status(facts)


def _print_watch_status(facts: dict) -> None:
    """Is a watcher alive (its heartbeat), and the dives it waits on or failed."""
    for d in facts["dives"]:
        w = d.get("watch") or {}
        if w.get("state") == "waiting for a model":
            console.print(f"[yellow]waiting for a model[/] {d['dive']}: {escape(str(w.get('reason', '')))}", highlight=False)
        elif w.get("state") in ("failed", "interrupted"):
            retry = f" (attempt {w.get('attempts', 0)}, next try {_time(w['next_try'])} UTC)" if w.get("next_try") else ""
            console.print(f"[red]{w['state']}[/] {d['dive']}: {escape(str(w.get('error', 'stopped while processing')))}{retry}",
                          highlight=False)
    if facts.get("training"):
        console.print(f"[red]training failed[/]: {escape(str(facts['training']['error']))}", highlight=False)
    beat = facts.get("watcher")
    if beat is None:
        console.print("watcher: none has run on this store", highlight=False)
        return
    seen = f"last beat {_time(beat['time'])} UTC ({beat['age_s']:.0f} s ago)"
    if beat["alive"]:
        console.print(f"watcher: [green]alive[/], pid {beat['pid']} on {beat['host']}, every {beat['every_s']:g} s, "
                      f"{beat['state']}; {seen}", highlight=False)
    else:
        how = "stopped" if beat["state"] == "stopped" else f"[red]not running[/] (pid {beat['pid']} gone while {beat['state']})"
        console.print(f"watcher: {how}; {seen}", highlight=False)


@app.command()
def train(store: Path = typer.Option(..., "--store", help="The cruise store."),
          dive: str = typer.Option(..., "--dive", help="Labelled dive A to train and test on."),
          cv_dive: Optional[str] = typer.Option(None, "--cv-dive", help="Labelled dive B for cross-validation."),
          cv_store: Optional[Path] = typer.Option(None, "--cv-store", help="Store holding dive B, if another cruise's."),
          name: Optional[str] = typer.Option(None, "--name", help="Model name (default: a dated id); a model of that name is replaced."),
          search: Search = typer.Option("quick", "--search", help="quick (minutes on 2 cores) or full (the thesis's exhaustive search)."),
          seed: int = typer.Option(0, help="Seed of the split and the random search."),
          scheduler: str = typer.Option("processes", help="Dask scheduler: processes, threads, or a tcp:// address."),
          figures: Optional[Path] = typer.Option(None, help="Folder for the figures (default: STORE/figures/models/NAME)."),
          as_json: bool = typer.Option(False, "--json", help="Print the model's metadata and figures as JSON.")) -> None:
    """Select features and hyper-parameters, train the SVM on dive A, score it, store it as a model."""
    from .products.training_figures import training_figures
    from .stages.training import train_model, training_checks
    from .store import CruiseStore, layout

    _check_scheduler(scheduler)
    if as_json:
        console.quiet = True                          # progress lines would break the JSON
    try:
        cruise_store = CruiseStore(store)
        replacing = bool(name) and cruise_store.model_path(name).exists()       # said once the new one is stored
        model = train_model(cruise_store, dive, cv_dive=cv_dive, cv_store=CruiseStore(cv_store) if cv_store else None, name=name, search=search.value, seed=seed, scheduler=scheduler,
                            progress=lambda message: console.print(f"  {message}", highlight=False))
        folder = figures or layout.model_figures(cruise_store.path, model.metadata["name"])
        paths = training_figures(cruise_store, model, folder)
    except CrustflowError as exc:
        _fail(exc)
    m = model.metadata
    if as_json:
        console.quiet = False
        _printed_json({"model": m, "figures": [str(p) for p in paths]}, True)
        return
    if replacing:
        console.print(f"model {m['name']!r} replaced the earlier model of that name", highlight=False)
    console.print(f"model {m['name']}: {model.kernel}, C={model.C:.3g}, gamma={model.gamma:.3g}, "
                  f"features {', '.join(model.features)}", highlight=False)
    if m["cv_is_test_split"]:
        console.print("[yellow]no --cv-dive: the test split stands in for cross-validation[/]")
    for which in ("train", "test", "cv"):
        s = m["scores"][which]
        console.print(f"  {which:>5}: crust F1 {s['crust_f1']:.3f}  precision {s['crust_precision']:.3f}  "
                      f"recall {s['crust_recall']:.3f}  accuracy {s['accuracy']:.3f}  (n={s['n']})", highlight=False)
    console.print(f"  confusion (cv, rows true crust/nodules/sediment): {m['scores']['cv']['confusion']}", highlight=False)
    console.print(f"  thesis zeta-9 set: CV crust F1 {m['before']['cv']['crust_f1']:.3f} with default parameters, "
                  f"{m['zeta9_tuned']['cv']['crust_f1']:.3f} tuned", highlight=False)
    _print_training_checks(training_checks(m, cruise_store.config()))
    console.print(f"figures: {', '.join(str(p) for p in paths)}", highlight=False)


def _print_training_checks(checks: dict) -> None:
    """The train command's warnings: a candidate CV scores better than the kept model, classes CV does not back."""
    from .classes import code_name

    better = checks["better_on_cv"]
    if better is not None:
        what = ", ".join(str(v) for v in (better.get("kernel"), f"{len(better.get('features', []))} features",
                                          better.get("family")) if v)
        console.print(f"[yellow]warning:[/] the kept model's CV crust F1 is {checks['kept_cv_crust_f1']:.3f}, another "
                      f"candidate's {better['cv_crust_f1']:.3f} ({escape(what)}): the model was chosen on the "
                      f"{checks['selection_split']} split and the CV dive only scores; to choose the feature set on CV "
                      "instead, set selection_split = \"cv\" in cruise.toml's \\[constants] (its CV score is then "
                      "optimistic)", highlight=False)
    on = f"CV dive {checks['validated_on']}" if checks["validated_on"] != "test split" else "test split"
    for weak in checks["weak_classes"]:
        name = code_name(weak["code"])
        if weak["recall_pct"] is None:
            said = f"has no cells on the {escape(on)}: the {name} map is not validated"
        else:
            went = ", ".join(f"{n:,} as {code_name(c)}" for c, n in weak["called"].items())
            said = (f"has a CV recall of {weak['recall_pct']:.0f} % ({weak['n'] - sum(weak['called'].values()):,} of "
                    f"{weak['n']:,} cells; {went}): the {name} map is largely wrong")
        crust = ""
        if weak["code"] != 0 and checks["crust_recall_pct"] is not None and checks["crust_precision_pct"] is not None:
            numbers = (f"crust CV recall {checks['crust_recall_pct']:.0f} %, "
                       f"precision {checks['crust_precision_pct']:.0f} %")
            crust = (f"; the crust results (cover, thickness, tonnes) are unaffected: {numbers}" if checks["crust_ok"]
                     else f"; {numbers} (under {checks['crust_ok_pct']:.0f} %: the crust results may be affected too)")
        console.print(f"[yellow]warning:[/] class {name} {said}{crust}", highlight=False)


@app.command()
def models(store: Path = typer.Option(..., "--store", help="The cruise store."),
           as_json: bool = typer.Option(False, "--json", help="Print as JSON.")) -> None:
    """List the stored classifiers, newest first, with their scores."""
    from .store import CruiseStore
    from .stages.training import list_models

    rows = _call(lambda: list_models(CruiseStore(store)))
    if _printed_json(rows, as_json):
        return
    table = Table(title="models (newest first; process uses the first unless --model)")
    for column in ("name", "created", "kernel", "features", "trained on", "cv on", "CV crust F1", "test crust F1"):
        table.add_column(column, no_wrap=True)
    for r in rows:
        table.add_row(r["name"], r["created"] or "-", r["kernel"], str(len(r["features"])), r["training_dive"] or "-",
                      (r["cv_dive"] or "test split") if not r["cv_is_test_split"] else "test split",
                      f"{r['cv_crust_f1']:.3f}", f"{r['test_crust_f1']:.3f}")
    Console(width=max(console.width, 140)).print(table)


@app.command()
def process(store: Path = typer.Option(..., "--store", help="The cruise store."),
            dive: Optional[list[str]] = typer.Option(None, "--dive", help="Dive(s) to process (default: all)."),
            model: Optional[str] = typer.Option(None, "--model", help="Model name or path (default: the newest)."),
            scheduler: Optional[str] = typer.Option(None, "--scheduler", envvar="CRUSTFLOW_DASK_SCHEDULER",
                                                    help="A running dask scheduler (tcp://HOST:PORT); default: a "
                                                         "thread per core of this process (--workers N starts a "
                                                         "local cluster instead)."),
            workers: Optional[int] = typer.Option(None, "--workers", min=1,
                                                  help="Workers of the local cluster (starts one whatever the size)."),
            rerun_failed: bool = typer.Option(True, "--rerun-failed/--skip-failed",
                                              help="Retry sections whose last run failed (default), or leave them."),
            sequential: bool = typer.Option(False, "--sequential",
                                            help="Run the sections one after another in this process, without "
                                                 "Prefect or dask (for debugging)."),
            as_json: bool = typer.Option(False, "--json", help="Print the run's counts, failures and summary as JSON."),
            allow_partial: bool = typer.Option(False, "--allow-partial",
                                               help="Exit 0 even when the summary stands on incomplete data."),
            prefect: Optional[bool] = typer.Option(None, "--prefect/--no-prefect",
                                                   help="Run as the Prefect flow `process` (default when "
                                                        "PREFECT_API_URL names a server; without one, a temporary "
                                                        "server for the run), or straight on dask.")) -> None:
    """Per section: cells and classes (visual), thickness per ping (acoustic), thickness, cover and mass
    maps (fusion); then the dives' 0.5 m maps and the cruise summary: on threads of this process by default
    (a thread per core), on a local dask cluster with --workers N, on a running dask scheduler with
    --scheduler, or as the Prefect flow `process` with --prefect or when a Prefect server is configured.
    Sections already done with the same inputs, config and model are skipped; when nothing is left to do, no
    cluster is started. On 2 cores the threads were faster than a local cluster at every dive length
    measured; the output says which way a run goes."""
    import os

    from .pipeline import pending_work
    from .products import modes
    from .products.summary import process_cruise
    from .store import CruiseStore

    _check_scheduler(scheduler)                                    # fail fast, before any data is read
    cruise_store = _call(CruiseStore, store)
    # fail fast on a bad model, and decide from the records alone whether a cluster is needed at all
    stages, dive_s = (0, 0.0) if sequential else _call(pending_work, cruise_store, dive or None, model)
    mode = modes.choose(pending_stages=stages, pending_dive_s=dive_s, sequential=sequential,
                        cluster_asked=bool(scheduler or workers or prefect or (prefect is None and os.environ.get("PREFECT_API_URL"))))
    if mode.automatic:                                               # an automatic choice is said
        console.print(f"running {mode.why}", highlight=False)
    if as_json:
        console.quiet = True
    with _section_progress(cruise_store, dive or None) as advance:
        if mode.kind != "cluster":
            run_stage = modes.in_threads(cruise_store, mode.threads) if mode.kind == "threads" else None
            result = _call(process_cruise, cruise_store, dive or None, model=model, rerun_failed=rerun_failed,
                           progress=advance, run_stage=run_stage)
        else:
            _quiet_prefect()
            from flows.process import run_process

            _quiet_dask()

            result = _call(run_process, str(store), dive or None, model=model, scheduler=scheduler, workers=workers,
                           rerun_failed=rerun_failed, progress=advance, prefect=prefect)
    if as_json:
        console.quiet = False
        _printed_json({k: result.get(k) for k in ("sections", "counts", "failures", "summary")}, True)
        if result["failures"]:
            raise typer.Exit(code=int(ExitCode.SECTION_FAILED))
        _exit_if_partial(result["summary"] or {}, allow_partial, quiet=True)
        return
    _report_process(result)
    _exit_if_partial(result["summary"] or {}, allow_partial)


def _quiet_dask() -> None:
    """Prefect's logging set-up lets every distributed INFO line through; the cluster's start and stop
    are not news."""
    import logging

    level = _log["level"] if _log["chosen"] else "WARNING"           # --log-level, -v and -q decide when given
    for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core",
                 "distributed.http.proxy", "distributed.worker"):
        logging.getLogger(name).setLevel(level)
    if not _log["chosen"]:      # a worker slow to exit at the end of the run is killed: the run is over, not news
        logging.getLogger("distributed.nanny").addFilter(
            lambda record: not record.getMessage().startswith("Worker process still alive after"))


def _quiet_prefect(verbose: bool = False) -> None:
    """Prefect logs every task run at INFO; the progress bar says the same in one line. A crustflow error
    raised in a flow is printed once, by the CLI: Prefect's traceback of it is debug (``--verbose``) only."""
    import os

    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")     # no network at sea
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")
    from flows.logs import demote_crustflow_errors

    demote_crustflow_errors(show_debug=verbose)


def _section_progress(store, dives):
    """A progress bar over every stage of every section: done / total, rate, ETA."""
    from contextlib import contextmanager

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from .pipeline import plan
    from .store.layout import STAGES

    @contextmanager
    def bar():
        total = len(_call(plan, store, dives)) * len(STAGES)
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
        # no redirection of stdout/stderr: the flow's context is pickled for the dask workers, and rich's
        # redirecting proxy holds a lock that cannot be
        with Progress(*columns, console=console, transient=False, redirect_stdout=False,
                      redirect_stderr=False) as progress:
            task = progress.add_task("sections", total=total, rate="")

            def advance(record):
                progress.advance(task)
                elapsed = progress.tasks[task].elapsed or 0.0
                done = progress.tasks[task].completed
                what = "skipped" if record.get("skipped") else record["status"]
                progress.update(task, description=f"{record['stage']:>8} {record['dive']} s{record['section']:05d} {what}",
                                rate=f"{done / elapsed:.2f}/s" if elapsed > 0 else "")
            yield advance

    return bar()


def _exit_if_partial(facts: dict, allow_partial: bool, *, quiet: bool = False) -> None:
    """Say what an incomplete summary stands on, and exit 3 unless ``--allow-partial`` (issue #15)."""
    from .products.completeness import exit_code

    if facts.get("complete", False):
        return
    if not quiet:
        missing = facts.get("missing", [])
        err_console.print(f"[bold yellow]incomplete:[/] this estimate stands on partial data ({len(missing)} missing); "
                          "`missing` in `crustflow summary --json` lists them all", highlight=False)
        for m in missing[:20]:
            where = m.get("file") or (f"section {m['section']}" if "section" in m else "")
            held = f" ({m['held']:,} {m.get('kind') or 'items'})" if m.get("held") else ""
            place = " ".join(p for p in (str(m.get("dive") or "cruise"), where) if p)
            err_console.print(f"  {escape(place)}: {escape(m['what'])}{held}: {escape(str(m['reason']))}", highlight=False)
    code = exit_code(facts, allow_partial=allow_partial)
    if code:
        raise typer.Exit(code=code)


def _report_process(result) -> None:
    c = result["counts"]
    console.print(f"{result['sections']} sections x 3 stages: {c['done']} computed, {c['skipped']} already done, "
                  f"{c['failed']} failed", highlight=False)
    for f in result["failures"]:
        err_console.print(f"[red]failed[/] {escape(f['dive'])} section {f['section']} {f['stage']}: {escape(f['error'])}", highlight=False)
    if result["failures"]:
        err_console.print("the summary needs every section: fix the data and run `crustflow process` again "
                          "(`crustflow status` lists the failures)")
        raise typer.Exit(code=int(ExitCode.SECTION_FAILED))
    console.print(cruise_line(result["summary"]) + " (`crustflow summary` for the tables)", highlight=False)


def _num(value, digits: int) -> str:
    """A summary's number, "–" when unknown (null in the strict summary)."""
    return "–" if value is None or value != value else f"{value:.{digits}f}"


def _pm(value, spread, digits: int) -> str:
    """``value ± spread`` of a summary, "–" for what is unknown."""
    return f"{_num(value, digits)} ± {_num(spread, digits)}"


def _share(value, relative_pct) -> str:
    """``± value x relative_pct %`` of a budget row, "–" where either is unknown."""
    known = value is not None and value == value and relative_pct is not None
    return f"± {_num(value * relative_pct / 100 if known else None, 2)} ({_num(relative_pct, 1)} %)"


def cruise_line(s: dict) -> str:
    """The cruise estimate in one line (``process`` and ``summary`` print it): area, cover, thickness with the
    crust pings it was measured on, total."""
    return (f"cruise: {_num(s['area_m2']['mean'], 1)} m2, cover {_num(s['cover_pct']['mean'], 1)} %, thickness "
            f"{_num(s['thickness_mm']['mean'], 1)} mm{thickness_pings(s.get('pings'))}, "
            f"{_num(s['mass_t']['value'], 2)} ± {_num(s['mass_t']['uncertainty'], 2)} t")


def thickness_pings(pings: dict | None) -> str:
    """How many crust pings the thickness stands on (the summary's ``pings``): " (measured on 981 of 6,180 crust
    pings, 16 %)". The mean thickness is that of the measured pings alone: a low share is the first thing to
    know of it. "" without the counts."""
    if not pings or pings.get("on_crust") is None or pings.get("with_thickness") is None:
        return ""
    measured, crust = pings["with_thickness"], pings["on_crust"]
    if not crust:
        return " (no crust ping to measure it on)"
    return f" (measured on {measured:,} of {crust:,} crust pings, {100 * measured / crust:.0f} %)"


@app.command()
def frames(store: Path = typer.Option(..., "--store", help="The cruise store (after `process`)."),
           dive: str = typer.Option(..., "--dive", help="The dive (`crustflow status` lists them)."),
           section: int = typer.Option(0, "--section", min=0, help="Index of the section in the dive (0, 1, ...)."),
           out: Path = typer.Option(Path("figures"), "--out", help="Folder for the PNG figures.")) -> None:
    """Draw a section's acoustic frames: the CSD frame and signal region (Fig. 3-13), the spatial frame
    with the picked interface and the thickness profile (Fig. 3-15)."""
    from .acoustic.figures import frame_steps, spatial_frame
    from .stages.acoustic import open_section_pings
    from .store import CruiseStore

    cruise_store = _call(CruiseStore, store)
    _call(cruise_store.check_section, dive, section)      # a dive or section the store has not is bad input
    try:
        pings = open_section_pings(cruise_store, dive, section).load()
        frame = open_section_pings(cruise_store, dive, section, "frames").load()
    except FileNotFoundError:
        _fail(IncompleteDataError(f"{store}: no acoustic results for {dive} section {section} yet (run `crustflow process`)"))
    except (CrustflowError, KeyError) as exc:
        _fail(CrustflowError(f"{store}: no acoustic results for {dive} section {section} (run `crustflow process`): {exc}"))
    title = f"{dive} section {section}"
    paths = [frame_steps(frame, pings, out / f"{dive}_s{section:05d}_frame.png", title=title),
             spatial_frame(frame, pings, out / f"{dive}_s{section:05d}_spatial.png", title=title)]
    console.print("wrote " + ", ".join(str(p) for p in paths), highlight=False)


def store_radius(facts: dict) -> float:
    return float(facts["config"]["sample_radius_m"])


@app.command()
def summary(store: Path = typer.Option(..., "--store", help="The cruise store (after `process`)."),
            dive: Optional[list[str]] = typer.Option(None, "--dive", help="Dive(s) (default: all)."),
            as_json: bool = typer.Option(False, "--json", help="Print as JSON."),
            allow_partial: bool = typer.Option(False, "--allow-partial",
                                               help="Exit 0 even when the estimate stands on incomplete data.")) -> None:
    """Per-transect and cruise estimates (thesis Tables 4.4 and 4.3) with the uncertainty budget, of the
    processed dives (or --dive). Exits 3 when the estimate stands on incomplete data (a file quarantined,
    pending or skipped, a dive without COMPLETE, a section not done), unless --allow-partial."""
    from .products.summary import cruise_summary
    from .store import CruiseStore, processed_dives

    def facts_of(cruise_store):
        for d in dive or []:                    # a typo is said before any dive's state
            cruise_store.check_dive(d)
        # without --dive: the processed dives, judged complete over every dive of the store (issue #15)
        chosen = dive or processed_dives(cruise_store) or None
        return cruise_summary(cruise_store, chosen, scope=dive or cruise_store.dives())

    facts = _call(lambda: facts_of(CruiseStore(store)))
    if _printed_json(facts, as_json):
        _exit_if_partial(facts, allow_partial, quiet=True)
        return
    table = Table(title="transects (thesis Table 4.4): mean ± variability (1 sd)")
    for column in ("dive", "length m", "area m2", "thickness mm", "cover %", "mass kg/m2", "total t"):
        table.add_column(column, justify="right", no_wrap=True)
    for r in facts["transects"]:
        table.add_row(r["dive"], _num(r["length_m"], 0), _num(r["area_m2"], 1),
                      _pm(r["thickness_mm_mean"], r["thickness_mm_sd"], 1), _pm(r["cover_pct_mean"], r["cover_pct_sd"], 1),
                      _pm(r["mass_kg_m2_mean"], r["mass_kg_m2_sd"], 1), _num(r["total_t"], 2))
    Console(width=max(console.width, 140)).print(table)
    if "budget_linear" in facts:
        budget = Table(title="cruise (thesis Table 4.3): value ± uncertainty, linear sum | root-sum-square")
        for column in ("", "value", "linear", "rss", "samples"):
            budget.add_column(column, justify="right", no_wrap=True)
        s = facts.get("samples_estimate")
        sample_cells = {"thickness_mm": _pm(s["thickness_mean_mm"], s["thickness_mean_uncertainty_mm"], 1) if s else "-",
                        "mass_kg_m2": _pm(s["mass_kg_m2"], s["mass_uncertainty_kg_m2"], 1) if s else "-",
                        "total_t": _pm(s["total_t"], s["total_uncertainty_t"], 2) if s else "-"}
        # mass rows: the one estimate (mean of the window series), not the thesis's product of means
        values = {"mass_kg_m2": facts["mass_kg_m2"]["mean"], "total_t": facts["mass_t"]["value"]}
        for key in ("area_m2", "cover_pct", "thickness_mm", "mass_kg_m2", "total_t"):
            lin, rss = facts["budget_linear"][key], facts["budget_rss"][key]
            value = values.get(key, lin["value"])
            budget.add_row(key, _num(value, 2), _share(value, lin["relative_pct"]), _share(value, rss["relative_pct"]),
                           sample_cells.get(key, "-"))
        Console(width=max(console.width, 140)).print(budget)
        console.print(cruise_line(facts), highlight=False)
        if s:
            console.print(f"{s['n']} samples; {s['samples_needed']} would bring the statistical error under the "
                          f"thickness error", highlight=False)
    _print_intervals(facts)
    for v in facts.get("samples", []):
        console.print(sample_line(v, store_radius(facts)), highlight=False)
    for f in facts.get("samples_far", []):
        console.print(f"sample {escape(f['sample_id'])}: farther than {store_radius(facts):g} m from every transect, "
                      "listed, not used", highlight=False)
    _exit_if_partial(facts, allow_partial)


def _print_intervals(facts: dict) -> None:
    """The total with its three intervals, the cover corrected for the classifier, the crossings rule."""
    m, boot = facts["mass_t"], facts.get("bootstrap") or {}
    # a cruise without a mass has none of them (null): said as unknown, not a crash
    line = (f"total {_num(m['value'], 2)} t: ± {_num(m['uncertainty'], 2)} (linear), "
            f"± {_num(m['uncertainty_rss'], 2)} (rss)")
    if boot.get("interval_t"):
        line += (f", 90 % {boot['interval_t'][0]:.2f}-{boot['interval_t'][1]:.2f} t (block bootstrap, blocks of "
                 f"{boot['block_m']:.1f} m)")
    console.print(line, highlight=False)
    c = facts.get("cover_corrected") or {}
    if c.get("correctable"):
        console.print(f"cover corrected for the classifier: {c['corrected_pct']:.1f} % (90 % {c['interval_pct'][0]:.1f}-"
                      f"{c['interval_pct'][1]:.1f}) against {c['raw_pct']:.1f} % as classified"
                      + (f"; total {facts['total_corrected']['total_t']:.2f} t" if "total_corrected" in facts else ""),
                      highlight=False)
    x = facts.get("crossings")
    if x:
        console.print(f"transect totals add up to {x['transect_sum_t']:.2f} t; the cruise total counts each cell once "
                      "where transects cross", highlight=False)


def sample_line(v: dict, radius_m: float) -> str:
    head = f"sample {v['sample_id']} ({v['thickness_mm']:.1f} mm): {v['verdict']}"
    if v["verdict"] in ("agrees", "disagrees"):
        return (head + f"; {v['n']} pings within {radius_m:g} m, estimate {v['estimate_mm']:.1f} ± {v['se_mm']:.1f} mm, "
                f"difference {v['difference_mm']:+.1f} mm, z {v['z']:+.1f}")
    if v["verdict"] == "too few pings":
        return head + f" ({v['n']} measured within {radius_m:g} m)"
    return head + (f" (nearest ping {v['nearest_ping_m']:.1f} m away)" if v.get("nearest_ping_m") is not None else "")


@app.command()
def report(store: Path = typer.Option(..., "--store", help="The cruise store (after `process`)."),
           out: Path = typer.Option(..., "--out", help="Folder for report.html and its figures/."),
           allow_partial: bool = typer.Option(False, "--allow-partial",
                                              help="Exit 0 even when the estimate stands on partial data."),
           as_json: bool = typer.Option(False, "--json", help="Print what was written as JSON.")) -> None:
    """The survey report: maps, Tables 4.3 and 4.4, sampling, sample validation, a section gallery, the
    classifier and the provenance, as one HTML file that opens from disk, with its figures. On partial data
    the report says so in a banner and the command exits 3 (unless --allow-partial)."""
    import json

    from .store import CruiseStore
    from .report import build_report

    path = _call(build_report, _call(CruiseStore, store), out,
                 progress=lambda m: None if as_json else console.print(f"  drawing {m}", highlight=False))
    facts = json.loads((path.parent / "summary.json").read_text())
    if _printed_json({"report": str(path), "figures": str(path.parent / "figures"),
                      "summary": str(path.parent / "summary.json"), "complete": facts.get("complete", False)}, as_json):
        _exit_if_partial(facts, allow_partial, quiet=True)
        return
    console.print(f"wrote {path} (figures in {path.parent / 'figures'})", highlight=False)
    _exit_if_partial(facts, allow_partial)


def parse_duration(text: str) -> float:
    """``90``, ``90s``, ``5m``, ``2h`` -> seconds."""
    import re

    match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smh]?)\s*", text)
    if not match or float(match.group(1)) <= 0:
        raise typer.BadParameter(f"expected a duration such as 30s, 5m or 1h, got {text!r}")
    return float(match.group(1)) * {"": 1, "s": 1, "m": 60, "h": 3600}[match.group(2)]


@app.command()
def watch(incoming: Path = typer.Argument(..., help="The folder the ship copies dives into (a cruise folder, or a "
                                                    "folder of cruises)."),
          store: Path = typer.Option(..., "--store", help="The store (or folder of stores) to ingest into."),
          every: str = typer.Option("5m", "--every", help="Interval between ingests: 30s, 5m, 1h."),
          process_ready: bool = typer.Option(True, "--process/--no-process",
                                             help="Process each dive when its COMPLETE marker arrives (default)."),
          model: Optional[str] = typer.Option(None, "--model", help="Model name or path (e.g. from an earlier "
                                                                    "cruise's store); default: the store's newest."),
          train_on: Optional[str] = typer.Option(None, "--train-on", help="Labelled dive to train on when it is "
                                                                          "complete; then every dive uses that model."),
          cv_dive: Optional[str] = typer.Option(None, "--cv-dive", help="Its cross-validation dive (same cruise)."),
          search: str = typer.Option("quick", "--search", help="Model search of --train-on: quick or full."),
          sequential: bool = typer.Option(False, "--sequential", help="Process in this process, section after "
                                                                      "section, without Prefect or dask."),
          workers: Optional[int] = typer.Option(None, "--workers", min=1,
                                                help="Process each dive on a local dask cluster of N workers (default "
                                                     "without a Prefect server: a thread per core of this process)."),
          log_file: Optional[Path] = typer.Option(None, "--log-file", help="Append the log here instead of stdout "
                                                                           "(for nohup or systemd)."),
          verbose: bool = typer.Option(False, "--verbose", "-v", help="Tracebacks of failures, and debug lines.")
          ) -> None:
    """Ingest new and re-sent files on an interval, and process each dive when it is complete.

    A failed dive is logged in one line and retried when its files or the model change (else with
    backoff); a complete dive without a model waits for one. Only Ctrl-C or SIGTERM stop it. With
    PREFECT_API_URL set, serves the watcher's tick as a Prefect deployment on that interval (and `process`
    on demand, on a dask cluster); without, runs the same loop in this process, each dive on a thread per core
    (--workers N: on a local cluster)."""
    import logging
    import os

    from .products.lifecycle import log_to

    seconds = parse_duration(every)
    settings = _watch_settings(incoming, model, train_on, cv_dive, search)
    log_to(log_file, verbose)
    _quiet_prefect(verbose)
    _quiet_dask()
    log = logging.getLogger("crustflow.watch")
    if os.environ.get("PREFECT_API_URL"):
        from flows.ingest import watch as serve_watch

        log.info("serving the watcher every %g s on %s (deployments watch/watch-every, process/process-on-demand)",
                 seconds, os.environ["PREFECT_API_URL"])
        _call(serve_watch, str(incoming), str(store), seconds,
              {**settings, "process_ready": process_ready, "sequential": sequential, "workers": workers,
               "log_file": str(log_file.resolve()) if log_file else None, "verbose": verbose})
    else:
        from flows.ingest import watch_without_server

        log.info("watching %s every %g s in this process (pid %d); Ctrl-C or SIGTERM stops", incoming, seconds,
                 os.getpid())
        _call(watch_without_server, str(incoming), str(store), seconds, {**settings, "process_ready": process_ready},
              sequential=sequential, workers=workers)


def _watch_settings(incoming: Path, model, train_on, cv_dive, search: str) -> dict:
    """Check what can be checked before the first tick; the rest is per dive and never stops the watcher."""
    import os

    if not incoming.is_dir():
        _fail(CrustflowError(f"{incoming}: no such folder (the ship's incoming folder, created before watching)"))
    if model and train_on:
        _fail(CrustflowError("--model and --train-on: give one (the model to use, or the dive to train it on)"))
    if cv_dive and not train_on:
        _fail(CrustflowError("--cv-dive needs --train-on"))
    if search not in ("quick", "full"):
        _fail(CrustflowError(f"--search must be quick or full, got {search!r}"))
    if model and ("/" in model or os.sep in model) and not (Path(model) / "zarr.json").exists():
        _fail(CrustflowError(f"--model {model}: not a crustflow model folder (no zarr.json)"))
    return {"model": model, "train_on": train_on, "cv_dive": cv_dive, "search": search}


@app.command()
def export(store: Path = typer.Option(..., "--store", help="The cruise store (after `process`)."),
           dive: list[str] = typer.Option(..., "--dive", help="Dive(s) to export."),
           out: Path = typer.Option(..., "--out", help="Folder to write into (one sub-folder per dive when several)."),
           formats: str = typer.Option("cog,gpkg,csv", "--format", help="Comma-separated: cog (Cloud-Optimized "
                                       "GeoTIFFs), gpkg (a GeoPackage per dive), csv (tables with a .prj)."),
           compress: str = typer.Option("deflate", "--compress", help="COG compression: deflate or zstd."),
           allow_partial: bool = typer.Option(False, "--allow-partial",
                                              help="Exit 0 even when a dive's results stand on partial data."),
           as_json: bool = typer.Option(False, "--json", help="Print what was written as JSON.")) -> None:
    """For GIS: COGs in the dive CRS (class at 0.1 m; cover, thickness and mass per unit area at 0.5 m), a
    GeoPackage (pings, windows, track, samples, labels, outline) and CSV tables with ISO-8601 UTC times. Each
    dive's folder gets completeness.json (what its results stand on), its GeoTIFFs a CRUSTFLOW_COMPLETE tag;
    a dive on partial data makes the command exit 3 (unless --allow-partial). All or nothing: a failure leaves
    the folders as they were."""
    from .products.export import export_dives, parse_formats
    from .products.summary import current_summary, dives_state
    from .stages.fusion import require_processed
    from .store import CruiseStore

    chosen = _call(parse_formats, formats)
    if compress not in ("deflate", "zstd"):
        _fail(CrustflowError(f"--compress: expected deflate or zstd, got {compress!r}"))
    cruise_store = _call(CruiseStore, store)
    for d in dive:                                          # every named dive, before anything is read or written
        _call(cruise_store.check_dive, d)
    for d in dive:
        _call(require_processed, cruise_store, d)
    summary = _call(current_summary, cruise_store)          # once for every dive exported
    written = _call(export_dives, cruise_store, dive, out, formats=chosen, compress=compress, facts=summary)
    facts = dives_state(written)
    if _printed_json(written, as_json):
        _exit_if_partial(facts, allow_partial, quiet=True)
        return
    for w in written:
        console.print(f"{w['dive']} ({w['crs']}): " + ", ".join(Path(f).name for f in w["files"]) +
                      f" in {Path(w['files'][0]).parent}", highlight=False)
    _exit_if_partial(facts, allow_partial)


@app.command()
def block(store: Path = typer.Option(..., "--store", help="The cruise store (after `process`)."),
          polygon: Path = typer.Option(..., "--polygon", help="GeoJSON of the block (one Polygon, cruise CRS)."),
          cell: Optional[float] = typer.Option(None, "--cell", min=0.5, help="Block cell size, m (default 5)."),
          realisations: Optional[int] = typer.Option(None, "--realisations", min=2,
                                                     help="Conditional simulations (default 200)."),
          out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default STORE/results/block/<polygon>)."),
          as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON.")) -> None:
    """Tonnes in a survey block between and around the transects: variograms, kriged maps, conditional
    simulations (P10/P50/P90) and measured/indicated/inferred classes. Exit code 3 when the result carries
    warnings (it stands on doubtful data)."""
    from .stages.block import run_block

    s = _call(run_block, store, polygon, cell_m=cell, realisations=realisations, out=out)
    if not _printed_json(s, as_json):
        sim = s["simulation"]
        console.print(f"block {s['polygon_area_m2']:,.0f} m² in {s['cells_inside']:,} cells of {s['cell_m']:g} m, "
                      f"{s['data']['cells']:,} of them with data: kriged {s['kriged_total_t']:,.1f} t; "
                      f"{sim['realisations']} simulations P10 {sim['p10_t']:,.1f} / P50 {sim['p50_t']:,.1f} / "
                      f"P90 {sim['p90_t']:,.1f} t (mean {sim['mean_t']:,.1f} ± {sim['sd_t']:,.1f})", highlight=False)
        band = s.get("simulation_with_survey_errors")
        if band:
            console.print(f"  with the survey's ±{band['relative_pct']:.1f} % mass error (cover, thickness, density): "
                          f"P10 {band['p10_t']:,.1f} / P90 {band['p90_t']:,.1f} t", highlight=False)
        for name, row in s["classes"].items():
            console.print(f"  {name:>9}: {row['area_m2']:,.0f} m², {row['kriged_t']:,.1f} t", highlight=False)
        if s.get("surveyed_area"):
            console.print(f"  surveyed swaths alone (summary.json): {s['surveyed_area']['mass_t']:,.2f} t on "
                          f"{s['surveyed_area']['area_m2']:,.0f} m²", highlight=False)
        console.print(f"wrote {s['out']}", highlight=False)
    for warning in s["warnings"]:
        err_console.print(f"[yellow]warning:[/] {warning}", highlight=False)
    if s["warnings"]:
        raise typer.Exit(code=int(ExitCode.INCOMPLETE))


if __name__ == "__main__":
    app()
