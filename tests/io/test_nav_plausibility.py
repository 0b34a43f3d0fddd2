"""A navigation that parses but cannot be a track: frozen at one position, or with x and y exchanged (#15)."""
from __future__ import annotations

import numpy as np

from crustflow.io.writers import write_nav_csv
from crustflow.products.completeness import cruise_completeness
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from tests.builders import age, build_cruise, make_nav

SMALL = {"seconds": 60, "points_per_tile": 500, "ping_files": 1}


def _cruise_with_nav(tmp_path, nav, **constants):
    cruise = build_cruise(tmp_path / "in", cruise="F01", dives=("F01-D01",), constants=constants, **SMALL)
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


def test_a_jump_is_quarantined_at_the_default_speed_limit_and_ingested_under_a_cruises_higher_one(tmp_path):
    nav = make_nav(60)
    nav.x[300:] += 0.6                          # 0.61 m in 0.1 s from fix 299 to fix 300 (file row 302): 6.1 m/s
    [report] = ingest(_cruise_with_nav(tmp_path / "default", nav), tmp_path / "default.zarr")
    error = report.quarantined["F01-D01/nav.csv"]
    assert "row 302, columns 'x', 'y'" in error and "at most 5 m/s (nav_max_speed_m_s)" in error
    [report] = ingest(_cruise_with_nav(tmp_path / "fast", nav, nav_max_speed_m_s=10.0), tmp_path / "fast.zarr")
    assert "F01-D01/nav.csv" in report.ingested and not report.quarantined
    assert CruiseStore(tmp_path / "fast.zarr").config().nav_max_speed_m_s == 10.0


def test_a_vehicle_landed_or_holding_station_is_not_a_frozen_navigation(tmp_path):
    # position, depth and heading steady for 20 s while the attitude sensors read their noise: a vehicle on the
    # seafloor taking a sample, not a positioning dropout (the same stretch with the heading turning is one)
    nav = _held(make_nav(60), 200, 399)
    nav.roll = np.random.default_rng(0).normal(0.0, 0.05, len(nav.roll))
    [report] = ingest(_cruise_with_nav(tmp_path / "landed", nav), tmp_path / "landed.zarr")
    assert "F01-D01/nav.csv" in report.ingested and "F01-D01/nav.csv" not in report.warnings
    nav.heading = nav.heading + np.linspace(0.0, 30.0, len(nav.heading))
    [report] = ingest(_cruise_with_nav(tmp_path / "turning", nav), tmp_path / "turning.zarr")
    assert "rows 202-401" in report.warnings["F01-D01/nav.csv"]


def test_the_crs_area_of_use_is_checked_across_the_antimeridian():
    from crustflow.io.nav import within_longitudes

    # UTM zone 60N (174-180 deg E): a track that crosses 180 deg lies within the zone's margin; PDC Mercator's area
    # runs from 98.69 deg E eastward across 180 to 68 deg W, so 160 deg E and 150 deg W are inside, 0 deg is not
    assert within_longitudes(np.array([179.9, -179.9]), 174.0, 180.0, 5.0).all()
    assert not within_longitudes(np.array([-170.0]), 174.0, 180.0, 5.0).any()
    assert within_longitudes(np.array([160.0, -150.0]), 98.69, -68.0, 0.0).all()
    assert not within_longitudes(np.array([0.0, 90.0]), 98.69, -68.0, 0.0).any()
    assert within_longitudes(np.array([138.0]), 138.0, 144.0, 0.0).all()          # an ordinary zone, 54N
    assert not within_longitudes(np.array([150.0, 130.0]), 138.0, 144.0, 5.0).any()


def test_a_track_across_the_antimeridian_in_utm_60_is_not_quarantined(tmp_path):
    import pyproj

    from crustflow.io.nav import check_in_crs_area

    nav = make_nav(60)
    to_utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32660", always_xy=True)
    lon = np.linspace(179.9, 180.1, len(nav.x))
    nav.x, nav.y = (np.asarray(v, float) for v in to_utm.transform(np.where(lon > 180, lon - 360, lon),
                                                                      np.full(len(lon), 15.0)))
    check_in_crs_area(tmp_path / "nav.csv", nav, "EPSG:32660", margin_deg=5.0)          # no error


def test_the_pings_of_a_frozen_stretch_have_no_position_of_their_own_and_are_flagged_bad_pose(tmp_path):
    from crustflow.acoustic.thickness import Region, held_pings, ping_footprints
    from crustflow.stages.acoustic import dive_pose

    nav = _held(make_nav(60), 200, 399)         # 19.9 s held at fix 200's position
    ingest(_cruise_with_nav(tmp_path, nav), tmp_path / "s.zarr")
    store = CruiseStore(tmp_path / "s.zarr")
    pose = dive_pose(store, "F01-D01")
    [(t_min, t_max)] = pose.held
    assert (t_min, t_max) == (float(nav.time[200]), float(nav.time[399]))
    # up to the first true fix after the stretch: a ping before it is interpolated from the held position
    between = (nav.time[399] + nav.time[400]) / 2
    times = np.array([nav.time[100], nav.time[200], nav.time[201], nav.time[300], nav.time[399], between,
                      nav.time[400], nav.time[450]])
    flagged = [False, False, True, True, True, True, False, False]
    assert held_pings(times, pose.held, pose.time).tolist() == flagged
    n = len(times)
    region = Region(None, None, None, None, np.full(n, 10), np.full(n, 2e-3))    # a seafloor echo at 1.5 m
    feet = ping_footprints(region, times, np.zeros(n), np.zeros(n), pose, None, store.config())
    assert feet["bad_pose"].tolist() == flagged
    assert np.isnan(feet["hit"][2:6]).all() and np.isfinite(feet["hit"][[0, 1, 6, 7]]).all()
