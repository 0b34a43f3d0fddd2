"""Issue #15 end to end: a dive that lost a ping file gets a summary that says so (complete false, the file in
``missing``, exit 3 unless --allow-partial), its area is the stretch the surviving pings saw, and the JSON is
strict. One dive of the session's simulated cruise, processed once."""
import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from crustflow.cli import app
from crustflow.products.summary import process_cruise
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from tests.builders import age
from tests.conftest import SIM_CRUISE

DIVE = f"{SIM_CRUISE}-D01"
runner = CliRunner()


@pytest.fixture(scope="module")
def partial(sim_cruise, sim_model, tmp_path_factory):
    """The simulated cruise with D01's second ping file truncated on the ship (so quarantined); D01 processed."""
    root = tmp_path_factory.mktemp("partial")
    folder = root / SIM_CRUISE
    shutil.copytree(sim_cruise, folder)
    bad = folder / DIVE / "pings" / "pings_0001.nc"
    bad.write_bytes(bad.read_bytes()[:20000])
    age(folder)
    [report] = ingest(folder, root / "store.zarr", settle_s=0.0)
    assert f"{DIVE}/pings/pings_0001.nc" in report.quarantined
    store = CruiseStore(root / "store.zarr")
    process_cruise(store, [DIVE], model=str(sim_model))
    return store


def test_summary_of_a_dive_with_a_lost_ping_file_says_so_and_exits_3(partial):
    result = runner.invoke(app, ["summary", "--store", str(partial.path), "--json"])
    assert result.exit_code == 3, result.output
    facts = json.loads(result.output)                          # strict JSON: json.loads would take NaN, so check
    assert "NaN" not in result.output
    assert facts["complete"] is False
    [lost] = [m for m in facts["missing"] if m.get("file") == "pings/pings_0001.nc"]
    assert lost["what"] == "quarantined" and lost["dive"] == DIVE
    allowed = runner.invoke(app, ["summary", "--store", str(partial.path), "--allow-partial"])
    assert allowed.exit_code == 0 and "incomplete" in allowed.output


def test_area_is_what_the_surviving_pings_saw(partial):
    from crustflow.products.summary import cruise_summary

    facts = cruise_summary(partial, [DIVE])
    [row] = facts["transects"]
    pings = partial.pings(DIVE)
    kept = pings.sizes["ping"]
    lost = 1198                                                  # a one-minute ping file at 20 Hz
    # the covered area drops with the lost minute of track (of four), not the whole camera's area
    assert row["area_m2"] < row["area_m2_all_cells"] * 0.85
    assert row["area_m2"] == pytest.approx(row["area_m2_all_cells"] * kept / (kept + lost), rel=0.15)
    assert row["total_t"] == pytest.approx(row["mass_kg_m2_mean"] * row["area_m2"] / 1000)
    assert facts["cruise"]["area_m2"] == pytest.approx(row["area_m2"])
    assert np.isfinite(row["mass_kg_m2_mean"])


def test_the_report_banner_names_what_is_missing(partial):
    from crustflow.products.completeness import banner_html
    from crustflow.products.summary import cruise_summary

    facts = cruise_summary(partial, [DIVE], scope=partial.dives())
    banner = banner_html(facts)
    assert "Incomplete data" in banner and "pings/pings_0001.nc" in banner
    assert f"{SIM_CRUISE}-D02" in banner                       # the other dive was never processed
    assert banner_html({**facts, "complete": True}) == ""


def test_the_lost_minute_of_pings_is_said_as_a_gap_not_blamed_on_dropped_pings(partial):
    from crustflow.products.summary import cruise_summary

    facts = cruise_summary(partial, [DIVE])
    [gap] = [m for m in facts["missing"] if m["what"] == "pings missing"]
    assert gap["dive"] == DIVE and gap["duration_s"] == pytest.approx(60, abs=1) and gap["held"] == pytest.approx(1200, abs=2)
    assert "quarantined or pending ping files?" in gap["reason"]          # the truncated file may hold them
    row = facts["transects"][0]
    assert gap["area_m2"] == pytest.approx(row["area_m2_all_cells"] - row["area_m2"], rel=0.05)
    assert "track without usable pings" not in {m["what"] for m in facts["missing"]}   # the gap's area is said once
