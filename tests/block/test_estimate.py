import json

import numpy as np
import pytest
import rasterio
from rio_cogeo.cogeo import cog_validate

from crustflow.block import confidence as C
from crustflow.block.estimate import block_estimate
from crustflow.config import Config
from crustflow.errors import CrustflowError
from crustflow.io.polygon import polygon_geojson
from crustflow.store import CruiseStore
from crustflow.report.block import block_section
from crustflow.simulate.block import block_truth
from crustflow.stages.block import run_block
from tests.block.helpers import tiny_block

CONFIG = Config(block_cell_m=2.0)


@pytest.fixture(scope="module")
def block():
    maps, rings, scene, _ = tiny_block()
    return maps, rings, scene, block_estimate(maps, rings, CONFIG, realisations=40)


def test_block_estimate_brackets_the_true_tonnes_and_adds_up(block):
    maps, rings, scene, est = block
    s = est.summary
    _, truth = block_truth(scene, rings)
    assert s["polygon_area_m2"] == pytest.approx(truth["area_m2"], rel=0.02)
    sim = s["simulation"]
    assert sim["p10_t"] < sim["p50_t"] < sim["p90_t"] and sim["realisations"] == 40
    assert abs(sim["mean_t"] - s["kriged_total_t"]) < 2 * sim["sd_t"]
    assert abs(truth["total_t"] - sim["mean_t"]) < 4 * sim["sd_t"]          # a perfect survey of this block
    assert sum(r["area_m2"] for r in s["classes"].values()) == pytest.approx(s["polygon_area_m2"])
    np.testing.assert_allclose(est.totals.by_class_t.sum(axis=1), est.totals.total_t)
    for name in ("mass_kg_m2", "cover_pct", "thickness_mm"):
        v = s["variables"][name]
        assert v["model"]["r2"] > 0 and v["cv_leave_one_transect_out"]["folds"] == 4
        assert "along" in v["experimental"]


def test_classes_follow_the_distance_to_the_transects(block):
    _, _, _, est = block
    measured = est.classes == C.MEASURED
    inferred = est.classes == C.INFERRED
    assert measured.any()
    assert np.nanmean(est.distance_m[measured]) < np.nanmean(est.distance_m[~measured & (est.classes >= 0)])
    if inferred.any():
        assert np.nanmin(est.distance_m[inferred]) >= np.nanmax(est.distance_m[measured]) * 0.5


def test_too_few_data_is_a_clear_error():
    maps, rings, _, _ = tiny_block(transects=1, minutes=0.5)
    with pytest.raises(CrustflowError, match="block cells"):
        block_estimate(maps, rings, CONFIG, realisations=4)


def _store(tmp_path, maps):
    store = CruiseStore.create(tmp_path / "store.zarr")
    store.write_manifest({"layout": "crustflow-store/1", "cruise": {"id": "B", "crs": "EPSG:32654",
                                                                    "config": {"block_cell_m": 2.0}},
                          "cruise_files": {}, "dives": {d: {"meta": {"crs": "EPSG:32654"}, "files": {}} for d in maps}})
    for dive, ds in maps.items():
        store.write_maps(ds.assign_attrs(crs="EPSG:32654", dive=dive), dive)
    return store


