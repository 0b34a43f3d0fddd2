"""docs/examples/own_cruise.py runs on a tiny cruise: vendor formats -> crustflow cruise -> store -> report."""
import importlib.util
import json
from pathlib import Path

import pytest

from crustflow.store import CruiseStore

SCRIPT = Path(__file__).resolve().parents[2] / "docs" / "examples" / "own_cruise.py"
pytestmark = pytest.mark.timeout(1200)


def _script():
    spec = importlib.util.spec_from_file_location("own_cruise", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_own_cruise_example_runs_to_a_report(tmp_path):
    script = _script()
    script.main(["all", str(tmp_path), "--tiny"])
    vendor, cruise = tmp_path / "vendor", tmp_path / "incoming" / script.CRUISE
    assert sorted(p.suffix for p in (vendor / f"{script.CRUISE}-D01" / "camera").iterdir()) == [".xyz"] * 4
    assert (cruise / f"{script.CRUISE}-D01" / "nav.csv").read_text().splitlines()[0] == \
        "time,lat,lon,depth,altitude,roll,pitch,heading"
    store = CruiseStore(tmp_path / f"{script.CRUISE}.zarr")
    manifest = store.manifest()
    for dive in (f"{script.CRUISE}-D01", f"{script.CRUISE}-D02"):
        info = manifest["dives"][dive]
        assert info["complete"] and not info["quarantined"] and not info["pending"]
        assert any(name.endswith(".sgy") for name in info["files"])          # SEG-Y read through [pings.segy]
    assert store.samples().sizes["sample"] == len((vendor / "rov_samples.csv").read_text().splitlines()) - 1
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert summary["area_m2"]["mean"] > 30 and 0 < summary["cover_pct"]["mean"] <= 100
    assert 10 < summary["thickness_mm"]["mean"] < 300
    assert (tmp_path / "report" / "report.html").stat().st_size > 10_000
