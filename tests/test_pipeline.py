"""The per-section chain: results independent of the section length, records that make reruns exact,
failures that do not stop the others, exports."""
import json
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest
import xarray as xr
import zarr
from typer.testing import CliRunner

from crustflow import pipeline
from crustflow.products.summary import process_cruise
from crustflow.sections import neighbours
from crustflow.cli import app
from crustflow.errors import CrustflowError
from crustflow.fusion.estimates import dive_maps
from crustflow.stages import fusion as fusion_stage
from crustflow.stages.batch import batch_halo, frame_sections
from crustflow.stages.fusion import dive_results
from crustflow.fusion.maps import fuse_cells
from crustflow.stages.ingest import ingest
from crustflow.io.pings import read_pings
from crustflow.store import CruiseStore, has_pings, hierarchy, layout, read_record, section_states, write_record
from crustflow.io.writers import write_pings_nc
from tests.builders import age
from tests.conftest import SIM_CRUISE, fresh_store

CRUISE = SIM_CRUISE


@pytest.fixture
def cruise(sim_cruise):
    return sim_cruise


@pytest.fixture
def model_path(sim_model):
    return sim_model


_store = fresh_store


@pytest.fixture(scope="module")
def ten(sim_cruise, sim_model, tmp_path_factory):
    store, folder = _store(sim_cruise, tmp_path_factory.mktemp("ten"), "ten")
    result = process_cruise(store, model=str(sim_model))
    assert result["counts"] == {"done": 3 * result["sections"], "skipped": 0, "failed": 0}
    return store, folder


def _sorted_cells(store, dive):
    cells, windows = dive_results(store, dive)
    order = np.lexsort((cells.iy.values, cells.ix.values))
    return cells.isel(cell=order), windows.isel(ping=np.argsort(windows.time.values, kind="stable"))


def test_results_do_not_depend_on_the_section_length(cruise, model_path, ten, tmp_path):
    a, _ = ten
    b, _ = _store(cruise, tmp_path, "seven", {"section_length_m": 7.0})
    process_cruise(b, model=str(model_path))
    for dive in a.dives():
        assert b.sections(dive).sizes["section"] > a.sections(dive).sizes["section"] >= 3
        cells_a, win_a = _sorted_cells(a, dive)
        cells_b, win_b = _sorted_cells(b, dive)
        assert np.array_equal(cells_a.ix.values, cells_b.ix.values) and np.array_equal(cells_a.iy.values, cells_b.iy.values)
        for name in ("class_code", "thickness_mm", "cover_pct", "mass_kg_m2"):
            assert np.array_equal(cells_a[name].values, cells_b[name].values, equal_nan=True), (dive, name)
        assert np.array_equal(win_a.time.values, win_b.time.values)
        for name in ("ping_thickness_mm", "thickness_mm", "cover_pct", "mass_kg_m2", "footprint_class"):
            assert np.array_equal(win_a[name].values, win_b[name].values, equal_nan=True), (dive, name)
        assert np.isfinite(win_a.ping_thickness_mm.values).sum() > 500          # not vacuous: many measured pings
    # the 7 m sections share a fused grid per acoustic frame (#18); a section whose reach box holds cells of
    # sections outside its halo is fused on its own (here: as if its halo were itself alone), with the batch's
    # thickness variogram, so the values, thickness_sigma_mm included, are the same either way
    dive = b.dives()[0]
    config = b.config()
    batch = next(k for k in range(b.n_sections(dive)) if len(frame_sections(b, dive, k, config)) > 1)
    keys = {stage: read_record(b, dive, "fusion", batch)["inputs"][stage] for stage in ("visual", "acoustic")}
    own = b.section_result(dive, "visual", batch, ["class_code", "slope_deg"])
    box = fusion_stage.reach_box(own, None, config)
    near = fusion_stage.section_neighbours(b, dive, batch, config)
    assert fusion_stage.batch_grid(b, dive, batch, near, box, config).same_inputs
    assert not fusion_stage.batch_grid(b, dive, batch, [batch], box, config).same_inputs
    shared = fusion_stage.section_fusion(b, dive, batch, config, keys)
    alone = fusion_stage.section_fusion(b, dive, batch, config, keys, share=False)
    for x, y in zip(shared, alone):
        xr.testing.assert_identical(x, y)
    # a section's fusion key covers the batch's sections beyond its own halo: they make the shared grid and the
    # sigma's variogram, so a change there reruns it
    k, j = next((k, j) for k in range(b.n_sections(dive)) for j in batch_halo(b, dive, k, config)
                if j not in fusion_stage.section_neighbours(b, dive, k, config))
    before = pipeline.current_key(b, dive, k, "fusion")
    record = read_record(b, dive, "acoustic", j)
    write_record(b, dive, "acoustic", j, {**record, "key": "changed"})
    assert pipeline.current_key(b, dive, k, "fusion") != before
    write_record(b, dive, "acoustic", j, record)
    assert pipeline.current_key(b, dive, k, "fusion") == before
    summary_a = json.loads(a.summary_path.read_text())
    summary_b = json.loads(b.summary_path.read_text())
    for key in ("area_m2", "cover_pct", "thickness_mm", "mass_kg_m2"):
        assert summary_a[key]["mean"] == summary_b[key]["mean"]
    assert summary_a["mass_t"] == summary_b["mass_t"] and summary_a["config_hash"] != summary_b["config_hash"]