def test_stage_writes_cogs_csv_json_and_figures(tmp_path, block):
    maps, rings, _, _ = block
    store = _store(tmp_path, maps)
    store.summary_path.write_text(json.dumps(
        {"area_m2": {"mean": 216.0}, "mass_t": {"value": 12.5, "uncertainty": 3.0},
         "budget_rss": {"mass_kg_m2": {"relative_pct": 12.0}}}))
    polygon = tmp_path / "blk.geojson"
    polygon.write_text(json.dumps(polygon_geojson(rings)))
    s = run_block(store.path, polygon, realisations=12)
    out = store.path / "results" / "block" / "blk"
    assert s["out"] == str(out) and s["surveyed_area"]["mass_t"] == 12.5
    band, sim = s["simulation_with_survey_errors"], s["simulation"]
    assert band["relative_pct"] == 12.0 and band["sd_t"] > sim["sd_t"]
    assert band["sd_t"] == pytest.approx(np.hypot(sim["sd_t"], 0.12 * sim["mean_t"]), rel=0.35)
    for name in ("mass_kg_m2_estimate", "mass_kg_m2_variance", "cover_pct_estimate", "thickness_mm_variance", "class"):
        path = out / s["files"][name]
        assert cog_validate(str(path))[0], name
        with rasterio.open(path) as tif:
            assert tif.crs.to_epsg() == 32654 and tif.res == (2.0, 2.0)
    with rasterio.open(out / "class.tif") as tif:
        image = tif.read(1)
        row, col = tif.index(s["grid"]["x0"] + 2.0 * 5, s["grid"]["y0"] + 2.0 * 5)
    from crustflow.stages.block import read_maps  # noqa: F401  (the same maps again: same classes)
    est = block_estimate(maps, rings, CONFIG, realisations=12)
    assert image[row, col] == est.classes[5, 5]
    rows = (out / "realisations.csv").read_text().splitlines()
    assert rows[0] == "realisation,total_t,measured_t,indicated_t,inferred_t" and len(rows) == 13
    written = json.loads((out / "block.json").read_text())
    assert written["simulation"] == s["simulation"] and written["config_hash"] == CONFIG.config_hash()
    for figure in ("variograms", "maps", "tonnage"):
        assert (out / "figures" / f"{figure}.png").stat().st_size > 10_000
    report = tmp_path / "report"
    section = block_section(store, report)
    assert f'data-key="simulation.p50_t" data-digits="1">{s["simulation"]["p50_t"]:,.1f}<' in section
    assert f'data-key="surveyed_area.mass_t" data-digits="2">12.50<' in section
    assert (report / "figures" / "block_blk_tonnage.png").exists()


def test_report_has_no_block_section_without_block_results(tmp_path, block):
    store = _store(tmp_path, dict(list(block[0].items())[:1]))
    assert block_section(store, tmp_path / "report") == ""


def test_stage_names_a_dive_without_maps(tmp_path, block):
    maps, rings, _, _ = block
    store = _store(tmp_path, {k: v for k, v in list(maps.items())[:2]})
    manifest = store.manifest()
    manifest["dives"]["B-D09"] = {"meta": {}, "files": {}}
    store.write_manifest(manifest)
    polygon = tmp_path / "blk.geojson"
    polygon.write_text(json.dumps(polygon_geojson(rings)))
    with pytest.raises(CrustflowError, match="B-D09.*crustflow process"):
        run_block(store.path, polygon, realisations=4)


def test_cli_flow_and_python_function_give_the_same_block(tmp_path, block):
    from typer.testing import CliRunner

    import crustflow
    from crustflow.cli import app
    from flows.block import block as block_flow

    maps, rings, _, _ = block
    store = _store(tmp_path, maps)
    polygon = tmp_path / "blk.geojson"
    polygon.write_text(json.dumps(polygon_geojson(rings)))
    run = CliRunner().invoke(app, ["block", "--store", str(store.path), "--polygon", str(polygon), "--cell", "2",
                                   "--realisations", "6", "--out", str(tmp_path / "cli"), "--json"])
    assert run.exit_code in (0, 3), run.output
    cli = json.loads((tmp_path / "cli" / "block.json").read_text())
    assert run.exit_code == (3 if cli["warnings"] else 0)
    flow = block_flow.fn(str(store.path), str(polygon), cell_m=2.0, realisations=6, out=str(tmp_path / "flow"))
    python = crustflow.block_estimate(store.path, polygon, cell_m=2.0, realisations=6, out=tmp_path / "py")
    assert cli["simulation"] == flow["simulation"] == python["simulation"]
    bad = CliRunner().invoke(app, ["block", "--store", str(store.path), "--polygon", str(tmp_path / "none.geojson")])
    assert bad.exit_code == 2 and "none.geojson" in bad.output
