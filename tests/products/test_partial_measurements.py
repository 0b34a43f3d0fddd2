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
                                  "--format", "csv", "--allow-partial"])
    assert allowed.exit_code == 0, allowed.output


def test_a_store_without_dives_or_maps_says_what_to_run(faulty, tmp_path):
    empty = CruiseStore.create(tmp_path / "empty.zarr")
    result = runner.invoke(app, ["summary", "--store", str(empty.path)])
    assert result.exit_code == 3 and "no dive" in result.output, result.output
    copy = tmp_path / "nomaps.zarr"
    shutil.copytree(faulty.path, copy)
    shutil.rmtree(copy / "results" / D01 / "maps")
    result = runner.invoke(app, ["export", "--store", str(copy), "--dive", D01, "--out", str(tmp_path / "z")])
    assert result.exit_code == 3 and "has no maps yet" in result.output and "crustflow process" in result.output


class _Store:
    """What ``measurement_entries`` asks of a store: a dive of one section, its ping files, its records, its cells."""

    def __init__(self, valid, class_code, pings_in=100, pings_used=100, note=None):
        import xarray as xr

        self.cells = xr.Dataset({"valid": ("cell", valid), "class_code": ("cell", class_code)})
        self.pings_in, self.record = pings_in, {"status": "done", "summary": {"pings": pings_used, "note": note}}

    def n_sections(self, dive):
        return 1

    def entries(self, dive, kind):
        return [{"n": self.pings_in}]

    def section_results(self, dive, stage, sections, dim, names=None):
        return self.cells


def test_each_rule_of_a_partial_dive_and_its_threshold(monkeypatch):
    import numpy as np
    import xarray as xr

    import crustflow.products.summary as summary
    from crustflow.config import Config

    monkeypatch.setattr(summary, "read_record", lambda store, dive, stage, k: store.record)
    config = Config()
    row = {"area_m2_all_cells": 10.0, "area_m2": 10.0}

    def whats(store, seen_thickness, seen_codes, row=row):
        seen = xr.Dataset({"class_code": ("cell", np.asarray(seen_codes)), "thickness_mm": ("cell", np.asarray(seen_thickness, float))})
        return [e["what"] for e in summary.measurement_entries(store, "D", row, seen, {"dropped (all zeros)": 5}, config)]

    fine = _Store(np.ones(100, bool), np.zeros(100, np.int8))
    assert whats(fine, [60.0] * 4, [0] * 4) == []
    assert whats(fine, [60.0, np.nan, np.nan, 60.0], [0] * 4) == []                     # half unknown: not more
    assert whats(fine, [60.0, np.nan, np.nan, np.nan], [0] * 4) == ["crust of unknown thickness"]
    assert whats(fine, [np.nan] * 3, [1, 2, 1]) == []                                   # no crust: nothing unknown
    assert whats(fine, [60.0], [0], {"area_m2_all_cells": 10.0, "area_m2": 9.95}) == []  # 0.5 % of the cells unseen
    assert whats(fine, [60.0], [0], {"area_m2_all_cells": 10.0, "area_m2": 9.8}) == ["track without usable pings"]
    colourless = _Store(np.ones(100, bool), np.r_[np.full(98, 0), np.full(2, -1)].astype(np.int8))
    assert whats(colourless, [60.0], [0]) == ["cells not classified"]                   # 2 % of 100 valid cells
    assert whats(_Store(np.ones(100, bool), np.r_[np.full(99, 0), -1].astype(np.int8)), [60.0], [0]) == []
    assert whats(_Store(np.ones(1, bool), np.zeros(1, np.int8), 100, 90), [60.0], [0]) == ["pings outside the sections"]
    probe = _Store(np.ones(1, bool), np.zeros(1, np.int8), 0, 0, "no acoustic probe in dive.toml")
    assert whats(probe, [], [], {"area_m2_all_cells": 10.0, "area_m2": 0.0}) == ["no acoustic probe"]
