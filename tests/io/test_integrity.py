"""Issue #15 at ingest: duplicates by content, part names, lost parts, change detection, what files are read,
settle time after COMPLETE, store errors and file modes. Each case on a one-minute decimated simulated dive."""
import dataclasses
import errno
import os
import shutil
import stat
import threading
import time

import re

import h5netcdf
import numpy as np
import pytest

from crustflow.errors import StoreError
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from tests.builders import age, settled_one_dive_cruise

DIVE = "IG-D01"


@pytest.fixture(scope="module")
def sim_dive(tmp_path_factory):
    return settled_one_dive_cruise(tmp_path_factory.mktemp("integrity"), "IG", seed=5)


@pytest.fixture
def cruise(sim_dive, tmp_path):
    folder = tmp_path / "IG"
    shutil.copytree(sim_dive, folder, symlinks=True)
    return folder


def _ingest(cruise, tmp_path, **options):
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.0, **options)
    return report, CruiseStore(tmp_path / "store.zarr")


# --- duplicates by content ---------------------------------------------------
def test_same_tile_under_a_second_name_is_a_duplicate_counted_once(cruise, tmp_path):
    report, store = _ingest(cruise, tmp_path)
    n_points, n_pings = store.points(DIVE).sizes["point"], store.pings(DIVE).sizes["ping"]
    points = cruise / DIVE / "points"
    shutil.copyfile(points / "tile_0000.ply", points / "tile_0000_copy.ply")
    pings = cruise / DIVE / "pings"
    for k in range(4):
        shutil.copyfile(pings / "pings_0000.nc", pings / f"again_{k}.nc")
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert report.duplicates == {f"{DIVE}/points/tile_0000_copy.ply": "points/tile_0000.ply",
                                 **{f"{DIVE}/pings/again_{k}.nc": "pings/pings_0000.nc" for k in range(4)}}
    assert report.ingested == []
    assert store.points(DIVE).sizes["point"] == n_points
    assert store.pings(DIVE).sizes["ping"] == n_pings
    assert sum(e["n"] for e in store.manifest()["dives"][DIVE]["files"].values() if e["kind"] == "pings") == n_pings
    again, _ = _ingest(cruise, tmp_path)                       # a rerun changes nothing and says the same
    assert again.duplicates == report.duplicates and not again.ingested


# --- the same data under another name, changed: overlap in time ------------------
def _with_comment(ply: bytes) -> bytes:
    """The same PLY with a comment line in its header (other bytes, the same points)."""
    return ply.replace(b"format binary_little_endian 1.0\n", b"format binary_little_endian 1.0\ncomment resent\n", 1)


def test_a_resent_ping_file_and_tile_with_changed_bytes_are_quarantined_as_overlaps(cruise, tmp_path):
    report, store = _ingest(cruise, tmp_path)
    n_points, n_pings = store.points(DIVE).sizes["point"], store.pings(DIVE).sizes["ping"]
    pings, points = cruise / DIVE / "pings", cruise / DIVE / "points"
    shutil.copyfile(pings / "pings_0000.nc", pings / "pings_0000_resent.nc")
    with h5netcdf.File(pings / "pings_0000_resent.nc", "a") as nc:
        nc.attrs["resent"] = "yes"                               # so its SHA-256 differs
    (points / "tile_0000 (1).ply").write_bytes(_with_comment((points / "tile_0000.ply").read_bytes()))
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert not report.duplicates and report.ingested == []
    ping_error = report.quarantined[f"{DIVE}/pings/pings_0000_resent.nc"]
    assert re.search(r"pings_0000_resent.nc: times: expected no pings of the time of another file of this dive.*"
                     r"got (\d+\.\d{3})-(\d+\.\d{3}) s, which overlaps pings/pings_0000.nc's \1-\2 s", ping_error)
    tile_error = report.quarantined[f"{DIVE}/points/tile_0000 (1).ply"]
    assert "which overlaps points/tile_0000.ply's" in tile_error and "100% of its points of that time lie within 5 cm" in tile_error
    assert store.points(DIVE).sizes["point"] == n_points and store.pings(DIVE).sizes["ping"] == n_pings
    again, store = _ingest(cruise, tmp_path)                     # a rerun says the same and reads nothing
    assert again.quarantined == report.quarantined and not again.ingested


