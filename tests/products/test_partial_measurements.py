"""A cruise whose files are all in and whose sections are all done can still stand on partial data: pings that
could not measure (a probe that recorded zeros for a minute), pings outside the navigation's span, a dive.toml
without its probe. The summary, the report and the export say so and exit 3 (the hostile-input audit of
session 8 found each of these giving other tonnes with exit 0)."""
import json
import re
import shutil

import h5netcdf
import pytest
from typer.testing import CliRunner

from crustflow.cli import app
from crustflow.products.summary import cruise_summary, process_cruise
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from tests.builders import age
from tests.conftest import SIM_CRUISE

D01, D02 = f"{SIM_CRUISE}-D01", f"{SIM_CRUISE}-D02"
runner = CliRunner()


@pytest.fixture(scope="module")
def faulty(sim_cruise, sim_model, tmp_path_factory):
    """D01: its first ping file recorded zeros (a dead probe for a minute) and its nav ends 6 s early; D02: its
    dive.toml lost the [probe] section. Both dives processed; every file ingested, every section done."""
    root = tmp_path_factory.mktemp("faulty")
    folder = root / SIM_CRUISE
    shutil.copytree(sim_cruise, folder)
    with h5netcdf.File(folder / D01 / "pings" / "pings_0000.nc", "a") as nc:
        nc["amplitude"][...] = 0
    nav = folder / D01 / "nav.csv"
    rows = nav.read_text().splitlines()
    nav.write_text("\n".join(rows[:-60]) + "\n")                    # 10 Hz: the last 6 s of fixes gone
    toml = folder / D02 / "dive.toml"
    toml.write_text(re.sub(r"\[probe\]\n(?:[^\[\n][^\n]*\n|\n)*", "", toml.read_text()))
    age(folder)
    [report] = ingest(folder, root / "store.zarr", settle_s=0.0)
    assert not report.quarantined and not report.pending
    store = CruiseStore(root / "store.zarr")
    result = process_cruise(store, model=str(sim_model))
    assert not result["failures"]
    return store


def _missing(facts, dive, what):
    return [m for m in facts["missing"] if m.get("dive") == dive and m["what"] == what]


def test_pings_that_could_not_measure_leave_their_track_out_and_say_so(faulty):
    facts = cruise_summary(faulty, scope=faulty.dives())
    assert facts["complete"] is False
    [unseen] = _missing(facts, D01, "track without usable pings")
    assert unseen["held"] >= 1000 and "dropped (all zeros)" in unseen["reason"]       # a minute at 20 Hz, decimated
    d01 = next(r for r in facts["transects"] if r["dive"] == D01)
    assert d01["complete"] is False and d01["pings_unusable"] == unseen["held"]
    assert d01["area_m2"] < 0.85 * d01["area_m2_all_cells"]                          # a minute of four
    assert facts["pings"]["unusable"] >= unseen["held"]
    [outside] = _missing(facts, D01, "pings outside the sections")
    assert outside["held"] > 0 and "after its last" in outside["reason"]


def test_a_dive_without_its_probe_is_not_in_the_tonnes_and_says_so(faulty):
    facts = cruise_summary(faulty, scope=faulty.dives())
    [entry] = _missing(facts, D02, "pings not used")
    assert entry["held"] > 1000 and "[probe]" in entry["reason"]
    d02 = next(r for r in facts["transects"] if r["dive"] == D02)
    assert d02["area_m2"] == 0 and d02["complete"] is False
    d01 = next(r for r in facts["transects"] if r["dive"] == D01)
    assert facts["cruise"]["area_m2"] == pytest.approx(d01["area_m2"])                # D02 adds no area


def test_summary_report_and_export_exit_3_on_such_data(faulty, tmp_path):
    summary = runner.invoke(app, ["summary", "--store", str(faulty.path)])
    assert summary.exit_code == 3 and "track without usable pings" in summary.output, summary.output
    report = runner.invoke(app, ["report", "--store", str(faulty.path), "--out", str(tmp_path / "report")])
    assert report.exit_code == 3, report.output
    assert "Incomplete data" in (tmp_path / "report" / "report.html").read_text()
    export = runner.invoke(app, ["export", "--store", str(faulty.path), "--dive", D01, "--out", str(tmp_path / "x"),
                                 "--format", "csv"])
    assert export.exit_code == 3, export.output
    state = json.loads((tmp_path / "x" / "completeness.json").read_text())
    assert state["complete"] is False and {m["what"] for m in state["missing"]} >= {"track without usable pings"}
    allowed = runner.invoke(app, ["export", "--store", str(faulty.path), "--dive", D01, "--out", str(tmp_path / "y"),
                                  "--format", "cog", "--allow-partial"])
    assert allowed.exit_code == 0, allowed.output
    import rasterio

    tiffs = sorted((tmp_path / "y").glob("*.tif"))
    assert tiffs
    for tiff in tiffs:                                   # the verdict travels with every raster
        with rasterio.open(tiff) as raster:
            assert raster.tags(1)["CRUSTFLOW_COMPLETE"] == "no (see completeness.json)", tiff.name


