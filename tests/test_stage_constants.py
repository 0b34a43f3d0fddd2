"""A stage's key holds the constants it reads, and only those (crustflow.config.STAGE_CONSTANTS)."""
import contextlib

import pytest

from crustflow import pipeline
from crustflow.config import STAGE_CONSTANTS, Config
from crustflow.stages.ingest import ingest
from tests.conftest import SIM_CRUISE, fresh_store

DIVE = f"{SIM_CRUISE}-D01"


def test_every_listed_constant_is_a_field_and_only_listed_ones_move_a_stage_hash():
    for stage, names in STAGE_CONSTANTS.items():
        assert set(names) <= set(Config.model_fields), stage
        assert len(set(names)) == len(names), stage
    base = Config()
    unread = Config(sample_bias_level=0.9, cv_crust_ok_pct=80.0, block_realisations=50, nav_frozen_min_s=20.0,
                    nav_max_speed_m_s=10.0, max_track_distance_m=50.0, report_colour_percentiles=(2.0, 98.0))
    assert unread.config_hash() != base.config_hash()
    assert all(unread.stage_hash(s) == base.stage_hash(s) for s in STAGE_CONSTANTS)
    acoustic = Config(min_interface_snr=5.0)
    assert acoustic.stage_hash("acoustic") != base.stage_hash("acoustic")
    assert Config(saturated_samples=5).stage_hash("acoustic") != base.stage_hash("acoustic")
    assert acoustic.stage_hash("visual") == base.stage_hash("visual") and acoustic.stage_hash("fusion") == base.stage_hash("fusion")
    # a copy with other values gets its own stage hashes, not those cached on the object copied
    base.stage_hash("acoustic")
    assert base.model_copy(update={"min_interface_snr": 5.0}).stage_hash("acoustic") == acoustic.stage_hash("acoustic")
    with pytest.raises(Exception, match="no constants are listed for stage 'ingest'"):
        base.stage_hash("ingest")


@contextlib.contextmanager
def reads_of_config(monkeypatch):
    """Which fields of any Config are read while a stage label is set (``reads["stage"] = name``): the reads of
    the validators, when a Config is built, are not the stage's."""
    fields, reads = set(Config.model_fields), {"stage": None}
    get, init = object.__getattribute__, Config.__init__

    def recording_get(self, name):
        if reads["stage"] and name in fields:
            reads.setdefault(reads["stage"], set()).add(name)
        return get(self, name)

    def quiet_init(self, **values):
        stage, reads["stage"] = reads["stage"], None
        try:
            init(self, **values)
        finally:
            reads["stage"] = stage

    monkeypatch.setattr(Config, "__getattribute__", recording_get)
    monkeypatch.setattr(Config, "__init__", quiet_init)
    yield reads


def forget_what_was_read():
    """Nothing a process keeps between sections (frames, tiles, memos) is reused: each stage computes all it reads."""
    from crustflow.stages import acoustic, batch
    from crustflow.store import kept

    kept.clear()
    acoustic._FRAMES.clear()
    batch._LAST.__dict__.clear()


