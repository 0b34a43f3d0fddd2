"""Messages at the command line: [brackets] kept, links followed only when asked (issue #15); a dive, section or
folder that is not there named as such, a dive not processed yet said so, a replaced model and a default store said."""
import pytest
from typer.testing import CliRunner

from crustflow.cli import app
from crustflow.errors import ExitCode
from tests.builders import age, build_cruise

runner = CliRunner()


def test_error_messages_keep_bracketed_names(tmp_path):
    cruise = build_cruise(tmp_path / "in")
    (cruise / "cruise.toml").write_text('[cruise]\nid = "TEST01"\n[constantz]\nx = 1\n')
    result = runner.invoke(app, ["ingest", str(cruise), "--store", str(tmp_path / "s.zarr")])
    assert result.exit_code == 2
    assert "[constantz]: unknown table; did you mean 'constants'?" in result.output


def test_skipped_links_are_said_and_followed_on_request(tmp_path):
    cruise = build_cruise(tmp_path / "in")
    outside = tmp_path / "tile_x.ply"
    (cruise / "D01" / "points" / "tile_000.ply").rename(outside)
    (cruise / "D01" / "points" / "tile_000.ply").symlink_to(outside)
    age(cruise)
    store = tmp_path / "s.zarr"
    result = runner.invoke(app, ["ingest", str(cruise), "--store", str(store), "--settle", "0"])
    assert result.exit_code == 0 and "1 skipped" in result.output
    status = runner.invoke(app, ["status", "--store", str(store)])
    assert "skipped D01/points/tile_000.ply: symbolic link" in status.output
    result = runner.invoke(app, ["ingest", str(cruise), "--store", str(store), "--follow-symlinks"])
    assert result.exit_code == 0 and "1 ingested" in result.output and "0 skipped" in result.output


@pytest.fixture(scope="module")
def ingested(tmp_path_factory):
    """An ingested, unprocessed store of dives D01 and D02 (4 sections each)."""
    root = tmp_path_factory.mktemp("messages")
    store = root / "s.zarr"
    cruise = build_cruise(root / "in", dives=("D01", "D02"))
    assert runner.invoke(app, ["ingest", str(cruise), "--store", str(store)]).exit_code == 0
    return store


def test_frames_of_a_section_the_dive_has_not_names_its_sections(ingested, tmp_path):
    result = runner.invoke(app, ["frames", "--store", str(ingested), "--dive", "D01", "--section", "99",
                                 "--out", str(tmp_path / "f")])
    assert result.exit_code == ExitCode.BAD_INPUT
    assert "dive 'D01' has no section 99; its sections are 0-3" in result.output
    assert "Errno" not in result.output and "process" not in result.output


def test_frames_of_an_unknown_dive_lists_the_dives(ingested, tmp_path):
    result = runner.invoke(app, ["frames", "--store", str(ingested), "--dive", "D9", "--out", str(tmp_path / "f")])
    assert result.exit_code == ExitCode.BAD_INPUT
    assert "no dive 'D9'; dives are ['D01', 'D02']" in result.output


def test_frames_of_a_section_not_processed_yet_is_incomplete_data(ingested, tmp_path):
    result = runner.invoke(app, ["frames", "--store", str(ingested), "--dive", "D01", "--section", "1",
                                 "--out", str(tmp_path / "f")])
    assert result.exit_code == ExitCode.INCOMPLETE
    assert "no acoustic results for D01 section 1 yet (run `crustflow process`)" in result.output
    assert "Errno" not in result.output


def test_summary_of_an_unknown_dive_lists_the_dives(ingested):
    result = runner.invoke(app, ["summary", "--store", str(ingested), "--dive", "D9"])
    assert result.exit_code == ExitCode.BAD_INPUT
    assert "no dive 'D9'; dives are ['D01', 'D02']" in result.output and "navigation" not in result.output


def test_summary_of_a_dive_never_processed_says_it_is_not_processed_yet(ingested):
    result = runner.invoke(app, ["summary", "--store", str(ingested), "--dive", "D02"])
    assert result.exit_code == ExitCode.INCOMPLETE
    assert "dive 'D02' is not processed yet; run `crustflow process`" in result.output
    assert "lack their fusion stage" not in result.output


def test_export_of_an_unknown_dive_names_it_and_creates_no_folder(ingested, tmp_path):
    out = tmp_path / "ex1"
    result = runner.invoke(app, ["export", "--store", str(ingested), "--dive", "D01", "--dive", "D09", "--out", str(out)])
    assert result.exit_code == ExitCode.BAD_INPUT
    assert "no dive 'D09'; dives are ['D01', 'D02']" in result.output
    assert not out.exists()


def test_export_of_an_unprocessed_dive_names_that_dive(ingested, tmp_path):
    out = tmp_path / "ex1"
    result = runner.invoke(app, ["export", "--store", str(ingested), "--dive", "D02", "--out", str(out)])
    assert result.exit_code == ExitCode.INCOMPLETE
    assert "dive 'D02' is not processed yet" in result.output and "D01" not in result.output
    assert not out.exists()


