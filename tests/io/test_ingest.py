"""Ingestion: end to end, idempotent, incremental, re-sent files, quarantine, locks, kills."""
import json
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from crustflow.errors import StoreLockedError
from crustflow.stages.ingest import ingest
from crustflow.io.points import read_tile
from crustflow.store import CruiseStore, StoreLock, layout
from crustflow.io.writers import write_nav_csv, write_pings_nc
from crustflow.products.status import store_status
from tests.builders import T0, age, build_cruise, make_nav, make_pings

TIME_KEYS = {"ingested_at", "at", "replaced_at", "crustflow_version"}


def _strip_times(value):
    if isinstance(value, dict):
        return {k: _strip_times(v) for k, v in value.items() if k not in TIME_KEYS}
    if isinstance(value, list):
        return [_strip_times(v) for v in value]
    return value


def store_content(path):
    """Everything a reader can see: the manifest (without timestamps) and every visible part's arrays."""
    store = CruiseStore(path)
    manifest = store.manifest()
    content = {"manifest": _strip_times(manifest), "parts": {}}
    for part in sorted(store.visible_parts(manifest)):
        ds = store._open(part)
        content["parts"][part] = {name: ds[name].values.tobytes() for name in sorted(ds.data_vars)}
    return content


@pytest.fixture
def cruise(tmp_path):
    return build_cruise(tmp_path / "incoming")


