"""records_snapshot: each record read from its file once while it is open, by the thread that opened it."""
import threading

from crustflow.store import CruiseStore, read_record, records_snapshot, write_record
from crustflow.store import layout


def _record(status: str, key: str) -> dict:
    return {"status": status, "key": key}


def test_a_snapshot_reads_each_record_once_and_sees_this_threads_writes(tmp_path):
    store = CruiseStore.create(tmp_path / "s.zarr")
    write_record(store, "D01", "visual", 0, _record("done", "a"))
    path = layout.record(store.path, "D01", "visual", 0)
    with records_snapshot():
        assert read_record(store, "D01", "visual", 0)["key"] == "a"
        path.write_text('{"status": "done", "key": "changed by another process"}')
        assert read_record(store, "D01", "visual", 0)["key"] == "a"            # read once
        assert read_record(store, "D01", "visual", 1) is None
        write_record(store, "D01", "visual", 1, _record("done", "b"))          # this thread's write is read again
        assert read_record(store, "D01", "visual", 1)["key"] == "b"
        with records_snapshot():                                              # re-entrant: the same snapshot
            assert read_record(store, "D01", "visual", 0)["key"] == "a"
        assert read_record(store, "D01", "visual", 0)["key"] == "a"
    assert read_record(store, "D01", "visual", 0)["key"] == "changed by another process"   # closed: from the file


def test_a_snapshot_is_the_opening_threads_alone(tmp_path):
    store = CruiseStore.create(tmp_path / "s.zarr")
    write_record(store, "D01", "fusion", 3, _record("done", "a"))
    seen = []
    with records_snapshot():
        assert read_record(store, "D01", "fusion", 3)["key"] == "a"              # held by this thread's snapshot
        layout.record(store.path, "D01", "fusion", 3).write_text('{"status": "done", "key": "c"}')   # another writer
        other = threading.Thread(target=lambda: seen.append(read_record(store, "D01", "fusion", 3)["key"]))
        other.start()
        other.join()
        assert read_record(store, "D01", "fusion", 3)["key"] == "a"              # still this thread's view
    assert seen == ["c"]                                                        # the other thread read the file
    assert read_record(store, "D01", "fusion", 3)["key"] == "c"
