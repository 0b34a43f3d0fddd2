from crustflow.io.ingest import ingest
from crustflow.io.store import CruiseStore
from crustflow.status import store_status
from tests.builders import build_cruise


def test_smoke(tmp_path):
    cruise = build_cruise(tmp_path / "in")
    reports = ingest(cruise, tmp_path / "store.zarr")
    print(reports[0])
    store = CruiseStore(tmp_path / "store.zarr")
    print(store_status(store))
    print(store.points("D01"))
    print(store.sections("D01"))
    print(store.pings("D01"))
    print(store.samples())