def test_sections_with_their_halo_equal_one_fusion_of_the_whole_dive(ten):
    store, _ = ten
    config = store.config()
    from crustflow.stages.acoustic import open_section_pings
    from crustflow.stages.visual import open_section_cells

    for dive in store.dives():
        n = store.sections(dive).sizes["section"]
        cells = xr.concat([open_section_cells(store, dive, k)[["class_code", "slope_deg"]].load() for k in range(n)], dim="cell")
        pings = xr.concat([open_section_pings(store, dive, k)[["hit_x", "hit_y", "thickness_mm", "column_mm", "quality",
                                                               "quality_relative"]].load()
                           for k in range(n) if has_pings(store, dive, k)], dim="ping")
        grid, maps = fuse_cells(cells, pings, config)
        fused, _ = dive_results(store, dive)
        gi, gj = fused.ix.values - grid.i0, fused.iy.values - grid.j0
        for name in ("thickness_mm", "cover_pct", "mass_kg_m2"):
            assert np.allclose(maps[name][gi, gj], fused[name].values, equal_nan=True, rtol=0, atol=1e-9), name
        assert np.isfinite(fused.mass_kg_m2.values).mean() > 0.5


def test_a_rerun_skips_everything_and_a_corrected_ping_file_redoes_only_its_sections(ten, model_path):
    store, folder = ten
    again = process_cruise(store, model=str(model_path))
    assert again["counts"] == {"done": 0, "skipped": 3 * again["sections"], "failed": 0}
    dive = f"{CRUISE}-D01"
    path = folder / dive / "pings" / "pings_0001.nc"
    ping_file = read_pings(path)
    ping_file.amplitude[:, :50] += 1                     # a corrected file: different bytes, same times
    write_pings_nc(path, ping_file)
    age(folder)
    ingest(folder, store.path)
    sections = store.sections(dive)
    t0, t1 = ping_file.time.min(), ping_file.time.max()
    hit = {k for k in range(sections.sizes["section"])
           if sections.t_start.values[k] <= t1 and sections.t_end.values[k] >= t0}
    records = []
    result = process_cruise(store, model=str(model_path), progress=records.append)
    computed = {(r["dive"], r["stage"], r["section"]) for r in records if not r.get("skipped")}
    assert {s for d, st, s in computed if st == "visual"} == set()
    assert {(d, s) for d, st, s in computed if st == "acoustic"} == {(dive, k) for k in hit}
    fusion = {(d, s) for d, st, s in computed if st == "fusion"}
    halo = {(dive, j) for k in hit for j in neighbours(sections.s_start_m.values, sections.s_end_m.values, float(sections.s_start_m[k]),
                                                                 float(sections.s_end_m[k]), store.config().section_halo_m)}
    assert {(dive, k) for k in hit} <= fusion <= halo
    assert result["counts"]["failed"] == 0