def test_an_overlap_is_said_as_the_copy_of_its_file_not_as_missing_data(cruise, tmp_path):
    from typer.testing import CliRunner

    from crustflow.cli import app
    from crustflow.products.completeness import cruise_completeness
    from crustflow.products.status import store_status

    pings = cruise / DIVE / "pings"
    shutil.copyfile(pings / "pings_0000.nc", pings / "pings_0000_resent.nc")
    with h5netcdf.File(pings / "pings_0000_resent.nc", "a") as nc:
        nc.attrs["resent"] = "yes"
    os.utime(pings / "pings_0000_resent.nc", (time.time() - 30, time.time() - 30))   # arrived after the original
    report, store = _ingest(cruise, tmp_path)
    assert f"{DIVE}/pings/pings_0000_resent.nc" in report.quarantined
    state = cruise_completeness(store)
    assert state["complete"] is False                                  # still exit 3: the ship sent a doubtful file
    [entry] = [m for m in state["missing"] if m.get("file") == "pings/pings_0000_resent.nc"]
    assert entry["what"] == "overlap" and entry["of"] == "pings/pings_0000.nc" and entry["held"] is None
    assert entry["reason"].startswith("not missing data: it holds pings of the time of pings/pings_0000.nc")
    [dive] = store_status(store)["dives"]
    assert dive["overlaps"] == {"pings/pings_0000_resent.nc": "pings/pings_0000.nc"}
    shown = CliRunner().invoke(app, ["status", "--store", str(store.path)]).output
    assert f"overlap {DIVE}/pings/pings_0000_resent.nc: a copy of pings/pings_0000.nc's data" in " ".join(shown.split())


def test_a_ping_file_shifted_into_another_files_time_is_an_overlap_and_touching_files_are_not(cruise, tmp_path):
    from crustflow.io.pings import read_pings
    from crustflow.io.writers import write_pings_nc

    pings = cruise / DIVE / "pings"
    original = read_pings(pings / "pings_0000.nc")
    shifted = read_pings(pings / "pings_0000.nc")
    shifted.time = shifted.time - 8.0
    write_pings_nc(pings / "pings_0001.nc", shifted)
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    error = report.quarantined[f"{DIVE}/pings/pings_0001.nc"]
    assert "which overlaps pings/pings_0000.nc's" in error and re.search(r"\((5[12]\.\d{3}) s shared\)", error)
    assert store.pings(DIVE).sizes["ping"] == len(original)
    # the file cut in two that share the ping at the cut (the second starts at the first's last instant): touching
    k = len(original) // 2
    for name, part in (("pings_0000.nc", slice(0, k + 1)), ("pings_0001.nc", slice(k, None))):
        write_pings_nc(pings / name, dataclasses.replace(
            original, time=original.time[part], amplitude=original.amplitude[part],
            gimbal_roll=original.gimbal_roll[part], gimbal_pitch=original.gimbal_pitch[part]))
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert sorted(report.ingested) == [f"{DIVE}/pings/pings_0000.nc", f"{DIVE}/pings/pings_0001.nc"]
    assert not report.quarantined and store.pings(DIVE).sizes["ping"] == len(original) + 1


def test_tiles_cut_by_area_share_times_and_are_both_ingested(cruise, tmp_path):
    from crustflow.io.nav import read_nav
    from crustflow.io.points import read_ply
    from crustflow.io.writers import write_ply

    points = cruise / DIVE / "points"
    tile = read_ply(points / "tile_0000.ply")
    nav = read_nav(cruise / DIVE / "nav.csv", "EPSG:32654")
    (points / "tile_0000.ply").unlink()
    # the track runs east: each laser line cut at the track, its north and south halves in two tiles of one time
    north = tile.y > np.interp(tile.time, nav.time, nav.y)
    for name, keep in (("tile_0000_north.ply", north), ("tile_0000_south.ply", ~north)):
        write_ply(points / name, type(tile)(*(getattr(tile, n)[keep] for n in ("x", "y", "z", "red", "green", "blue")),
                                            time=tile.time[keep]))
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert {f"{DIVE}/points/tile_0000_north.ply", f"{DIVE}/points/tile_0000_south.ply"} <= set(report.ingested)
    assert not report.quarantined
    assert store.points(DIVE).sizes["point"] == len(tile)


def test_of_two_new_files_with_the_same_data_the_one_that_arrived_first_is_ingested(cruise, tmp_path):
    points = cruise / DIVE / "points"
    (points / "tile_0000 (1).ply").write_bytes(_with_comment((points / "tile_0000.ply").read_bytes()))
    age(cruise)
    later = time.time() - 30                                     # the copy arrived after the original
    os.utime(points / "tile_0000 (1).ply", (later, later))
    report, _ = _ingest(cruise, tmp_path)
    assert f"{DIVE}/points/tile_0000.ply" in report.ingested
    assert "overlaps points/tile_0000.ply's" in report.quarantined[f"{DIVE}/points/tile_0000 (1).ply"]


