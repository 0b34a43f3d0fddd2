"""SEG-Y ping files: the simulator's SEG-Y ingests to the same store arrays as its NetCDF; same rules, same quarantine."""
import shutil

import numpy as np
import pytest

from crustflow.errors import InputError
from crustflow.stages.ingest import ingest
from crustflow.io.meta import read_dive_toml
from crustflow.io.segy import parse_mapping, read_segy_pings, write_segy_pings
from crustflow.store import CruiseStore
from crustflow.io.writers import write_dive_toml
from crustflow.simulate import simulate_cruise
from crustflow.simulate.cruise import SEGY_MAPPING
from tests.builders import CRS, age, build_cruise, make_pings
from tests.io.test_readers import raises_naming

MAPPING = parse_mapping(SEGY_MAPPING, "dive.toml")


@pytest.fixture(scope="module")
def both_stores(tmp_path_factory):
    root = tmp_path_factory.mktemp("segy")
    stores = {}
    for fmt in ("netcdf", "segy"):
        cruise = simulate_cruise(root / fmt, "SG", dives=1, minutes=0.6, seed=5, decimate=16, ping_format=fmt)
        ingest(cruise, root / f"{fmt}.zarr", settle_s=0)
        stores[fmt] = (CruiseStore(root / f"{fmt}.zarr"), cruise)
    return stores


def test_simulator_writes_segy_with_its_mapping(both_stores):
    _, cruise = both_stores["segy"]
    assert sorted(p.suffix for p in (cruise / "SG-D01" / "pings").iterdir()) == [".sgy"]
    assert read_dive_toml(cruise / "SG-D01" / "dive.toml").segy == MAPPING


def test_segy_ingests_to_the_same_store_arrays_as_netcdf(both_stores):
    nc, sg = (both_stores[f][0] for f in ("netcdf", "segy"))
    a, b = nc.pings("SG-D01").load(), sg.pings("SG-D01").load()
    assert a.sizes["ping"] == b.sizes["ping"] > 500
    for name in ("time", "amplitude", "gimbal_roll", "gimbal_pitch"):
        assert a[name].dtype == b[name].dtype, name
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    pa, pb = nc.ping_part("SG-D01"), sg.ping_part("SG-D01")
    for key in ("sample_rate_hz", "record_delay_s", "pulse_frequency_hz", "has_pulse"):
        assert pa.attrs[key] == pb.attrs[key], key
    entries = nc.manifest()["dives"]["SG-D01"]["files"], sg.manifest()["dives"]["SG-D01"]["files"]
    assert [e["n"] for k, e in sorted(entries[0].items()) if k.startswith("pings/")] == \
           [e["n"] for k, e in sorted(entries[1].items()) if k.startswith("pings/")]


def _segy_dive(tmp_path, mapping=SEGY_MAPPING):
    folder = build_cruise(tmp_path, ping_files=1)
    dive = folder / "D01"
    write_dive_toml(dive / "dive.toml", "D01", "TEST01", crs=CRS, segy=mapping)
    for p in (dive / "pings").iterdir():
        p.unlink()
    write_segy_pings(dive / "pings" / "p0.sgy", make_pings(1.5e9, n=40), MAPPING)
    age(folder)
    return folder, dive


def test_mapping_errors_name_the_key(tmp_path):
    with raises_naming("dive.toml", r"\[pings.segy\].gimbal_rol", "expected one of"):
        parse_mapping({"gimbal_rol": {"byte": 233}}, "dive.toml")
    with raises_naming("dive.toml", r"\[pings.segy\].gimbal_roll", "first byte"):
        parse_mapping({"gimbal_roll": {"byte": 234}}, "dive.toml")
    with raises_naming("dive.toml", r"gimbal_roll.scale", "non-zero"):
        parse_mapping({"gimbal_roll": {"byte": 233, "scale": 0}}, "dive.toml")


