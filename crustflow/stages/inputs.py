"""What a section's stage is computed from, found without its science: the acoustic frames and the fusion
halo from the logged track, and which model (and which version of it) would classify the cells.

This is what deciding from the records alone needs (``crustflow.pipeline.stage_inputs``): a rerun on a
finished cruise imports none of the stages' science (numba kernels, scipy, scikit-learn) nor dask (#18).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..config import Config
from ..errors import CrustflowError, NoModelError
from ..sections import SectionTable, neighbours, section_table
from ..store import CruiseStore

MODEL_FORMAT = "crustflow-svm/1"
NO_PROBE_NOTE = "no acoustic probe in dive.toml"     # an acoustic record's note where a dive has no lever arm


def frame_table(store: CruiseStore, dive: str, config: Config | None = None) -> SectionTable:
    """The dive's acoustic frames: pieces of ``acoustic_frame_m`` along the logged track (thesis: the
    pings of one section form a frame). They are cut like sections but by their own length, so the
    frames, and hence every ping's thickness, stay the same whatever length the sections of work have."""
    config = config or store.config()

    def cut():
        nav = store.nav_arrays(dive, ("time", "along_track_m"))
        return section_table(dive, nav["time"], nav["along_track_m"], config.acoustic_frame_m)

    return store.memo(("frames", store.nav_part(dive), config.acoustic_frame_m), cut)


def section_neighbours(store: CruiseStore, dive: str, section: int, config: Config) -> list[int]:
    """Sections within ``section_halo_m`` of a section along track (the section itself among them); found for every
    section of the dive at once, once per process (a 1 m fusion section asks for those of each section of its
    batch, #18)."""
    def every() -> tuple[tuple[int, ...], ...]:
        sections = store.section_bounds(dive)
        return tuple(tuple(neighbours(sections.s_start_m, sections.s_end_m, float(start), float(end),
                                      config.section_halo_m))
                     for start, end in zip(sections.s_start_m, sections.s_end_m))

    return list(store.memo(("neighbours", store.nav_part(dive), config.section_halo_m), every)[section])


def model_attrs(path: str | Path) -> dict[str, Any]:
    """The attributes of a stored model (its kind, features and ``metadata``), read without loading it."""
    import zarr

    from ..errors import CrustflowError

    path = Path(path)
    if not (path / "zarr.json").exists():
        raise CrustflowError(f"{path}: not a crustflow model (no zarr.json)")
    attrs = dict(zarr.open_group(str(path), mode="r", zarr_format=3).attrs)
    if attrs.get("format") != MODEL_FORMAT:
        raise CrustflowError(f"{path}: expected model format {MODEL_FORMAT!r}, got {attrs.get('format')!r}")
    return attrs


def model_ref(path: str | Path) -> str:
    """What a result records of the model it was classified with: ``name@created`` (the same as
    ``crustflow.stages.training.model_id`` of the loaded model)."""
    return model_id_of(model_attrs(path))


def model_id_of(attrs: dict[str, Any]) -> str:
    """``name@created`` of a model from its attributes (:func:`model_attrs`)."""
    meta = attrs.get("metadata", {})
    return f"{meta.get('name', '')}@{meta.get('created', '')}"


def used_model_card(store: CruiseStore, model_id: str) -> dict[str, Any] | None:
    """The attributes of the model ``model_id`` (``name@created``) that classified a store's dives: the copy
    processing kept (``CruiseStore.keep_model_card``), else the store's model of that name if it is that very
    model (results processed before session 10); None when neither is."""
    card = store.model_card(model_id)
    if card is not None:
        return card
    name = model_id.split("@")[0]
    try:
        attrs = model_attrs(store.model_path(name)) if name else None
    except CrustflowError:
        return None
    return attrs if attrs is not None and model_id_of(attrs) == model_id else None


def newest_model(store: CruiseStore) -> str | None:
    """The folder of the store's newest model (by its ``created`` time; None without any)."""
    found = [(model_attrs(p).get("metadata", {}).get("created") or "", str(p))
             for p in sorted(store.models_path.glob("*")) if not p.name.startswith(".") and (p / "zarr.json").exists()]
    # the order of ``training.list_models``: by name, then newest first (a stable sort keeps ties by name)
    return sorted(found, key=lambda f: f[0], reverse=True)[0][1] if found else None


def resolve_model(store: CruiseStore, name: str | None = None) -> str:
    """The folder of the named model (a name in the store, or a path to a model from anywhere), else of the
    newest model of the store."""
    from ..io.meta import check_id

    if name is None:
        newest = newest_model(store)
        if newest is None:
            raise NoModelError(f"{store.path}: no trained model; run `crustflow train` first, or pass --model PATH "
                               "to use a model trained elsewhere (another store's models/NAME folder)")
        return newest
    candidate = Path(name)
    if (candidate / "zarr.json").exists():
        return str(candidate)
    path = store.model_path(check_id(name, "--model", "model name"))
    if not path.exists():
        raise NoModelError(f"{store.path}: no model {name!r}; `crustflow models` lists them")
    return str(path)