# --- part names and lost parts ---------------------------------------------
def test_names_with_one_stem_get_their_own_parts_and_a_correction_keeps_the_other(cruise, tmp_path):
    from crustflow.io.points import read_ply
    from crustflow.io.writers import write_ply

    points = cruise / DIVE / "points"
    tile = read_ply(points / "tile_0000.ply")
    half = len(tile) // 2
    part_a = type(tile)(*(getattr(tile, n)[:half] for n in ("x", "y", "z", "red", "green", "blue")), time=tile.time[:half])
    part_b = type(tile)(*(getattr(tile, n)[half:] for n in ("x", "y", "z", "red", "green", "blue")), time=tile.time[half:])
    (points / "tile_0000.ply").unlink()
    write_ply(points / "tile_0000.ply", part_a)
    write_ply(points / "tile.0000.ply", part_b)
    age(cruise)
    _, store = _ingest(cruise, tmp_path)
    files = store.manifest()["dives"][DIVE]["files"]
    assert files["points/tile_0000.ply"]["part"] != files["points/tile.0000.ply"]["part"]
    part_a.z[0] += 0.001                                        # a correction of one of them
    write_ply(points / "tile_0000.ply", part_a)
    age(cruise)
    report, store = _ingest(cruise, tmp_path)
    assert report.replaced == [f"{DIVE}/points/tile_0000.ply"]
    assert store.points(DIVE).sizes["point"] == len(tile)       # both parts readable: the other one was kept
    for entry in store.manifest()["dives"][DIVE]["files"].values():
        assert (store.path / entry["part"] / "zarr.json").exists()


def test_a_lost_part_is_read_again_from_the_ship_file(cruise, tmp_path):
    _, store = _ingest(cruise, tmp_path)
    n_pings = store.pings(DIVE).sizes["ping"]
    entry = store.manifest()["dives"][DIVE]["files"]["pings/pings_0000.nc"]
    shutil.rmtree(store.path / entry["part"])
    report, store = _ingest(cruise, tmp_path)
    assert report.repaired == [f"{DIVE}/pings/pings_0000.nc"] and report.ingested == [f"{DIVE}/pings/pings_0000.nc"]
    assert store.pings(DIVE).sizes["ping"] == n_pings and not store.manifest()["dives"][DIVE]["pending"]


def test_same_size_correction_with_restored_mtime_is_read_again(cruise, tmp_path):
    _ingest(cruise, tmp_path)
    nav = cruise / DIVE / "nav.csv"
    before = os.stat(nav)
    text = nav.read_text()
    lines = text.splitlines()
    row = lines[5].split(",")
    row[3] = f"{float(row[3]) + 0.001:.3f}"[: len(row[3])].ljust(len(row[3]), "0")   # depth, same width
    lines[5] = ",".join(row)
    nav.write_text("\n".join(lines) + "\n")
    assert os.stat(nav).st_size == before.st_size
    os.utime(nav, ns=(before.st_atime_ns, before.st_mtime_ns))       # the mtime restored, as rsync -t would
    report, _ = _ingest(cruise, tmp_path)
    assert f"{DIVE}/nav.csv" in report.replaced


# --- which files are read -----------------------------------------------------
def test_symlinks_are_refused_unless_followed(cruise, tmp_path):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    shutil.move(cruise / DIVE / "points" / "tile_0000.ply", outside / "tile_0000.ply")
    (cruise / DIVE / "points" / "tile_0000.ply").symlink_to(outside / "tile_0000.ply")
    (cruise / DIVE / "points" / "passwd.ply").symlink_to("/etc/passwd")
    report, store = _ingest(cruise, tmp_path)
    assert "symbolic link" in report.skipped[f"{DIVE}/points/tile_0000.ply"]
    assert "symbolic link" in report.skipped[f"{DIVE}/points/passwd.ply"]
    assert not report.quarantined and not (store.path / "quarantine").exists()
    assert store.points(DIVE) is None
    assert "points/passwd.ply" in store.manifest()["dives"][DIVE]["skipped"]
    report, store = _ingest(cruise, tmp_path, follow_symlinks=True)
    assert report.ingested == [f"{DIVE}/points/tile_0000.ply"]
    assert f"{DIVE}/points/passwd.ply" in report.quarantined      # followed, read, and rejected as no PLY