def test_end_to_end(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    [report] = ingest(cruise, store_path)
    assert len(report.ingested) == 9 and not report.pending and not report.quarantined
    store = CruiseStore(store_path)
    status = store_status(store)
    [dive] = status["dives"]
    assert dive["points"] == 12000 and dive["pings"] == 40 and dive["point_tiles"] == 3 and dive["ping_files"] == 2
    assert dive["track_length_m"] == pytest.approx(30.0, abs=0.01) and dive["sections"] == 4
    assert status["samples"] == 2 and status["cruise"] == "TEST01"
    points = store.points("D01")
    t = points["time"].values
    assert len(t) == 12000
    # tile_001 has no time: each point gets the time of the nearest navigation fix in x/y
    nav = store.nav("D01")
    tile = read_tile(cruise / "D01" / "points" / "tile_001.ply")
    order_in_store = store.points("D01", T0 + 100, T0 + 200)
    nearest = np.argmin(np.hypot(nav["x"].values[None, :] - tile.x[:50, None],
                                 nav["y"].values[None, :] - tile.y[:50, None]), axis=1)
    sel = np.isin(order_in_store["x"].values, tile.x[:50])
    by_x = dict(zip(order_in_store["x"].values[sel], order_in_store["time"].values[sel]))
    assert np.allclose([by_x[x] for x in tile.x[:50]], nav["time"].values[nearest])
    # points are sorted by time within a tile; pings match their source
    for entry in (e for e in store.manifest()["dives"]["D01"]["files"].values() if e["kind"] == "points"):
        assert np.all(np.diff(store._open(entry["part"])["time"].values) >= 0)
    assert np.array_equal(store.pings("D01")["amplitude"].values[:20], make_pings(T0, seed=0).amplitude)


def test_sections_are_10m_pieces_with_stable_ids(cruise, tmp_path):
    ingest(cruise, tmp_path / "s.zarr")
    sections = CruiseStore(tmp_path / "s.zarr").sections("D01")
    assert list(sections["section_id"].values) == ["D01/s00000", "D01/s00001", "D01/s00002", "D01/s00003"]
    lengths = sections["s_end_m"].values - sections["s_start_m"].values
    assert np.allclose(lengths[:3], 10.0) and lengths[3] < 0.1
    assert np.all(sections["t_end"].values[:-1] == sections["t_start"].values[1:])
    assert sections["t_start"].values[1] == pytest.approx(T0 + 100.0, abs=0.11)  # 10 m at 0.1 m/s


def test_rerun_changes_nothing(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    ingest(cruise, store_path)
    manifest_bytes = (store_path / layout.MANIFEST).read_bytes()
    listing = sorted(p.relative_to(store_path).as_posix() for p in store_path.rglob("*") if layout.STAT_CACHE.split("/")[0] not in p.parts)
    [report] = ingest(cruise, store_path)
    assert report.ingested == [] and report.unchanged == 9
    assert (store_path / layout.MANIFEST).read_bytes() == manifest_bytes
    assert sorted(p.relative_to(store_path).as_posix() for p in store_path.rglob("*") if layout.STAT_CACHE.split("/")[0] not in p.parts) == listing


def test_resent_same_content_is_a_noop(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    ingest(cruise, store_path)
    before = (store_path / layout.MANIFEST).read_bytes()
    target = cruise / "D01" / "pings" / "pings_000.nc"
    target.write_bytes(target.read_bytes())  # re-sent: new mtime, same bytes
    age(cruise)
    [report] = ingest(cruise, store_path)
    assert report.ingested == [] and (store_path / layout.MANIFEST).read_bytes() == before


def test_corrected_file_replaces_old_and_keeps_history(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    ingest(cruise, store_path)
    old = CruiseStore(store_path).manifest()["dives"]["D01"]["files"]["pings/pings_000.nc"]
    write_pings_nc(cruise / "D01" / "pings" / "pings_000.nc", make_pings(T0, seed=99))
    age(cruise)
    [report] = ingest(cruise, store_path)
    assert report.replaced == ["D01/pings/pings_000.nc"]
    store = CruiseStore(store_path)
    new = store.manifest()["dives"]["D01"]["files"]["pings/pings_000.nc"]
    assert new["sha256"] != old["sha256"] and new["history"][0]["sha256"] == old["sha256"]
    assert "replaced_at" in new["history"][0]
    assert not (store_path / old["part"]).exists()
    assert store.pings("D01")["ping"].size == 40
    assert np.array_equal(store.pings("D01")["amplitude"].values[:20], make_pings(T0, seed=99).amplitude)


def test_corrected_nav_reassigns_point_times(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    ingest(cruise, store_path)
    nav = make_nav(300)
    nav.time = nav.time + 1000.0
    write_nav_csv(cruise / "D01" / "nav.csv", nav)
    age(cruise)
    [report] = ingest(cruise, store_path)
    assert set(report.ingested) == {"D01/nav.csv", "D01/points/tile_001.ply"}
    entry = CruiseStore(store_path).manifest()["dives"]["D01"]["files"]["points/tile_001.ply"]
    assert entry["time_source"] == "nav" and entry["t_min"] >= T0 + 1000.0


def test_new_files_are_added(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    ingest(cruise, store_path)
    write_pings_nc(cruise / "D01" / "pings" / "pings_002.nc", make_pings(T0 + 30, seed=5))
    age(cruise)
    [report] = ingest(cruise, store_path)
    assert report.ingested == ["D01/pings/pings_002.nc"]
    assert CruiseStore(store_path).pings("D01")["ping"].size == 60


def test_files_still_arriving_stay_pending_then_quarantine_after_complete(tmp_path):
    cruise = build_cruise(tmp_path / "incoming", complete=False)
    store_path = tmp_path / "store.zarr"
    bad = cruise / "D01" / "pings" / "pings_001.nc"
    bad.write_bytes(bad.read_bytes()[:5000])              # truncated, still being copied
    fresh = cruise / "D01" / "pings" / "pings_009.nc"
    write_pings_nc(fresh, make_pings(T0 + 90, seed=9))    # just written: not settled
    age(bad.parent.parent / "nav.csv")
    os.utime(bad, (time.time() - 60, time.time() - 60))
    [report] = ingest(cruise, store_path, settle_s=5.0)
    assert "does not parse yet" in report.pending["D01/pings/pings_001.nc"]
    assert "still being written" in report.pending["D01/pings/pings_009.nc"]
    assert not report.quarantined
    store = CruiseStore(store_path)
    assert store_status(store)["dives"][0]["files_pending"] == 2
    (cruise / "D01" / "COMPLETE").touch()
    [report] = ingest(cruise, store_path, settle_s=5.0)
    assert "complete NetCDF4" in report.quarantined["D01/pings/pings_001.nc"]
    assert "D01/pings/pings_009.nc" in report.ingested
    manifest = CruiseStore(store_path).manifest()["dives"]["D01"]
    q = manifest["quarantined"]["pings/pings_001.nc"]
    assert "pings_001.nc" in q["error"] and (store_path / q["copy"]).read_bytes() == bad.read_bytes()
    assert not manifest["pending"]
    [again] = ingest(cruise, store_path)                 # still reported, not retried, not duplicated
    assert list(again.quarantined) == ["D01/pings/pings_001.nc"] and again.ingested == []
    write_pings_nc(bad, make_pings(T0 + 10, seed=1))      # the ship re-sends it whole
    age(cruise)
    [fixed] = ingest(cruise, store_path)
    assert fixed.ingested == ["D01/pings/pings_001.nc"]
    assert not CruiseStore(store_path).manifest()["dives"]["D01"]["quarantined"]


def test_dive_with_bad_dive_toml_is_quarantined_not_half_ingested(cruise, tmp_path):
    (cruise / "D01" / "dive.toml").write_text('[dive]\nid = "D01"\ncruise = "TEST01"\nkind = "auv"\ncrs = "EPSG:4326"\n')
    age(cruise)
    [report] = ingest(cruise, tmp_path / "store.zarr")
    assert "projected" in report.quarantined["D01/dive.toml"]
    assert report.ingested == ["samples.csv"]


def test_bad_dive_folder_name(cruise, tmp_path):
    (cruise / "bad name").mkdir()
    [report] = ingest(cruise, tmp_path / "store.zarr")
    assert "letters, digits" in report.quarantined["bad name"]


def test_folder_of_cruises(tmp_path):
    build_cruise(tmp_path / "incoming", cruise="C1")
    build_cruise(tmp_path / "incoming", cruise="C2", dives=("A", "B"))
    reports = ingest(tmp_path / "incoming", tmp_path / "stores")
    assert [r.store.split("/")[-1] for r in reports] == ["C1.zarr", "C2.zarr"]
    assert CruiseStore(tmp_path / "stores" / "C2.zarr").dives() == ["A", "B"]


def test_a_bad_cruise_in_a_folder_of_cruises_does_not_stop_the_others(tmp_path):
    from crustflow.errors import CrustflowError

    for name in ("C1", "C2", "C3"):
        build_cruise(tmp_path / "incoming", cruise=name, seconds=60, points_per_tile=500, ping_files=1)
    (tmp_path / "incoming" / "C2" / "cruise.toml").write_text('[cruise]\nid = "C2"\n[constantz]\nx = 1\n')
    with pytest.raises(CrustflowError, match=r"1 of 3 cruises not ingested.*constantz") as caught:
        ingest(tmp_path / "incoming", tmp_path / "stores")
    assert caught.value.exit_code == 2
    assert [r.store.split("/")[-1] for r in caught.value.reports] == ["C1.zarr", "C3.zarr"]
    assert CruiseStore(tmp_path / "stores" / "C3.zarr").has_nav("D01")


def test_second_writer_fails_with_a_clear_message(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    with StoreLock(store_path):
        with pytest.raises(StoreLockedError, match=r"another ingest is using this store \(pid \d+"):
            ingest(cruise, store_path, wait_s=0.2)
        result = subprocess.run([sys.executable, "-m", "crustflow.cli", "ingest", str(cruise), "--store", str(store_path)],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 2 and "another ingest is using this store" in result.stderr
    [report] = ingest(cruise, store_path)
    assert len(report.ingested) == 9


def test_two_concurrent_ingests_one_waits(cruise, tmp_path):
    store_path = tmp_path / "store.zarr"
    cmd = [sys.executable, "-m", "crustflow.cli", "ingest", str(cruise), "--store", str(store_path), "--wait", "120", "--json"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=240) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    ingested = sorted(len(json.loads(out)[0]["ingested"]) for out, _ in outs)
    assert ingested == [0, 9]
    CruiseStore(store_path)


@pytest.fixture(scope="module")
def kill_cruise(tmp_path_factory):
    root = tmp_path_factory.mktemp("kill")
    cruise = build_cruise(root / "incoming", points_per_tile=200_000, ping_files=6)
    reference = root / "reference.zarr"
    ingest(cruise, reference)
    return cruise, store_content(reference)


@pytest.mark.parametrize("kill_after_lines,extra_delay_s", [(0, 0.6), (1, 0.0), (2, 0.01), (4, 0.03), (7, 0.0), (8, 0.02)])
def test_sigkill_at_any_point_then_rerun_matches_uninterrupted(kill_cruise, tmp_path, kill_after_lines, extra_delay_s):
    cruise, reference = kill_cruise
    store_path = tmp_path / "killed.zarr"
    proc = subprocess.Popen([sys.executable, "-u", "-m", "crustflow.cli", "ingest", str(cruise), "--store", str(store_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env={**os.environ, "COLUMNS": "200"})
    seen = 0
    while seen < kill_after_lines:
        line = proc.stdout.readline()
        if not line:
            break
        seen += "ingested" in line
    time.sleep(extra_delay_s + random.Random(kill_after_lines).uniform(0, 0.02))
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "ingest finished before the kill: the test did not interrupt it"
    if store_path.exists() and (store_path / "zarr.json").exists():
        store = CruiseStore(store_path)                   # readable after the kill
        store_status(store)
        for part in store.visible_parts():
            ds = store._open(part)
            for name in ds.data_vars:
                ds[name].values                           # every visible array loads whole
    ingest(cruise, store_path)
    assert store_content(store_path) == reference
    store = CruiseStore(store_path)
    assert store.parts_on_disk() == store.visible_parts()  # nothing doubled, no orphans


def test_a_nav_and_samples_cut_inside_their_last_field_are_ingested_without_that_row(cruise, tmp_path):
    nav, samples = cruise / "D01" / "nav.csv", cruise / "samples.csv"
    nav.write_text(nav.read_text().rstrip("\n")[:-4])              # ...,90.000 cut to ...,90.
    samples.write_text(samples.read_text().rstrip("\n")[:-2])      # ...,80.0 cut to ...,80
    age(cruise)
    events = []
    [report] = ingest(cruise, tmp_path / "store.zarr", progress=lambda *e: events.append(e))
    assert "row 3001: the last row has no line end" in report.warnings["D01/nav.csv"]
    assert "samples.csv: row 3: the last row has no line end" in report.warnings["samples.csv"]
    assert ("warning", "D01", "nav.csv", report.warnings["D01/nav.csv"]) in events
    manifest = CruiseStore(tmp_path / "store.zarr").manifest()
    assert manifest["dives"]["D01"]["files"]["nav.csv"]["n"] == 2999
    assert manifest["dives"]["D01"]["files"]["nav.csv"]["warnings"] == [report.warnings["D01/nav.csv"]]
    assert manifest["cruise_files"]["samples.csv"]["n"] == 1


def test_a_changed_constant_is_reported_with_its_old_and_new_value(tmp_path):
    cruise = build_cruise(tmp_path / "in", seconds=60, points_per_tile=500, ping_files=1)
    [first] = ingest(cruise, tmp_path / "s.zarr")
    assert first.constants_changed == {}                       # a new store: nothing to compare with
    toml = cruise / "cruise.toml"                              # its [constants] table is the last one
    toml.write_text(toml.read_text() + "min_interface_snr = 5.0\nreport_colour_percentiles = [2.0, 98.0]\n")
    [report] = ingest(cruise, tmp_path / "s.zarr")
    assert not report.ingested and report.unchanged > 0       # no file changed: the constants alone did
    assert report.constants_changed == {"min_interface_snr": [6.0, 5.0],
                                        "report_colour_percentiles": [[1.0, 99.0], [2.0, 98.0]]}
    assert report.as_dict()["constants_changed"] == report.constants_changed
    [again] = ingest(cruise, tmp_path / "s.zarr")
    assert again.constants_changed == {}                       # said once, when the store took them