@pytest.mark.parametrize("constants", [
    {},
    {"picker": '"hough"', "fusion_weights": '"thesis"', "column_from": '"pings"', "fusion_quality_weights": '"equal"',
     "fusion_min_quality": 5.0, "thickness_sigma_parts": '["picking"]'},
    {"picker": '"viterbi"', "refraction": "false", "stack_long_m": "[]", "stack_normal_depth": "false"},
], ids=["default", "hough-thesis-fusion", "viterbi-plain"])
def test_each_stage_reads_only_the_constants_its_key_holds(sim_cruise, sim_model, tmp_path, monkeypatch, constants):
    from crustflow.stages.fusion import write_dive_maps
    from crustflow.store import CruiseStore

    store, _ = fresh_store(sim_cruise, tmp_path, "s", constants)
    pipeline.run_waves(store, [DIVE], model=str(sim_model))
    with reads_of_config(monkeypatch) as reads:
        for stage in pipeline.STAGES:
            forget_what_was_read()
            store = CruiseStore(store.path)
            reads["stage"] = stage
            for k in range(store.n_sections(DIVE)):
                record = pipeline.process_section(store, DIVE, k, stage, model=str(sim_model), force=True)
                assert record["status"] == "done", record.get("error")
            reads["stage"] = None
        forget_what_was_read()
        reads["stage"] = "maps"
        write_dive_maps(CruiseStore(store.path), DIVE)
        reads["stage"] = None
    for stage in (*pipeline.STAGES, "maps"):
        assert reads.get(stage), f"the {stage} stage read no constant: the recording is broken"
        unlisted = reads[stage] - set(STAGE_CONSTANTS[stage])
        assert not unlisted, f"the {stage} stage reads {sorted(unlisted)}, which its key does not hold"


def test_a_constant_a_stage_does_not_read_leaves_its_sections_standing(sim_cruise, sim_model, tmp_path):
    store, folder = fresh_store(sim_cruise, tmp_path, "s")
    n = store.n_sections(DIVE)
    first = pipeline.run_waves(store, [DIVE], model=str(sim_model))
    assert first["counts"] == {"done": 3 * n, "skipped": 0, "failed": 0}

    def reingest_with(text):
        (folder / "cruise.toml").write_text((folder / "cruise.toml").read_text() + text)
        ingest(folder, store.path)
        return pipeline.run_waves(store, [DIVE], model=str(sim_model))["counts"]

    maps_before = pipeline.read_product_record(store, "maps", DIVE)
    # the summary, training, ingest, the report and block estimate read these: no section is computed again
    counts = reingest_with("\n[constants]\nsample_bias_level = 0.9\ncv_crust_ok_pct = 80.0\nnav_frozen_min_s = 20.0\n"
                           "nav_max_speed_m_s = 10.0\nreport_colour_percentiles = [2.0, 98.0]\nblock_realisations = 50\n")
    assert store.config().sample_bias_level == 0.9
    assert counts == {"done": 0, "skipped": 3 * n, "failed": 0}
    assert pipeline.read_product_record(store, "maps", DIVE) == maps_before
    # an acoustic constant: the visual stage stands, acoustic and fusion are computed again
    assert reingest_with("min_interface_snr = 5.0\n") == {"done": 2 * n, "skipped": n, "failed": 0}
    # a constant of the dive maps alone: every section stands, the maps are made again at the new cell size
    assert reingest_with("map_cell_size_m = 1.0\n") == {"done": 0, "skipped": 3 * n, "failed": 0}
    maps = store.open_maps(DIVE)
    assert float(maps.x[1] - maps.x[0]) == pytest.approx(1.0)


def test_ingest_judges_each_kind_of_file_only_by_the_constants_its_entries_record(sim_cruise, tmp_path, monkeypatch):
    from crustflow.config import INGEST_CONSTANTS
    from crustflow.stages.ingest_files import FileIngest

    handle = FileIngest.handle

    with reads_of_config(monkeypatch) as reads:
        def recording_handle(self, dive, name, path, kind, *args, **kwargs):
            outer, reads["stage"] = reads["stage"], kind
            try:
                return handle(self, dive, name, path, kind, *args, **kwargs)
            finally:
                reads["stage"] = outer

        monkeypatch.setattr(FileIngest, "handle", recording_handle)
        fresh_store(sim_cruise, tmp_path, "s")
    for kind in ("meta", "nav", "points", "pings", "labels"):
        assert reads.get(kind), f"no {kind} file was judged: the recording is broken"
    for kind, names in reads.items():
        if kind != "stage":
            unlisted = names - set(INGEST_CONSTANTS[kind])
            assert not unlisted, f"ingest judges {kind} files by {sorted(unlisted)}, which their entries do not record"