def test_segy_rules_as_netcdf(tmp_path):
    pings = make_pings(1.5e9, n=20)
    path = tmp_path / "p.sgy"
    write_segy_pings(path, pings, MAPPING)
    with raises_naming(path, r"dive.toml \[pings.segy\].gimbal_pitch"):
        read_segy_pings(path, dict(MAPPING, gimbal_pitch=None))
    with raises_naming(path, "sample interval", "expected 2e\\+06 Hz"):
        read_segy_pings(path, dict(MAPPING, sample_interval={"byte": 117, "scale": 1e-6, "offset": 0.0}))
    with raises_naming(path, "time_fraction", "strictly increasing"):
        read_segy_pings(path, dict(MAPPING, time_fraction=None))
    pings.gimbal_pitch[3] = 50.0          # past the stop: a fault of that ping, kept for the acoustic stage (#14)
    write_segy_pings(path, pings, MAPPING)
    back = read_segy_pings(path, MAPPING)
    assert len(back.time) == 20 and back.gimbal_pitch[3] == pytest.approx(50.0)
    short = make_pings(1.5e9, n=5)
    short.amplitude = short.amplitude[:, :4096]
    write_segy_pings(path, short, MAPPING)
    with raises_naming(path, "samples per trace", "8192"):
        read_segy_pings(path, MAPPING)


def test_local_time_and_truncated_files_are_rejected(tmp_path):
    import segyio

    path = tmp_path / "p.sgy"
    write_segy_pings(path, make_pings(1.5e9, n=10), MAPPING)
    with segyio.open(str(path), "r+", ignore_geometry=True) as f:
        f.header[2] = {segyio.TraceField.TimeBaseCode: 1}
    with raises_naming(path, "trace 2, header byte 167", "UTC"):
        read_segy_pings(path, MAPPING)
    write_segy_pings(path, make_pings(1.5e9, n=10), MAPPING)
    path.write_bytes(path.read_bytes()[:-100])
    with raises_naming(path, "file", "complete SEG-Y"):
        read_segy_pings(path, MAPPING)


def test_float_samples_only_when_lossless(tmp_path):
    import segyio

    pings = make_pings(1.5e9, n=4)
    path = tmp_path / "f.sgy"
    spec = segyio.spec()
    spec.format, spec.samples, spec.tracecount = 5, list(range(8192)), 4
    with segyio.create(str(path), spec) as f:
        for i in range(4):
            f.header[i] = {233: 0, 237: 0, 117: 500, 157: 2017, 159: 200, 161: 1, 163: 2, 165: i, 167: 4}
            f.trace[i] = pings.amplitude[i].astype(np.float32)
    read = read_segy_pings(path, MAPPING)
    np.testing.assert_array_equal(read.amplitude, pings.amplitude)
    with segyio.open(str(path), "r+", ignore_geometry=True) as f:
        trace = f.trace[1]
        trace[7] = 0.5
        f.trace[1] = trace
    with raises_naming(path, "trace 1, sample 7", "does not rescale"):
        read_segy_pings(path, MAPPING)


def test_segy_quarantine_is_retried_when_the_mapping_is_fixed(tmp_path):
    bad = dict(SEGY_MAPPING)
    del bad["gimbal_roll"]
    folder, dive = _segy_dive(tmp_path, bad)
    store_path = tmp_path / "s.zarr"
    report = ingest(folder, store_path, settle_s=0)[0]
    assert "D01/pings/p0.sgy" in report.quarantined and "gimbal_roll" in report.quarantined["D01/pings/p0.sgy"]
    again = ingest(folder, store_path, settle_s=0)[0]
    assert "D01/pings/p0.sgy" in again.quarantined and not again.ingested          # same content, same mapping
    write_dive_toml(dive / "dive.toml", "D01", "TEST01", crs=CRS, segy=SEGY_MAPPING)
    age(folder)
    fixed = ingest(folder, store_path, settle_s=0)[0]
    assert "D01/pings/p0.sgy" in fixed.ingested and not fixed.quarantined
    assert CruiseStore(store_path).pings("D01").sizes["ping"] == 40
