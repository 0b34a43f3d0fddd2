"""Every path inside a cruise store, in one place (documented for users in ``stores/README.md``).

Group paths are relative to the store root (zarr groups); file paths are ``pathlib.Path`` under it.
Nothing else in crustflow spells a store path: it asks this module.
"""
from __future__ import annotations

from pathlib import Path

LAYOUT = "crustflow-store/1"
PART_KINDS = ("meta", "nav", "points", "pings", "labels")
STAGES = ("visual", "acoustic", "fusion")

MANIFEST = "manifest.json"
STAT_CACHE = "_cache/stat.json"
QUARANTINE = "quarantine"
MODELS = "models"
RESULTS = "results"
RECORDS = "records"
FIGURES = "figures"
WATCH = "watch"
SCRATCH = "_scratch"


def part(dive: str | None, kind: str, stem: str, key: str) -> str:
    """Group of an immutable input part: ``dives/<dive>/<kind>/<stem>-<key>`` (``cruise/<kind>/...`` without a dive)."""
    base = f"dives/{dive}/{kind}" if dive else f"cruise/{kind}"
    return f"{base}/{stem}-{key}"


def part_globs() -> list[str]:
    """Glob patterns (from the root) matching every input part group."""
    return [f"dives/*/{kind}/*" for kind in PART_KINDS] + ["cruise/samples/*"]


def quarantine_copy(root: Path, dive: str | None, name: str, sha: str) -> Path:
    return root / QUARANTINE / (dive or "_cruise") / f"{name}.{sha[:12]}"


def result(dive: str, stage: str, section: int, what: str | None = None) -> str:
    """Group of a section's result: ``results/<dive>/<stage>/s<k>`` (visual) or ``.../s<k>/<what>``."""
    group = f"{RESULTS}/{dive}/{stage}/s{section:05d}"
    return f"{group}/{what}" if what else group


def scratch(root: Path) -> Path:
    """Folder of groups being written (each then takes its place in one rename); what a killed run left is
    removed by the next (``CruiseStore.prepare_results``)."""
    return root / SCRATCH


def frames(dive: str) -> str:
    """Parent group of a dive's acoustic frames."""
    return f"{RESULTS}/{dive}/acoustic/frames"


def frame(dive: str, index: int) -> str:
    """Group of one acoustic frame's intermediate frames (CSD, signal region, spatial frame), written once for
    the sections that share the frame: ``results/<dive>/acoustic/frames/f<j>``."""
    return f"{frames(dive)}/f{index:05d}"


def stage_results(dive: str, stage: str) -> str:
    """Parent group of a stage's section results of a dive."""
    return f"{RESULTS}/{dive}/{stage}"


def maps(dive: str) -> str:
    """Group of a dive's 0.5 m maps."""
    return f"{RESULTS}/{dive}/maps"


def block(root: Path, name: str | None = None) -> Path:
    """Folder of the block estimates (``crustflow block``), or of the one named after its polygon."""
    out = root / RESULTS / "block"
    return out / name if name else out


def summary(root: Path) -> Path:
    """The cruise summary (written by ``crustflow.products.summary`` only)."""
    return root / RESULTS / "summary.json"


def product_record(root: Path, what: str, dive: str | None = None) -> Path:
    """Record of a product made from the section results (a dive's ``maps``, the cruise ``summary``): the key
    of what it was made from, so that a rerun with nothing new leaves it as it is."""
    return root / RESULTS / (dive or ".") / f"{what}.record.json"


def record(root: Path, dive: str, stage: str, section: int) -> Path:
    return Path(root).joinpath(RECORDS, dive, stage, f"s{section:05d}.json")          # one join (#18)


def records(root: Path, dive: str | None = None, stage: str | None = None) -> Path:
    out = root / RECORDS
    if dive:
        out = out / dive
    if stage:
        out = out / stage
    return out


def model_card(root: Path, model_id: str) -> Path:
    """The copy of the attributes of a model the store's dives were classified with (its id ``name@created``,
    hashed: the id holds ':' and '+')."""
    import hashlib

    return root / RESULTS / "model_cards" / f"{hashlib.sha256(model_id.encode()).hexdigest()[:16]}.json"


def models(root: Path) -> Path:
    return root / MODELS


def model(root: Path, name: str) -> Path:
    return root / MODELS / name


def model_figures(root: Path, name: str) -> Path:
    return root / FIGURES / MODELS / name


def lock(root: Path, what: str) -> Path:
    """Lock file of the ingest writers (``.lock``) or of another kind of run (``.<what>.lock``)."""
    return root / (".lock" if what == "ingest" else f".{what}.lock")


def watch_heartbeat(root: Path) -> Path:
    """The watcher's heartbeat: its pid, host and the time of its last tick (``crustflow status`` reads it)."""
    return root / WATCH / "heartbeat.json"


def watch_dives(root: Path) -> Path:
    """The watcher's state of each complete dive: processed, waiting for a model, failed (with its retry)."""
    return root / WATCH / "dives.json"
