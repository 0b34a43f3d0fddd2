"""Issue #15, corrections: a correction that fails after COMPLETE withdraws the version it replaces; a corrected
nav.csv re-checks the tiles and pings checked against it (and `process` reruns that dive's sections only);
duplicates converge in one run. Small cruises of tests/builders (seconds each)."""
import json

import pytest
from typer.testing import CliRunner

from crustflow.cli import app
from crustflow.io.writers import write_nav_csv, write_pings_nc
from crustflow.pipeline import plan
from crustflow.products.completeness import cruise_completeness, exit_code
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore, layout, read_record
from tests.builders import T0, age, build_cruise, make_nav, make_pings

PINGS = "pings/pings_000.nc"


@pytest.fixture
def cruise(tmp_path):
    return build_cruise(tmp_path / "incoming", seconds=120, points_per_tile=1500)


def _ingest(cruise, tmp_path):
    [report] = ingest(cruise, tmp_path / "store.zarr")
    return report, CruiseStore(tmp_path / "store.zarr")


def _dive(store):
    return store.manifest()["dives"]["D01"]


# --- a correction that fails after COMPLETE ----------------------------------------
def test_a_correction_that_fails_after_complete_withdraws_the_old_version(cruise, tmp_path):
    _, store = _ingest(cruise, tmp_path)
    old = _dive(store)["files"][PINGS]
    bad = cruise / "D01" / PINGS
    bad.write_bytes(bad.read_bytes()[:5000])                   # the ship's correction arrives broken
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    label = f"D01/{PINGS}"
    assert "complete NetCDF4" in report.quarantined[label] and "withdrawn from use" in report.quarantined[label]
    assert "the ship replaced it" in report.withdrawn[label] and "20 pings" in report.withdrawn[label]
    info = _dive(store)
    assert PINGS not in info["files"]                          # the readers no longer see the old bytes
    q = info["quarantined"][PINGS]
    assert q["withdrawn"]["sha256"] == old["sha256"] and q["withdrawn"]["part"] == old["part"]
    assert (store.path / old["part"] / "zarr.json").exists()  # kept, not read: nothing lost
    assert store.pings("D01").sizes["ping"] == 20              # only the other ping file is used
    assert "withdrawn" in (store.path / (q["copy"] + ".error.txt")).read_text()
    facts = cruise_completeness(store)
    assert not facts["complete"] and exit_code(facts, allow_partial=False) == 3
    [missing] = [m for m in facts["missing"] if m.get("file") == PINGS]
    assert missing["what"] == "quarantined" and "withdrawn from use" in missing["reason"]
    before = (store.path / layout.MANIFEST).read_bytes()
    again, store = _ingest(cruise, tmp_path)                   # a rerun says the same and writes nothing
    assert again.withdrawn == report.withdrawn and not again.ingested
    assert (store.path / layout.MANIFEST).read_bytes() == before
    write_pings_nc(bad, make_pings(T0, seed=99))               # a valid correction
    age(cruise)
    fixed, store = _ingest(cruise, tmp_path)
    assert fixed.ingested == [label] and fixed.replaced == [label] and not fixed.withdrawn
    entry = _dive(store)["files"][PINGS]
    assert [h["sha256"] for h in entry["history"]] == [old["sha256"]]
    assert not _dive(store)["quarantined"] and not (store.path / old["part"]).exists()
    assert store.pings("D01").sizes["ping"] == 40


def test_the_cli_says_a_withdrawn_version_and_exits_3(cruise, tmp_path):
    runner = CliRunner()
    store = tmp_path / "store.zarr"
    assert runner.invoke(app, ["ingest", str(cruise), "--store", str(store)]).exit_code == 0
    bad = cruise / "D01" / PINGS
    bad.write_bytes(bad.read_bytes()[:5000])
    age(cruise)
    result = runner.invoke(app, ["ingest", str(cruise), "--store", str(store)])
    assert result.exit_code == 3, result.output
    assert "1 withdrawn" in result.output and "earlier version is withdrawn from use" in result.output
    status = json.loads(runner.invoke(app, ["status", "--store", str(store), "--json"]).output)
    assert "withdrawn from use" in status["dives"][0]["quarantined"][PINGS]