def test_a_store_without_dives_or_maps_says_what_to_run(faulty, tmp_path):
    empty = CruiseStore.create(tmp_path / "empty.zarr")
    result = runner.invoke(app, ["summary", "--store", str(empty.path)])
    assert result.exit_code == 3 and "no dive" in result.output, result.output
    copy = tmp_path / "nomaps.zarr"
    shutil.copytree(faulty.path, copy)
    shutil.rmtree(copy / "results" / D01 / "maps")
    result = runner.invoke(app, ["export", "--store", str(copy), "--dive", D01, "--out", str(tmp_path / "z")])
    assert result.exit_code == 3 and "has no maps yet" in result.output and "crustflow process" in result.output


def test_each_rule_of_a_partial_dive_at_its_threshold():
    from crustflow.config import Config
    from crustflow.products.completeness import Measurements, partial_entries

    config = Config()          # 1 % unseen, 1 % outside, 50 % unknown crust, 1 % unclassified
    fine = Measurements(pings_ingested=10000, pings_used=10000, no_probe=False, area_m2_all_cells=100.0,
                        area_m2=100.0, ping_faults={"dropped (all zeros)": 3}, crust_cells=1000, crust_unknown=0,
                        valid_cells=10000, unclassified_cells=0)

    def whats(**change):
        return [e["what"] for e in partial_entries("D", fine._replace(**change), config)]

    assert whats() == []
    assert whats(area_m2=99.01) == [] and whats(area_m2=98.99) == ["track without usable pings"]
    assert whats(pings_used=9901) == [] and whats(pings_used=9899) == ["pings outside the sections"]
    assert whats(crust_unknown=500) == [] and whats(crust_unknown=501) == ["crust of unknown thickness"]
    assert whats(unclassified_cells=100) == [] and whats(unclassified_cells=101) == ["cells not classified"]
    assert whats(crust_cells=0, crust_unknown=0) == []                                  # no crust: nothing unknown
    assert whats(no_probe=True, pings_used=0, area_m2=0.0) == ["pings not used"]         # not also "unseen"
    assert whats(no_probe=True, pings_ingested=0, pings_used=0, area_m2=0.0) == ["no acoustic probe"]
    [unseen] = partial_entries("D", fine._replace(area_m2=50.0), config)
    assert "3 dropped (all zeros)" in unseen["reason"] and unseen["held"] == 3


def test_on_a_complete_dive_every_window_and_cell_counts_as_before(sim_cruise, sim_model, tmp_path):
    """The usable-ping rules change nothing where every ping could measure: the same windows, cells and total as
    the estimate of all of them."""
    from crustflow.fusion.estimates import transect_estimate
    from crustflow.stages.fusion import dive_results

    folder = tmp_path / SIM_CRUISE
    shutil.copytree(sim_cruise, folder)
    age(folder)
    ingest(folder, tmp_path / "store.zarr", settle_s=0.0)
    store = CruiseStore(tmp_path / "store.zarr")
    process_cruise(store, [D01], model=str(sim_model))
    facts = cruise_summary(store, [D01])
    assert facts["complete"] is True and facts["missing"] == []
    cells, windows = dive_results(store, D01)
    assert windows.dropped.values.sum() > 0                       # the simulator drops a few pings: still usable ground
    every = transect_estimate(D01, cells, windows, store.track_length_m(D01), store.config())["row"]
    [row] = facts["transects"]
    for name in ("area_m2", "cover_pct_mean", "mass_kg_m2_mean", "thickness_mm_mean", "total_t"):
        assert row[name] == pytest.approx(every[name], rel=1e-12), name
    assert row["area_m2"] == pytest.approx(row["area_m2_all_cells"], rel=1e-12)
    assert 0 < row["pings_unusable"] < 0.01 * windows.sizes["ping"]