@pytest.mark.timeout(180)                      # reading a FIFO or /dev/zero would block or never end
def test_fifos_and_devices_are_never_opened(cruise, tmp_path):
    os.mkfifo(cruise / DIVE / "pings" / "pipe.nc")
    (cruise / DIVE / "points" / "zero.ply").symlink_to("/dev/zero")
    report, _ = _ingest(cruise, tmp_path, follow_symlinks=True)
    assert "not a regular file (FIFO)" in report.skipped[f"{DIVE}/pings/pipe.nc"]
    assert "not a regular file (character device)" in report.skipped[f"{DIVE}/points/zero.ply"]


def test_a_file_still_arriving_after_complete_waits_for_the_settle_time(cruise, tmp_path):
    ping = cruise / DIVE / "pings" / "pings_0000.nc"
    data = ping.read_bytes()
    ping.write_bytes(data[: len(data) // 3])                  # the copy is under way when ingest starts

    def finish_copy():
        time.sleep(2.0)                                      # after ingest reached it, before it settled
        ping.write_bytes(data)
    copier = threading.Thread(target=finish_copy)
    copier.start()
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=3.0)
    copier.join()
    assert f"{DIVE}/pings/pings_0000.nc" in report.ingested and not report.quarantined


def _in_the_future(path, seconds=600.0):
    ahead = time.time() + seconds                            # the ship's clock is ahead of this machine's
    os.utime(path, (ahead, ahead))


def test_a_file_from_a_clock_ahead_is_pending_with_the_skew_named_and_taken_once_unchanged(cruise, tmp_path):
    (cruise / DIVE / "COMPLETE").unlink()
    ping = cruise / DIVE / "pings" / "pings_0000.nc"
    _in_the_future(ping)
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=30.0)
    reason = report.pending[f"{DIVE}/pings/pings_0000.nc"]
    assert re.fullmatch(r"its modification time is 59\d\.\d s in the future: the ship's clock is ahead of this "
                        r"machine's\? It is taken once unchanged for 30 s \(at the next ingest\)", reason), reason
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=30.0)  # at once: not yet seen unchanged for 30 s
    assert f"{DIVE}/pings/pings_0000.nc" in report.pending
    time.sleep(0.6)
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.5)   # seen unchanged for 0.5 s and more
    assert report.ingested == [f"{DIVE}/pings/pings_0000.nc"] and not report.pending
    [again] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.5)    # still in the future: read before, unchanged
    assert not again.ingested and not again.pending


def test_a_file_from_a_clock_ahead_that_changes_between_ingests_stays_pending(cruise, tmp_path):
    (cruise / DIVE / "COMPLETE").unlink()
    ping = cruise / DIVE / "pings" / "pings_0000.nc"
    data = ping.read_bytes()
    ping.write_bytes(data[: len(data) // 2])                 # still arriving, stamped by a clock ahead
    _in_the_future(ping)
    ingest(cruise, tmp_path / "store.zarr", settle_s=0.2)
    time.sleep(0.3)
    ping.write_bytes(data)
    _in_the_future(ping)
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.2)
    assert "in the future" in report.pending[f"{DIVE}/pings/pings_0000.nc"]


def test_after_complete_a_file_from_a_clock_ahead_is_taken_once_unchanged_over_the_settle_time(cruise, tmp_path):
    ping = cruise / DIVE / "pings" / "pings_0000.nc"
    _in_the_future(ping)
    [report] = ingest(cruise, tmp_path / "store.zarr", settle_s=0.5)
    assert f"{DIVE}/pings/pings_0000.nc" in report.ingested and not report.pending


# --- store errors and modes -------------------------------------------------
def test_read_only_store_is_a_one_line_error(cruise, tmp_path, monkeypatch):
    from filelock import FileLock

    def read_only(self, *a, **k):
        raise OSError(errno.EROFS, "Read-only file system", str(tmp_path / "store.zarr" / ".lock"))
    monkeypatch.setattr(FileLock, "acquire", read_only)
    with pytest.raises(StoreError, match="not writable .Read-only file system") as info:
        ingest(cruise, tmp_path / "store.zarr")
    assert "\n" not in str(info.value)


def test_full_disk_is_a_one_line_error(cruise, tmp_path, monkeypatch):
    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(CruiseStore, "write_part", full)
    with pytest.raises(StoreError, match="cannot write the store .No space left on device") as info:
        ingest(cruise, tmp_path / "store.zarr", settle_s=0.0)
    assert "\n" not in str(info.value)


def test_store_files_are_readable_by_others(cruise, tmp_path):
    old = os.umask(0o022)
    try:
        _, store = _ingest(cruise, tmp_path)
    finally:
        os.umask(old)
    for path in (store.manifest_path, store.path / "_cache" / "stat.json"):
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path
    assert np.isfinite(store.points(DIVE)["x"].values).all()
