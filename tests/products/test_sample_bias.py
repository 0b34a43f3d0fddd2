"""Estimates that differ significantly from the physical samples are doubtful data: the summary says so and
`summary`, `report` and `export` exit 3 unless --allow-partial (the hostile-input audit of session 8 found the
bias reported with exit 0). One dive of the session's simulated cruise, processed once."""
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from crustflow.cli import app
from crustflow.io.writers import write_samples_csv
from crustflow.products.summary import cruise_summary, process_cruise
from crustflow.stages.ingest import ingest
from tests.builders import age
from tests.conftest import SIM_CRUISE, fresh_store

D01 = f"{SIM_CRUISE}-D01"
runner = CliRunner()


@pytest.fixture(scope="module")
def one_dive(sim_cruise, sim_model, tmp_path_factory):
    """The simulated cruise's D01 alone, processed; the ship folder and the store."""
    store, folder = fresh_store(sim_cruise, tmp_path_factory.mktemp("bias"), "b", leave_out=(f"{SIM_CRUISE}-D02",))
    assert not process_cruise(store, model=str(sim_model))["failures"]
    return folder, store


def _samples_on_track(folder, store, thickness_mm):
    """Samples at 12 fixes spread along D01's track (under the probe), with these thicknesses, re-ingested."""
    track = store.nav_track(D01)
    at = np.linspace(0, track.sizes["fix"] - 1, 14).astype(int)[1:-1]
    thickness = np.broadcast_to(np.asarray(thickness_mm, float), at.shape)
    write_samples_csv(folder / "samples.csv", [f"B{k:02d}" for k in range(len(at))], track["x"].values[at],
                      track["y"].values[at], np.full(len(at), 1450.0), thickness)
    age(folder)
    ingest(folder, store.path, settle_s=0.0)


def test_a_significant_sample_bias_makes_summary_report_and_export_exit_3(one_dive, tmp_path):
    folder, store = one_dive
    _samples_on_track(folder, store, 400.0)               # crust is ~65 mm thick: every sample far above
    facts = cruise_summary(store, scope=store.dives())
    assert facts["sample_bias"]["significant"] and facts["sample_bias"]["n"] >= 2
    assert facts["complete"] is False
    [entry] = [m for m in facts["missing"] if m["what"] == "significant sample bias"]
    assert entry["dive"] is None and entry["file"] == "samples.csv" and "excludes 0" in entry["reason"]
    result = runner.invoke(app, ["summary", "--store", str(store.path)])
    assert result.exit_code == 3 and "significant sample bias" in result.output, result.output
    assert runner.invoke(app, ["summary", "--store", str(store.path), "--allow-partial"]).exit_code == 0
    out = tmp_path / "export"
    result = runner.invoke(app, ["export", "--store", str(store.path), "--dive", D01, "--out", str(out),
                                 "--format", "csv"])
    assert result.exit_code == 3, result.output
    sidecar = json.loads((out / "completeness.json").read_text())
    assert sidecar["complete"] is False and [m["what"] for m in sidecar["missing"]] == ["significant sample bias"]
    result = runner.invoke(app, ["report", "--store", str(store.path), "--out", str(tmp_path / "report")])
    assert result.exit_code == 3, result.output


def test_samples_that_agree_with_the_estimates_leave_the_summary_complete(one_dive):
    folder, store = one_dive
    _samples_on_track(folder, store, 400.0)
    rows = [r for r in cruise_summary(store, scope=store.dives())["samples"] if r["verdict"] != "too few pings"]
    estimates = {r["sample_id"]: r["estimate_mm"] for r in rows if r.get("estimate_mm") is not None}
    track = store.nav_track(D01)
    at = np.linspace(0, track.sizes["fix"] - 1, 14).astype(int)[1:-1]
    wobble = np.where(np.arange(len(at)) % 2, 1.0, -1.0)         # +-1 mm about each estimate: no bias
    thickness = np.array([estimates.get(f"B{k:02d}", 65.0) for k in range(len(at))]) + wobble
    _samples_on_track(folder, store, thickness)
    facts = cruise_summary(store, scope=store.dives())
    assert facts["sample_bias"]["n"] >= 2 and not facts["sample_bias"]["significant"]
    assert facts["complete"] is True, facts["missing"]


def test_a_bias_within_the_stated_thickness_uncertainty_is_not_doubtful_data():
    # 30 samples can make a 2 mm bias significant; the budget already states ±3.9 mm of thickness uncertainty
    from crustflow.products.completeness import sample_bias_entries

    bias = {"significant": True, "mean_mm": 2.0, "interval_mm": [0.5, 3.5], "n": 30, "level": 0.95}
    assert sample_bias_entries(bias, 3.9) == []
    [entry] = sample_bias_entries({**bias, "mean_mm": -6.0, "interval_mm": [-9.0, -3.0]}, 3.9)
    assert "±3.9 mm" in entry["reason"] and entry["applies_to"] == "every dive"
    assert sample_bias_entries({**bias, "significant": False, "mean_mm": 20.0}, 3.9) == []
