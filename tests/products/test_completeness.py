"""Issue #15: what a summary stands on: complete, missing, the area the surviving pings saw, strict JSON."""
import json

import numpy as np
import pytest

from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from crustflow.products.completeness import (EXIT_PARTIAL, covered_by_pings, cruise_completeness, dumps_strict,
                                             exit_code, far_samples, ping_gap_areas_m2, ping_gap_entries, ping_gaps,
                                             strict)
from crustflow.products.status import store_status
from tests.builders import age, build_cruise


def test_cells_covered_are_those_within_the_window_of_a_surviving_ping():
    cell_s = np.linspace(0.0, 20.0, 2001)
    ping_s = np.arange(0.0, 20.0, 0.005)                     # 20 pings/s at 0.1 m/s
    assert covered_by_pings(cell_s, ping_s, radius_m=1.0).all()
    lost = ping_s[(ping_s < 5.0) | (ping_s >= 11.0)]          # one ping file (6 m of track) lost
    covered = covered_by_pings(cell_s, lost, radius_m=1.0)
    naive = np.array([np.abs(lost - s).min() <= 1.0 for s in cell_s])
    assert np.array_equal(covered, naive)
    assert not covered[(cell_s > 6.0) & (cell_s < 10.0)].any() and covered[cell_s <= 5.9].all()
    assert not covered_by_pings(cell_s, np.array([np.nan]), radius_m=1.0).any()


def test_samples_far_from_every_track_are_flagged():
    tracks = [(np.array([0.0, 10.0]), np.array([0.0, 0.0])), (np.array([500.0]), np.array([500.0]))]
    far = far_samples(np.array([5.0, 505.0, 100_000.0]), np.array([1.0, 500.0, 0.0]), tracks, radius_m=10.0)
    assert far.tolist() == [False, False, True]


def test_strict_json_has_null_for_nan():
    facts = {"a": float("nan"), "b": [np.float64("inf"), 1.5, np.int64(3)], "c": {"d": np.nan}, "e": np.bool_(True)}
    text = dumps_strict(facts)
    assert json.loads(text) == {"a": None, "b": [None, 1.5, 3], "c": {"d": None}, "e": True}
    assert "NaN" not in text and "Infinity" not in text
    assert strict(np.array([1.0, np.nan])) == [1.0, None]


def test_exit_code():
    assert exit_code({"complete": True}, allow_partial=False) == 0
    assert exit_code({"complete": False}, allow_partial=False) == EXIT_PARTIAL == 3
    assert exit_code({"complete": False}, allow_partial=True) == 0


def test_missing_lists_quarantined_pending_skipped_and_unprocessed(tmp_path):
    cruise = build_cruise(tmp_path / "in", dives=("D01", "D02"))
    bad = cruise / "D01" / "pings" / "pings_001.nc"
    bad.write_bytes(bad.read_bytes()[: 9000])
    (cruise / "D02" / "COMPLETE").unlink()
    (cruise / "D02" / "points" / "link.ply").symlink_to(cruise / "D01" / "points" / "tile_000.ply")
    age(cruise)
    ingest(cruise, tmp_path / "s.zarr", settle_s=0.0)
    facts = cruise_completeness(CruiseStore(tmp_path / "s.zarr"))
    assert facts["complete"] is False
    d1 = facts["dives"]["D01"]["missing"]
    [q] = [m for m in d1 if m["what"] == "quarantined"]
    assert q["file"] == "pings/pings_001.nc" and q["kind"] == "pings" and q["held"] in (20, None)
    assert {m["what"] for m in d1} == {"quarantined", "section not processed"}
    d2 = {m["what"] for m in facts["dives"]["D02"]["missing"]}
    assert {"dive not complete", "skipped", "section not processed"} <= d2
    assert len(facts["missing"]) == len(d1) + len(facts["dives"]["D02"]["missing"])


def test_a_store_with_nothing_missing_but_unprocessed_sections_is_not_complete(tmp_path):
    cruise = build_cruise(tmp_path / "in")
    ingest(cruise, tmp_path / "s.zarr", settle_s=0.0)
    facts = cruise_completeness(CruiseStore(tmp_path / "s.zarr"))
    assert not facts["complete"]
    assert {m["what"] for m in facts["missing"]} == {"section not processed"}
    assert len(facts["missing"]) == CruiseStore(tmp_path / "s.zarr").sections("D01").sizes["section"]


def test_ping_gaps_are_the_stretches_of_navigated_time_without_a_ping():
    files = [{"t_min": 0.0, "t_max": 59.95}, {"t_min": 120.0, "t_max": 179.95, "gaps": [[130.0, 135.0]]},
             {"t_min": 60.0, "t_max": 62.0}]                       # in any order; one with a gap inside
    gaps = ping_gaps(files, -5.0, 185.0, min_gap_s=2.0)
    assert [(g["t_start"], g["t_end"]) for g in gaps] == [(-5.0, 0.0), (62.0, 120.0), (130.0, 135.0), (179.95, 185.0)]
    assert gaps[1]["duration_s"] == pytest.approx(58.0)
    assert ping_gaps(files, 0.0, 180.0, min_gap_s=2.0)[0]["t_start"] == 62.0     # 0.05 s at either end is no gap
    assert ping_gaps([], 0.0, 180.0, min_gap_s=2.0) == []