def test_summary_of_a_dive_partly_processed_says_how_much_is_left(tmp_path):
    from crustflow.store import CruiseStore
    from crustflow.store.records import write_record

    store = tmp_path / "s.zarr"
    assert runner.invoke(app, ["ingest", str(build_cruise(tmp_path / "in")), "--store", str(store)]).exit_code == 0
    write_record(CruiseStore(store), "D01", "visual", 0, {"status": "failed", "error": "a test"})
    result = runner.invoke(app, ["summary", "--store", str(store), "--dive", "D01"])
    assert result.exit_code == ExitCode.INCOMPLETE
    assert "dive 'D01' is not fully processed (4 of 4 sections lack their fusion stage, first 0)" in result.output


def test_ingest_of_a_folder_that_does_not_exist_says_so(tmp_path):
    result = runner.invoke(app, ["ingest", str(tmp_path / "incoming" / "OWN7"), "--store", str(tmp_path / "s.zarr")])
    assert result.exit_code == ExitCode.BAD_INPUT
    assert f"{tmp_path / 'incoming' / 'OWN7'}: no such folder" in result.output
    assert not (tmp_path / "s.zarr").exists()


def test_ingest_of_a_file_says_it_is_not_a_folder(tmp_path):
    (tmp_path / "nav.csv").write_text("time\n")
    result = runner.invoke(app, ["ingest", str(tmp_path / "nav.csv"), "--store", str(tmp_path / "s.zarr")])
    assert result.exit_code == ExitCode.BAD_INPUT
    assert "nav.csv: not a folder; expected a cruise folder or a folder of cruises" in result.output


def _fake_training(monkeypatch):
    """train_model and its figures stood in for: the command's printing is under test, not the search."""
    from types import SimpleNamespace

    import crustflow.products.training_figures
    import crustflow.stages.training

    def train_model(store, dive, *, name, **_):
        store.model_path(name).mkdir(parents=True, exist_ok=True)
        score = {"crust_f1": 1.0, "crust_precision": 1.0, "crust_recall": 1.0, "accuracy": 1.0, "n": 1, "confusion": []}
        metadata = {"name": name, "cv_is_test_split": False, "scores": dict.fromkeys(("train", "test", "cv"), score),
                    "before": {"cv": score}, "zeta9_tuned": {"cv": score}}
        return SimpleNamespace(metadata=metadata, kernel="poly", C=1.0, gamma=1.0, features=["f1"])

    monkeypatch.setattr(crustflow.stages.training, "train_model", train_model)
    monkeypatch.setattr(crustflow.products.training_figures, "training_figures", lambda *args: [])


def test_training_again_under_a_name_says_the_model_was_replaced(ingested, monkeypatch):
    _fake_training(monkeypatch)
    args = ["train", "--store", str(ingested), "--dive", "D01", "--name", "twice"]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    assert "replaced" not in first.output
    second = runner.invoke(app, args)
    assert second.exit_code == 0, second.output
    assert "model 'twice' replaced the earlier model of that name" in second.output


def test_ingest_into_the_default_store_says_where_it_wrote(tmp_path, monkeypatch):
    cruise = build_cruise(tmp_path / "in")
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["ingest", str(cruise)])
    assert result.exit_code == 0, result.output
    assert f"store {tmp_path / 'stores' / 'cruise.zarr'} (the default --store)" in result.output
    given = runner.invoke(app, ["ingest", str(cruise), "--store", str(tmp_path / "s.zarr")])
    assert given.exit_code == 0 and "(the default --store)" not in given.output


def test_status_of_the_default_store_when_there_is_none_says_it_is_the_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["status"])
    assert result.exit_code == 2 and "it is the default --store" in result.output, result.output
    named = runner.invoke(app, ["status", "--store", str(tmp_path / "nope.zarr")])
    assert named.exit_code == 2 and "default --store" not in named.output and "not a crustflow store" in named.output


def test_a_dive_without_its_navigation_yet_is_data_not_there_yet(tmp_path):
    from pathlib import Path as _Path

    cruise = build_cruise(tmp_path / "in")
    dive = sorted(p.name for p in _Path(cruise).iterdir() if p.is_dir())[0]
    (_Path(cruise) / dive / "nav.csv").unlink()
    runner.invoke(app, ["ingest", str(cruise), "--store", str(tmp_path / "s.zarr")])
    result = runner.invoke(app, ["summary", "--store", str(tmp_path / "s.zarr"), "--dive", dive])
    assert result.exit_code == 3 and "no navigation yet" in result.output, result.output


def test_ingest_of_a_folder_of_cruises_into_the_default_store_says_it_is_a_folder_of_stores(tmp_path, monkeypatch):
    build_cruise(tmp_path / "ship", cruise="A01", dives=("A01-D01",))
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["ingest", str(tmp_path / "ship")])
    assert "(the default --store; for a folder of cruises, the folder of their stores <cruise>.zarr)" in result.output
    assert (tmp_path / "stores" / "cruise.zarr" / "A01.zarr" / "zarr.json").exists(), result.output