def test_a_failed_nav_correction_takes_the_dive_out_of_processing(cruise, tmp_path):
    _, store = _ingest(cruise, tmp_path)
    nav_path = cruise / "D01" / "nav.csv"
    good = nav_path.read_bytes()
    lines = good.decode().splitlines()
    lines[7] = lines[7].replace(lines[7].split(",")[0], "not-a-time", 1)
    nav_path.write_text("\n".join(lines) + "\n")
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert "D01/nav.csv" in report.withdrawn and "nav.csv" not in _dive(store)["files"]
    assert not store.usable("D01") and plan(store) == []       # nothing is computed on the replaced track
    with pytest.raises(Exception, match="cannot be processed"):
        plan(store, ["D01"])
    assert all("waits for nav.csv" in report.pending[f"D01/{n}"]
               for n in ("points/tile_000.ply", "points/tile_002.las", PINGS))
    facts = cruise_completeness(store)
    assert {"no navigation", "quarantined"} <= {m["what"] for m in facts["missing"]}
    nav_path.write_bytes(good)                                 # the ship sends the good nav again
    age(cruise)
    back, store = _ingest(cruise, tmp_path)
    assert back.ingested == ["D01/nav.csv"] and not back.pending and not back.quarantined
    assert not _dive(store)["pending"] and not _dive(store)["quarantined"]
    assert store.usable("D01") and store.points("D01").sizes["point"] == 4500


# --- a corrected nav.csv re-checks what was checked against it ------------------------
def test_a_nav_correction_rechecks_tiles_and_pings_and_reruns_only_that_dives_sections(tmp_path):
    from crustflow.products.summary import process_cruise
    from tests.builders import synthetic_model

    dives = ("N01-D01", "N01-D02")
    cruise = build_cruise(tmp_path / "in", cruise="N01", dives=dives, seconds=60, points_per_tile=500, ping_files=1)
    [report] = ingest(cruise, tmp_path / "s.zarr")
    store = CruiseStore(tmp_path / "s.zarr")
    synthetic_model(store.model_path("m1"), "m1")
    assert process_cruise(store, model="m1")["counts"]["failed"] == 0
    before, other = (store.manifest()["dives"][d]["files"] for d in dives)
    nav = make_nav(60)
    nav.y = nav.y + 0.4                                        # a re-processed USBL track, 0.4 m north
    write_nav_csv(cruise / "N01-D01" / "nav.csv", nav)
    age(cruise)
    [report] = ingest(cruise, tmp_path / "s.zarr")
    d = "N01-D01/"
    assert report.replaced == [d + "nav.csv"]
    assert report.ingested == [d + "nav.csv", d + "points/tile_001.ply"]    # re-timed from the new track
    assert sorted(report.rechecked) == [d + "labels.geojson", d + "pings/pings_000.nc", d + "points/tile_000.ply",
                                        d + "points/tile_002.las"]          # labels: still over the track
    assert report.ready_dives() == ["N01-D01"]
    files = store.manifest()["dives"]["N01-D01"]["files"]
    nav_sha = files["nav.csv"]["sha256"]
    for name in ("points/tile_000.ply", "points/tile_001.ply", "points/tile_002.las", PINGS, "labels.geojson"):
        assert files[name]["checked"]["nav"] == nav_sha and files[name]["checked"]["judged_by"]["rules"] >= 1
    for name in ("points/tile_000.ply", "points/tile_002.las", PINGS, "labels.geojson"):   # bytes and part unchanged
        assert files[name]["part"] == before[name]["part"]
    assert files["points/tile_001.ply"]["part"] != before["points/tile_001.ply"]["part"]
    assert store.manifest()["dives"]["N01-D02"]["files"] == other          # the other dive untouched
    [again] = ingest(cruise, tmp_path / "s.zarr")               # converged: nothing re-checked twice
    assert not again.rechecked and not again.ingested
    facts = cruise_completeness(store)                         # the results stand on the old track: said
    assert {(m["dive"], m["what"]) for m in facts["missing"]} == {("N01-D01", "section stale")}
    records = []
    result = process_cruise(store, model="m1", progress=records.append)
    computed = {(r["dive"], r["stage"]) for r in records if not r.get("skipped")}
    skipped = {(r["dive"], r["stage"]) for r in records if r.get("skipped")}
    assert computed == {("N01-D01", s) for s in ("visual", "acoustic", "fusion")}
    assert skipped == {("N01-D02", s) for s in ("visual", "acoustic", "fusion")}
    assert result["counts"]["failed"] == 0 and cruise_completeness(store)["complete"]
    assert read_record(store, "N01-D01", "visual", 0)["inputs"]["nav"] == [files["nav.csv"]["part"]]


