"""Fixtures shared by the pipeline and flow tests: one small simulated cruise and a quick model."""
import shutil

import pytest

from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from crustflow.simulate import simulate_cruise
from tests.builders import quick_model
from tests.processes import prefect_api, prefect_server_session  # noqa: F401 - the loopback Prefect server

SIM_CRUISE = "PL"


@pytest.fixture(scope="session")
def sim_cruise(tmp_path_factory):
    """Two crossing 4-minute dives with labels and samples (the ship folder)."""
    root = tmp_path_factory.mktemp("sim")
    return simulate_cruise(root / "in", SIM_CRUISE, dives=2, minutes=4, seed=4, decimate=8, labels=True)


def fresh_store(cruise, root, name, constants=None, leave_out=()):
    """A copy of the ship folder (cruise.toml constants appended; without the dive folders ``leave_out``) ingested
    into ``root/name/store.zarr``."""
    folder = root / name / SIM_CRUISE
    shutil.copytree(cruise, folder, ignore=shutil.ignore_patterns(*leave_out) if leave_out else None)
    if constants:
        with open(folder / "cruise.toml", "a") as stream:
            stream.write("\n[constants]\n" + "".join(f"{k} = {v}\n" for k, v in constants.items()))
    ingest(folder, root / name / "store.zarr")
    return CruiseStore(root / name / "store.zarr"), folder


@pytest.fixture(scope="session")
def sim_model(sim_cruise, tmp_path_factory):
    """A quick model trained on the second dive, saved outside any store (pass its path as --model)."""
    store, _ = fresh_store(sim_cruise, tmp_path_factory.mktemp("model"), "m")
    return quick_model(store, f"{SIM_CRUISE}-D02", "quick")
