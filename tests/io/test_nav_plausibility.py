"""A navigation that parses but cannot be a track: frozen at one position, or with x and y exchanged (#15)."""
from __future__ import annotations

import numpy as np

from crustflow.io.writers import write_nav_csv
from crustflow.products.completeness import cruise_completeness
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from tests.builders import age, build_cruise, make_nav

SMALL = {"seconds": 60, "points_per_tile": 500, "ping_files": 1}


def _cruise_with_nav(tmp_path, nav):
    cruise = build_cruise(tmp_path / "in", cruise="F01", dives=("F01-D01",), **SMALL)
    write_nav_csv(cruise / "F01-D01" / "nav.csv", nav)
    age(cruise)
    return cruise


def _held(nav, first: int, last: int):
    """``nav`` with fixes ``first``..``last`` held at fix ``first``'s position, the track going on from there."""
    along = np.hypot(np.diff(nav.x), np.diff(nav.y))
    along[first:last] = 0.0
    s = np.concatenate([[0.0], np.cumsum(along)])
    nav.x, nav.y = nav.x[0] + s, nav.y[0] + 0.2 * np.sin(s / 5)
    return nav


def test_a_nav_frozen_at_one_position_is_quarantined_naming_its_rows(tmp_path):
    nav = make_nav(60)
    nav.x[:] = nav.x[0]
    nav.y[:] = nav.y[0]
    [report] = ingest(_cruise_with_nav(tmp_path, nav), tmp_path / "s.zarr")
    error = report.quarantined["F01-D01/nav.csv"]
    assert "rows 2-601, columns 'x', 'y'" in error and "frozen navigation" in error and "100 %" in error


def test_a_frozen_stretch_inside_a_good_nav_flags_its_rows_and_the_dive_is_partial(tmp_path):
    nav = _held(make_nav(60), 200, 399)         # 19.9 s held at the position of fix 200 (file row 202)
    [report] = ingest(_cruise_with_nav(tmp_path, nav), tmp_path / "s.zarr")
    assert "F01-D01/nav.csv" in report.ingested
    assert "rows 202-401" in report.warnings["F01-D01/nav.csv"]
    [stretch] = CruiseStore(tmp_path / "s.zarr").manifest()["dives"]["F01-D01"]["files"]["nav.csv"]["frozen"]
    assert stretch["rows"] == [202, 401] and stretch["n"] == 200
    [entry] = [m for m in cruise_completeness(CruiseStore(tmp_path / "s.zarr"))["missing"]
               if m["what"] == "navigation frozen"]
    assert entry["file"] == "nav.csv" and "rows 202-401" in entry["reason"] and entry["held"] == 200


def test_a_short_hold_is_not_a_frozen_navigation(tmp_path):
    nav = _held(make_nav(60), 200, 249)         # 4.9 s: under nav_frozen_min_s
    [report] = ingest(_cruise_with_nav(tmp_path, nav), tmp_path / "s.zarr")
    assert "F01-D01/nav.csv" in report.ingested and "F01-D01/nav.csv" not in report.warnings


def test_a_nav_with_x_and_y_exchanged_is_quarantined_saying_so_not_its_tiles(tmp_path):
    nav = make_nav(60)
    nav.x, nav.y = nav.y.copy(), nav.x.copy()
    [report] = ingest(_cruise_with_nav(tmp_path, nav), tmp_path / "s.zarr")
    error = report.quarantined["F01-D01/nav.csv"]
    assert "row 2, columns 'x', 'y'" in error and "area of use" in error and "x and y exchanged" in error
    assert list(report.quarantined) == ["F01-D01/nav.csv"]          # the tiles wait for a nav, not blamed


def test_a_nav_in_another_zone_is_quarantined_without_blaming_a_swap(tmp_path):
    nav = make_nav(60)
    nav.x = nav.x + 4.0e6                       # far east of UTM 54N, and not a swap either
    [report] = ingest(_cruise_with_nav(tmp_path, nav), tmp_path / "s.zarr")
    error = report.quarantined["F01-D01/nav.csv"]
    assert "another CRS" in error and "exchanged" not in error