RERUN = """import sys
from crustflow.cli import app
try:
    app(["process", "--store", sys.argv[1], "--model", sys.argv[2]])
except SystemExit as exc:
    code = exc.code
heavy = ("distributed", "prefect", "dask", "numba", "sklearn", "scipy", "xarray.core", "pandas")
print("IMPORTED", [m for m in heavy if m in sys.modules], "EXIT", code)
"""


def test_a_rerun_on_a_finished_cruise_imports_neither_cluster_nor_science(ten, model_path, tmp_path):
    """#18: everything up to date is decided from the records, the manifest and the section tables read with
    zarr alone; the summary is read back, the consolidated metadata left as it is."""
    source, _ = ten
    shutil.copytree(source.path, tmp_path / "copy.zarr")
    store = CruiseStore(tmp_path / "copy.zarr")
    consolidated = store.path / layout.RESULTS / "zarr.json"
    before = consolidated.stat().st_mtime_ns

    def rerun():
        run = subprocess.run([sys.executable, "-c", RERUN, str(store.path), str(model_path)], capture_output=True,
                             text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        return run.stdout

    out = rerun()
    assert "IMPORTED [] EXIT 0" in out, out
    assert f"0 computed, {3 * len(pipeline.plan(store))} already done, 0 failed" in out
    assert consolidated.stat().st_mtime_ns == before
    layout.product_record(store.path, "hierarchy").unlink()      # as if the last run was killed before it
    assert "IMPORTED [] EXIT 0" in rerun()
    assert consolidated.stat().st_mtime_ns > before and layout.product_record(store.path, "hierarchy").exists()
    # crustflow gathers the consolidated metadata itself (#18): the same as zarr's own, node for node
    ours = {name: json.loads((store.path / name / "zarr.json").read_text()) for name in hierarchy.TOP_GROUPS}
    assert any(m.get("data_type") == "int8" for m in ours["results"]["consolidated_metadata"]["metadata"].values())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in hierarchy.TOP_GROUPS:
            zarr.consolidate_metadata(str(store.path), path=name, zarr_format=3)
    assert ours == {name: json.loads((store.path / name / "zarr.json").read_text()) for name in hierarchy.TOP_GROUPS}


THREADED = """import sys
import numba
from crustflow.products import modes
from crustflow.products.modes import in_threads, threadsafe_kernels
from crustflow.products.summary import process_cruise
from crustflow.store import CruiseStore

kernel_threads = set()
def counted(*args, **kwargs):
    kernel_threads.add(numba.get_num_threads())
    return original(*args, **kwargs)
original, modes.process_sections = modes.process_sections, counted

store = CruiseStore(sys.argv[1])
assert threadsafe_kernels()
result = process_cruise(store, [sys.argv[2]], model=sys.argv[3], run_stage=in_threads(store, 2))
print("COUNTS", result["counts"])
print("KERNEL THREADS", sorted(kernel_threads), "MAIN", numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS)
print("DISTRIBUTED", "distributed" in sys.modules)
from crustflow.visual import _kernels
print("VISUAL KERNELS", len(_kernels.cell_features.signatures), len(_kernels.quadratic_ovo_predict.signatures))
"""


def test_a_small_run_on_threads_of_one_process_gives_the_same_results(ten, model_path, tmp_path):
    """#18: the acoustic and fusion stages of a dive redone on two threads at once (numba's threadsafe layer)
    write the same results as the sequential run, each stage exactly once; each thread's kernels on one thread
    (the main thread keeps numba's default); neither the sections, the maps nor the summary import
    ``distributed``, and the kernels of the visual stage, which had nothing to do, are never loaded."""
    source, _ = ten
    shutil.copytree(source.path, tmp_path / "copy.zarr")
    store = CruiseStore(tmp_path / "copy.zarr")
    dive = f"{CRUISE}-D01"
    n = store.n_sections(dive)
    for stage in ("acoustic", "fusion"):
        shutil.rmtree(layout.records(store.path, dive, stage))
    run = subprocess.run([sys.executable, "-c", THREADED, str(store.path), dive, str(model_path)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert f"COUNTS {{'done': {2 * n}, 'skipped': {n}, 'failed': 0}}" in run.stdout
    assert "KERNEL THREADS [1] MAIN True" in run.stdout, run.stdout
    assert "DISTRIBUTED False" in run.stdout, run.stdout
    assert "VISUAL KERNELS 0 0" in run.stdout, run.stdout           # its stage was up to date: its kernels never load
    for stage, what, names in (("acoustic", "pings", ("thickness_mm", "quality")),
                               ("fusion", "cells", ("thickness_mm", "cover_pct", "mass_kg_m2"))):
        for k in range(n):
            assert read_record(store, dive, stage, k)["key"] == read_record(source, dive, stage, k)["key"]
            a = source.section_result(dive, stage, k, list(names), what=what)
            b = store.section_result(dive, stage, k, list(names), what=what)
            for name in names:
                assert np.array_equal(a[name].values, b[name].values, equal_nan=True), (stage, k, name)


def _previous_layout(store, dive, stage, k):
    """Rewrite a section's results as crustflow wrote them before the packed layout (#18): one array per
    variable through xarray (``write_result``, the maps' writer), the frames in the section's own group."""
    from crustflow.stages.acoustic import open_section_pings

    for what in {"visual": [None], "acoustic": ["pings"], "fusion": ["cells", "windows"]}[stage]:
        group = layout.result(dive, stage, k, what)
        if (store.path / group).exists():
            ds = store.open_section_result(dive, stage, k, what)
            if what == "pings":
                store.write_result(open_section_pings(store, dive, k, "frames"), layout.result(dive, stage, k, "frames"))
                ds.attrs.pop("frame")
            shutil.rmtree(store.path / group)
            store.write_result(ds, group)


def test_a_store_written_in_the_previous_layout_is_rerun_and_processed_again_in_part(ten, model_path, tmp_path):
    """#18: results written before the packed layout are read as they are (no recomputation), and a store that
    holds both layouts after some sections were processed again gives the same results and summary."""
    source, _ = ten
    shutil.copytree(source.path, tmp_path / "copy.zarr")
    store = CruiseStore(tmp_path / "copy.zarr")
    dive = f"{CRUISE}-D01"
    n = store.n_sections(dive)
    for k in range(n):
        for stage in ("visual", "acoustic", "fusion"):
            _previous_layout(store, dive, stage, k)
    assert "thickness_mm" in zarr_keys(store, layout.result(dive, "fusion", 0, "cells"))    # one array per variable
    store.summary_path.unlink()
    layout.product_record(store.path, "summary").unlink()
    again = process_cruise(store, model=str(model_path))
    assert again["counts"] == {"done": 0, "skipped": 3 * again["sections"], "failed": 0}
    assert json.loads(store.summary_path.read_text())["mass_t"] == json.loads(source.summary_path.read_text())["mass_t"]
    for stage, k in (("acoustic", 1), ("fusion", 1), ("fusion", n - 1)):       # some sections done again: packed
        layout.record(store.path, dive, stage, k).unlink()
    again = process_cruise(store, model=str(model_path))
    assert again["counts"]["done"] >= 3 and again["counts"]["failed"] == 0
    assert "f8_cell" in zarr_keys(store, layout.result(dive, "fusion", 1, "cells"))
    assert "thickness_mm" in zarr_keys(store, layout.result(dive, "fusion", 0, "cells"))
    assert json.loads(store.summary_path.read_text())["mass_t"] == json.loads(source.summary_path.read_text())["mass_t"]
    ours, theirs = dive_results(store, dive), dive_results(source, dive)
    for mine, other in zip(ours, theirs):
        for name in ("thickness_mm", "cover_pct", "mass_kg_m2"):
            assert np.array_equal(mine[name].values, other[name].values, equal_nan=True), name
    from crustflow.stages.acoustic import open_section_pings
    for k in (0, 1):
        np.testing.assert_array_equal(open_section_pings(store, dive, k, "frames").spatial.values,
                                      open_section_pings(source, dive, k, "frames").spatial.values)


def zarr_keys(store, group):
    return {p.name for p in (store.path / group).iterdir() if p.is_dir()}


def test_the_mode_of_a_run_is_chosen_from_its_pending_work():
    from crustflow.products.modes import choose

    small, large = 600.0, 8 * 3600.0                 # a 10-minute dive, an 8-hour one
    assert choose(pending_stages=0, pending_dive_s=0.0).kind == "sequential"
    assert choose(pending_stages=5, pending_dive_s=small, sequential=True).kind == "sequential"
    assert choose(pending_stages=5, pending_dive_s=small, cluster_asked=True).kind == "cluster"
    assert choose(pending_stages=50, pending_dive_s=large, cores=2).kind == "threads"     # whatever its size
    assert choose(pending_stages=50, pending_dive_s=large, cluster_asked=True).kind == "cluster"
    assert choose(pending_stages=5, pending_dive_s=small, cores=1).kind == "sequential"
    said = [choose(pending_stages=5, pending_dive_s=d, cores=2).automatic for d in (small, large)]
    assert said == [True, True] and not choose(pending_stages=5, pending_dive_s=small, cluster_asked=True).automatic


def test_a_finished_cruise_is_decided_from_the_records_and_starts_no_cluster(ten, model_path, tmp_path, monkeypatch):
    import flows.process

    source, _ = ten
    shutil.copytree(source.path, tmp_path / "copy.zarr")
    store = CruiseStore(tmp_path / "copy.zarr")
    assert pipeline.pending(store, model=str(model_path)) == 0
    summary = store.summary_path.stat().st_mtime_ns
    monkeypatch.setattr(flows.process, "run_process", lambda *a, **k: pytest.fail("a cluster was started"))
    rerun = CliRunner().invoke(app, ["process", "--store", str(store.path), "--model", str(model_path)])
    assert rerun.exit_code == 0, rerun.output
    assert f"0 computed, {3 * len(pipeline.plan(store))} already done, 0 failed" in rerun.output
    assert store.summary_path.stat().st_mtime_ns == summary                # nothing new: not even written again
    dive = f"{CRUISE}-D01"
    layout.record(store.path, dive, "fusion", 1).unlink()                   # one stage to do: that is all
    assert pipeline.pending(store, model=str(model_path)) == 1
    pipeline.process_section(store, dive, 1, "fusion", model=str(model_path))
    assert pipeline.pending(store, model=str(model_path)) == 0
    assert pipeline.products_stale(store) == []                             # the same key: maps and summary stand
    store.summary_path.unlink()
    layout.product_record(store.path, "summary").unlink()
    assert pipeline.products_stale(store) == ["summary"]
    again = process_cruise(store, model=str(model_path))
    assert again["counts"]["done"] == 0 and store.summary_path.exists() and again["summary"] is not None
    assert pipeline.products_stale(store) == []


def test_batches_are_the_consecutive_sections_of_one_acoustic_frame(cruise, tmp_path):
    store, _ = _store(cruise, tmp_path, "three", {"section_length_m": 3.0})
    work = pipeline.plan(store)
    batches = pipeline.batches(store, work)
    assert [(d, k) for d, ks in batches for k in ks] == work                # all of it, in order, once
    frame_m = store.config().acoustic_frame_m
    for dive, ks in batches:
        starts = store.sections(dive).s_start_m.values[ks]
        assert len(set(np.floor(starts / frame_m))) == 1 and list(ks) == list(range(ks[0], ks[-1] + 1))
    assert max(len(ks) for _, ks in batches) == 4 and len(batches) < len(work)       # 0, 3, 6, 9 m in frame 0


def test_a_failing_section_is_recorded_and_the_others_go_on(ten, model_path, tmp_path, monkeypatch):
    source, _ = ten
    shutil.copytree(source.path, tmp_path / "copy.zarr")
    store = CruiseStore(tmp_path / "copy.zarr")
    dive = f"{CRUISE}-D02"
    for stage in layout.STAGES:                        # forget what was done, so that everything runs again
        shutil.rmtree(layout.records(store.path, dive, stage))
    real = pipeline.RUNNERS["acoustic"]

    def broken(store_, dive_, k, *args):
        if dive_ == dive and k == 1:
            raise CrustflowError("ping file pings_0002.nc: amplitude is all zeros (test)")
        return real(store_, dive_, k, *args)

    monkeypatch.setitem(pipeline.RUNNERS, "acoustic", broken)
    result = process_cruise(store, model=str(model_path))
    failed = {(f["stage"], f["section"]) for f in result["failures"]}
    assert ("acoustic", 1) in failed and not any(stage == "visual" for stage, _ in failed)
    assert result["summary"] is None
    assert all(f["dive"] == dive for f in result["failures"])
    n = store.sections(dive).sizes["section"]
    assert result["counts"]["done"] == 3 * n - len(failed)              # every other stage of every section ran
    states = section_states(store, dive)
    assert states[1]["acoustic"] == "failed" and "all zeros" in states[1]["errors"]["acoustic"]
    status = CliRunner().invoke(app, ["status", "--store", str(store.path)])
    assert "failed" in status.output and "all zeros" in status.output
    monkeypatch.setitem(pipeline.RUNNERS, "acoustic", real)
    records = []
    fixed = process_cruise(store, model=str(model_path), progress=records.append)
    assert {(r["stage"], r["section"]) for r in records if not r.get("skipped")} == failed
    assert fixed["counts"]["failed"] == 0
    a, _ = _sorted_cells(source, dive)
    b, _ = _sorted_cells(store, dive)
    assert np.array_equal(a.mass_kg_m2.values, b.mass_kg_m2.values, equal_nan=True)


def test_maps_on_the_coarse_grid_are_block_means(ten):
    store, _ = ten
    dive = f"{CRUISE}-D01"
    cells, _ = dive_results(store, dive)
    maps = store.open_maps(dive).load()
    expected = dive_maps(cells, store.config())
    assert np.array_equal(maps.cover_pct.values, expected.cover_pct.values, equal_nan=True)
    # the naive way: every 0.5 m cell is the mean of the finite 0.1 m values whose centres it holds
    for name in ("cover_pct", "thickness_mm"):
        for i, j in [(a, b) for a in range(0, maps.sizes["x"], 3) for b in range(0, maps.sizes["y"], 2)]:
            x0, y0 = maps.x.values[i] - 0.25, maps.y.values[j] - 0.25
            inside = (cells.x.values > x0) & (cells.x.values < x0 + 0.5) & (cells.y.values > y0) & (cells.y.values < y0 + 0.5)
            values = cells[name].values[inside]
            keep = np.isfinite(values) & ((cells.class_code.values[inside] == 0) if name == "thickness_mm" else True)
            values = values[keep]
            got = maps[name].values[i, j]
            assert (np.isnan(got) and len(values) == 0) or got == pytest.approx(values.mean(), rel=1e-12)


def test_process_names_a_missing_model_clearly(tmp_path, cruise):
    store, _ = _store(cruise, tmp_path, "nomodel")
    result = CliRunner().invoke(app, ["process", "--store", str(store.path)])
    assert result.exit_code == 3 and "no trained model" in result.output      # ExitCode.INCOMPLETE
