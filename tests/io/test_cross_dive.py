"""Rules across the dives of a cruise: one vehicle cannot fly two dives at one time (issue #15)."""
from __future__ import annotations

import os
import shutil

from crustflow.io.writers import write_dive_toml, write_nav_csv
from crustflow.products.completeness import cruise_completeness
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from tests.builders import CRS, T0, age, build_cruise, make_nav

SMALL = {"seconds": 60, "points_per_tile": 500, "ping_files": 1}


def _copy_dive(cruise, source: str, target: str) -> None:
    """``cp -al source target`` and the dive id changed in the copy's dive.toml (its own file, not a link)."""
    shutil.copytree(cruise / source, cruise / target, copy_function=os.link)
    toml = cruise / target / "dive.toml"
    text = toml.read_text().replace(f'id = "{source}"', f'id = "{target}"')
    toml.unlink()
    toml.write_text(text)
    age(cruise)


def _second_vehicle_elsewhere(cruise, vehicle: str) -> None:
    """X01-D02 as another vehicle's dive (``vehicle``, empty for none named) at D01's times, 200 m north, with its
    navigation alone."""
    write_dive_toml(cruise / "X01-D02" / "dive.toml", "X01-D02", "X01", crs=CRS, vehicle=vehicle, kind="rov")
    nav = make_nav(60)
    nav.y = nav.y + 200.0
    write_nav_csv(cruise / "X01-D02" / "nav.csv", nav)
    shutil.rmtree(cruise / "X01-D02" / "points")
    shutil.rmtree(cruise / "X01-D02" / "pings")
    (cruise / "X01-D02" / "labels.geojson").unlink()
    age(cruise)


def test_a_dive_delivered_twice_under_another_id_is_quarantined_naming_both_dives_and_times(tmp_path):
    cruise = build_cruise(tmp_path / "in", cruise="X01", dives=("X01-D01",), **SMALL)
    _copy_dive(cruise, "X01-D01", "X01-D03")
    [report] = ingest(cruise, tmp_path / "s.zarr")
    error = report.quarantined["X01-D03/nav.csv"]
    assert "X01-D01/nav.csv" in error and "vehicle 'Boss-A'" in error
    assert f"{T0:.3f}-{T0 + 59.9:.3f} s" in error                  # both ranges: here the same
    assert [f for f in report.ingested if f.startswith("X01-D03/")] == ["X01-D03/dive.toml"]
    assert all("waits for nav.csv" in why for f, why in report.pending.items() if f.startswith("X01-D03/"))
    store = CruiseStore(tmp_path / "s.zarr")
    assert store.manifest()["dives"]["X01-D01"]["files"]["nav.csv"]             # the first one is kept
    state = cruise_completeness(store)                         # D03: its nav.csv quarantined, and no navigation
    assert [m["file"] for m in state["dives"]["X01-D03"]["missing"] if m.get("file") == "nav.csv"] == ["nav.csv"] * 2
    assert not any(m.get("file") for m in state["dives"]["X01-D01"]["missing"])
    [overlap] = [m for m in state["missing"] if m["what"] == "overlap"]
    assert overlap["dive"] == "X01-D03" and overlap["of"] == "X01-D01/nav.csv"
    assert overlap["reason"].startswith("not missing data: it holds navigation of the time of X01-D01/nav.csv")
    [again] = ingest(cruise, tmp_path / "s.zarr")                              # judged once, not re-read
    assert again.quarantined["X01-D03/nav.csv"] == error and not again.ingested


def test_dives_of_one_vehicle_that_only_touch_in_time_are_both_ingested(tmp_path):
    cruise = build_cruise(tmp_path / "in", cruise="X01", dives=("X01-D01", "X01-D02"), **SMALL)
    write_nav_csv(cruise / "X01-D02" / "nav.csv", make_nav(60, t0=T0 + 59.9))  # starts at D01's last fix
    for tile in (cruise / "X01-D02" / "points").iterdir():
        tile.unlink()
    shutil.rmtree(cruise / "X01-D02" / "pings")
    age(cruise)
    [report] = ingest(cruise, tmp_path / "s.zarr")
    assert "X01-D02/nav.csv" in report.ingested and not report.quarantined


def test_two_vehicles_at_one_time_in_other_places_are_both_ingested_but_not_on_one_track(tmp_path):
    cruise = build_cruise(tmp_path / "in", cruise="X01", dives=("X01-D01", "X01-D02"), **SMALL)
    _second_vehicle_elsewhere(cruise, "Hyper-Dolphin")
    [report] = ingest(cruise, tmp_path / "s.zarr")
    assert "X01-D02/nav.csv" in report.ingested and not report.quarantined
    _copy_dive(cruise, "X01-D01", "X01-D04")                # D01 again, its vehicle renamed as well
    toml = cruise / "X01-D04" / "dive.toml"
    toml.write_text(toml.read_text().replace('vehicle = "Boss-A"', 'vehicle = "Boss-B"'))
    age(cruise)
    [report] = ingest(cruise, tmp_path / "s.zarr")
    error = report.quarantined["X01-D04/nav.csv"]
    assert "X01-D01/nav.csv" in error and "same track" in error and "X01-D02" not in error


def test_a_dive_without_a_vehicle_named_at_the_time_of_another_is_judged_by_its_track(tmp_path):
    # an unnamed vehicle may be another one (an ROV beside the AUV): its dive is a copy only if it is on the same track
    cruise = build_cruise(tmp_path / "in", cruise="X01", dives=("X01-D01", "X01-D02"), **SMALL)
    _second_vehicle_elsewhere(cruise, "")
    [report] = ingest(cruise, tmp_path / "s.zarr")
    assert "X01-D02/nav.csv" in report.ingested and not report.quarantined
    _copy_dive(cruise, "X01-D01", "X01-D05")                # D01 again, with no vehicle named
    toml = cruise / "X01-D05" / "dive.toml"
    toml.write_text(toml.read_text().replace('vehicle = "Boss-A"', 'vehicle = ""'))
    age(cruise)
    [report] = ingest(cruise, tmp_path / "s.zarr")
    error = report.quarantined["X01-D05/nav.csv"]
    assert "X01-D01/nav.csv" in error and "same track" in error and "not named" in error
