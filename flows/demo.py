"""Flow ``demo``: simulate a small cruise, then run the other flows on it (ingest, train, process) and
export every dive and write the report. ``make demo`` runs the same steps through the command line. Wiring only."""
from __future__ import annotations

from pathlib import Path

from prefect import flow

from crustflow.products.export import export_dives
from crustflow.store import CruiseStore
from crustflow.simulate import simulate_cruise

from .ingest import ingest
from .process import process
from .report import report
from .train import train


@flow(name="demo")
def demo(out: str = "stores/demo", cruise: str = "DEMO01", dives: int = 3, minutes: float = 6.0,
         decimate: int = 8, seed: int = 1) -> dict:
    out_path = Path(out)
    folder = simulate_cruise(out_path / "incoming", cruise, dives=dives, minutes=minutes, seed=seed,
                             decimate=decimate, labels=True)
    store = str(out_path / f"{cruise}.zarr")
    ingest(str(folder), store)
    model = train(store, f"{cruise}-D02", cv_dive=f"{cruise}-D01", name="demo")
    result = process(store, None, model)
    cruise_store = CruiseStore(store)
    export_dives(cruise_store, cruise_store.dives(), out_path / "exports", facts=result["summary"])    # all or nothing
    report(store, str(out_path / "report"))
    return result["summary"]