def test_a_ping_gap_is_said_with_its_times_the_pings_it_would_hold_and_its_area():
    start = 1500595200.0                                            # 2017-07-21 00:00:00 UTC
    gap = {"t_start": start + 119.95, "t_end": start + 180.0, "duration_s": 60.05}
    [entry] = ping_gap_entries("D02", [gap], 20.0, [6.1])
    assert entry["what"] == "pings missing" and entry["held"] == 1200 and entry["area_m2"] == 6.1
    assert entry["reason"].startswith("no pings from 00:01:59 to 00:03:00 UTC (60 s, ~1,200 pings at 20 Hz)")
    assert "a ping file missing?" in entry["reason"] and "6.1 m²" in entry["reason"]
    assert ping_gap_areas_m2(np.array([1.0, 5.0, 5.5, 9.0]), [(4.0, 6.0), (20.0, 30.0)], cell_area_m2=0.01) == \
        [pytest.approx(0.02), 0.0]


def test_a_dive_whose_pings_stop_while_its_navigation_goes_on_is_not_complete(tmp_path):
    cruise = build_cruise(tmp_path / "in", constants={"ping_gap_min_s": 2.0})   # pings at 0-1 s, 10-11 s of 300 s
    [report] = ingest(cruise, tmp_path / "s.zarr", settle_s=0.0)
    store = CruiseStore(tmp_path / "s.zarr")
    gaps = [m for m in cruise_completeness(store)["dives"]["D01"]["missing"] if m["what"] == "pings missing"]
    assert [round(g["duration_s"]) for g in gaps] == [9, 289]
    assert gaps[0]["held"] == 180 and "a ping file missing?" in gaps[0]["reason"]
    [dive] = store_status(store)["dives"]
    assert dive["ping_gaps"] == 2 and dive["longest_ping_gap_s"] == pytest.approx(gaps[1]["duration_s"])


def test_ingest_records_a_gap_inside_a_ping_file(tmp_path):
    from crustflow.io.writers import write_pings_nc
    from tests.builders import dive_start, make_pings

    cruise = build_cruise(tmp_path / "in", constants={"ping_gap_min_s": 2.0})
    pings = make_pings(dive_start(0) + 10, n=40)
    pings.time[20:] += 5.0                                           # the probe paused 5 s inside the file
    write_pings_nc(cruise / "D01" / "pings" / "pings_001.nc", pings)
    age(cruise)
    ingest(cruise, tmp_path / "s.zarr", settle_s=0.0)
    [entry] = [e for e in CruiseStore(tmp_path / "s.zarr").entries("D01", "pings") if e.get("gaps")]
    assert entry["gaps"] == [[pytest.approx(pings.time[19]), pytest.approx(pings.time[20])]]


def test_status_prints_a_dive_s_ping_gaps(tmp_path):
    from typer.testing import CliRunner
    from crustflow.cli import app

    cruise = build_cruise(tmp_path / "in", constants={"ping_gap_min_s": 2.0})
    ingest(cruise, tmp_path / "s.zarr", settle_s=0.0)
    result = CliRunner().invoke(app, ["status", "--store", str(tmp_path / "s.zarr")])
    assert "ping gaps D01: 2 stretch(es) of navigated track without a ping, the longest 289 s" in " ".join(result.output.split())


def test_gaps_in_the_pings_over_no_ground_are_not_partial_data():
    # the navigation logged before the probe starts (descent, camera off too) leaves a gap over no valid cell; a lost
    # ping file over surveyed ground leaves its cells without thickness: only that makes the results partial
    from crustflow.config import Config
    from crustflow.products.completeness import gaps_leave_out_ground
    from crustflow.products.summary import _replace_ping_gaps

    config = Config()
    assert not gaps_leave_out_ground([{"area_m2": 0.0}, {"area_m2": 0.2}], 100.0, config)     # 0.2 % of the dive
    assert gaps_leave_out_ground([{"area_m2": 0.0}, {"area_m2": 6.1}], 36.8, config)
    assert not gaps_leave_out_ground([{"area_m2": 6.1}], 0.0, config)
    gap = {"dive": "D01", "what": "pings missing", "t_start": 0.0, "t_end": 5.0}
    other = {"dive": "D02", "what": "pings missing", "t_start": 0.0, "t_end": 5.0}
    state = {"missing": [gap, other], "complete": False,
             "dives": {"D01": {"missing": [gap], "complete": False}, "D02": {"missing": [other], "complete": False}}}
    _replace_ping_gaps(state, "D01", [])
    assert state["dives"]["D01"] == {"missing": [], "complete": True} and state["missing"] == [other]
    assert not state["complete"]
    _replace_ping_gaps(state, "D02", [{**other, "area_m2": 3.0}])
    assert state["missing"] == [{**other, "area_m2": 3.0}] and not state["dives"]["D02"]["complete"]