def test_a_dive_processed_before_its_last_ping_file_is_stale_until_processed_again(tmp_path):
    from crustflow.products.summary import process_cruise
    from tests.builders import synthetic_model

    cruise = build_cruise(tmp_path / "in", cruise="P01", dives=("P01-D01",), complete=False, seconds=60,
                          points_per_tile=500, ping_files=1)
    ingest(cruise, tmp_path / "s.zarr")
    store = CruiseStore(tmp_path / "s.zarr")
    synthetic_model(store.model_path("m1"), "m1")
    process_cruise(store, model="m1")
    assert {m["what"] for m in cruise_completeness(store)["missing"]} == {"dive not complete"}
    write_pings_nc(cruise / "P01-D01" / "pings" / "pings_001.nc", make_pings(T0 + 10, seed=1))
    (cruise / "P01-D01" / "COMPLETE").touch()
    age(cruise)
    [report] = ingest(cruise, tmp_path / "s.zarr")
    assert report.ready_dives() == ["P01-D01"]
    facts = cruise_completeness(store)
    assert {m["what"] for m in facts["missing"]} == {"section stale"} and exit_code(facts, allow_partial=False) == 3
    process_cruise(store, model="m1")
    assert cruise_completeness(store)["complete"]


def test_tiles_and_pings_that_fail_against_a_corrected_nav_are_withdrawn(cruise, tmp_path):
    _ingest(cruise, tmp_path)
    nav = make_nav(120)
    nav.time = nav.time + 1000.0                               # the corrected clock: 1000 s later
    write_nav_csv(cruise / "D01" / "nav.csv", nav)
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert set(report.ingested) == {"D01/nav.csv", "D01/points/tile_001.ply"}   # untimed: timed from the new nav
    for name in ("points/tile_000.ply", "points/tile_002.las", PINGS, "pings/pings_001.nc"):
        assert "outside" in report.quarantined[f"D01/{name}"]
        assert "fails its checks against the dive's corrected nav.csv" in report.withdrawn[f"D01/{name}"]
        assert name not in _dive(store)["files"]
    assert store.points("D01").sizes["point"] == 1500 and store.pings("D01") is None
    nav.time = nav.time - 1000.0                               # and back: the same files pass again
    write_nav_csv(cruise / "D01" / "nav.csv", nav)
    age(cruise)
    back, store = _ingest(cruise, tmp_path)
    assert not back.quarantined and not _dive(store)["quarantined"]
    assert store.points("D01").sizes["point"] == 4500 and store.pings("D01").sizes["ping"] == 40


# --- duplicates converge in one run ------------------------------------------------
def test_a_duplicate_whose_original_is_corrected_is_ingested_in_the_same_run(cruise, tmp_path):
    pings = cruise / "D01" / "pings"
    _ingest(cruise, tmp_path)
    (pings / "again.nc").write_bytes((pings / "pings_001.nc").read_bytes())   # sorts before its original
    age(cruise)
    report, _ = _ingest(cruise, tmp_path)
    assert report.duplicates == {"D01/pings/again.nc": "pings/pings_001.nc"}
    write_pings_nc(pings / "pings_001.nc", make_pings(T0 + 30, seed=7))       # the original is corrected
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert sorted(report.ingested) == ["D01/pings/again.nc", "D01/pings/pings_001.nc"] and not report.duplicates
    assert not _dive(store).get("duplicates") and store.pings("D01").sizes["ping"] == 60
    again, _ = _ingest(cruise, tmp_path)
    assert not again.ingested and not again.duplicates
    files = _dive(store)["files"]
    assert files["pings/again.nc"]["sha256"] == files["pings/pings_001.nc"]["history"][0]["sha256"]


def test_a_copy_of_the_old_version_overlaps_the_corrected_file_in_the_same_run(cruise, tmp_path):
    """The duplicate's original corrected with pings of the same times: the copy of the old version now holds
    pings of the corrected file's time (counted twice): judged again in that run, as an overlap; and when the
    original is withdrawn later, the copy is judged again and ingested."""
    pings = cruise / "D01" / "pings"
    _ingest(cruise, tmp_path)
    (pings / "again.nc").write_bytes((pings / "pings_001.nc").read_bytes())
    age(cruise)
    _ingest(cruise, tmp_path)
    write_pings_nc(pings / "pings_001.nc", make_pings(T0 + 10, seed=7))       # corrected: the same times
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert report.ingested == ["D01/pings/pings_001.nc"] and not report.duplicates
    assert "which overlaps pings/pings_001.nc's" in report.quarantined["D01/pings/again.nc"]
    assert store.pings("D01").sizes["ping"] == 40
    (pings / "pings_001.nc").write_bytes(b"broken")                           # a correction that fails: withdrawn
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert "D01/pings/pings_001.nc" in report.withdrawn and report.ingested == ["D01/pings/again.nc"]
    assert "pings/again.nc" not in _dive(store)["quarantined"] and store.pings("D01").sizes["ping"] == 40
