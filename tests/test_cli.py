import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from crustflow import __version__
from crustflow.cli import app
from tests.builders import build_cruise

runner = CliRunner()
COMMANDS = [name for name in (c.name or c.callback.__name__ for c in app.registered_commands)]


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and __version__ in result.output


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command):
    result = runner.invoke(app, [command, "--help"])
    assert result.exit_code == 0 and "Usage" in result.output and "--" in result.output


def test_console_entry_point_runs():
    result = subprocess.run([sys.executable, "-m", "crustflow.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "ingest" in result.stdout and "status" in result.stdout


def test_ingest_then_status_json_and_table(tmp_path):
    cruise = build_cruise(tmp_path / "in")
    store = tmp_path / "s.zarr"
    result = runner.invoke(app, ["ingest", str(cruise), "--store", str(store)])
    assert result.exit_code == 0, result.output
    assert "9 ingested" in result.output
    result = runner.invoke(app, ["status", "--store", str(store), "--json"])
    facts = json.loads(result.output)
    assert facts["dives"][0]["points"] == 12000 and facts["dives"][0]["sections"] == 4
    table = runner.invoke(app, ["status", "--store", str(store)])
    assert table.exit_code == 0 and "D01" in table.output and "12,000" in table.output


def test_status_of_a_missing_store_is_a_clear_error(tmp_path):
    result = runner.invoke(app, ["status", "--store", str(tmp_path / "nothing")])
    assert result.exit_code == 2 and "not a crustflow store" in result.output


def _help(command: str) -> str:
    """``command --help`` with its lines joined: what a reader sees, whatever the terminal width."""
    result = runner.invoke(app, [command, "--help"])
    assert result.exit_code == 0
    return " ".join(word for word in result.output.split() if word != "│")


def test_every_option_has_help():
    import typer.main

    bare = [f"{name} {p.name}" for name, command in typer.main.get_command(app).commands.items()
            for p in command.params if not p.help]
    assert bare == []


def test_help_keeps_square_brackets():
    assert "with [pings.segy] in dive.toml" in _help("simulate")


def test_process_help_says_first_where_it_runs():
    text = _help("process")
    assert "on threads of this process by default" in text.split(". ")[0]
    assert "dask cluster" not in text.split(". ")[0].split("by default")[0]


def _processed_cruise(root):
    """A one-dive cruise ingested and processed with a synthetic model: (cruise folder, store path)."""
    from crustflow.products.summary import process_cruise
    from crustflow.stages.ingest import ingest
    from crustflow.store import CruiseStore
    from tests.builders import synthetic_model

    cruise = build_cruise(root / "in", cruise="ST01", dives=("ST01-D01",), seconds=60, points_per_tile=500,
                          ping_files=1)
    ingest(cruise, root / "s.zarr")
    store = CruiseStore(root / "s.zarr")
    synthetic_model(store.model_path("m1"), "m1")
    assert process_cruise(store, model="m1")["counts"]["failed"] == 0
    return cruise, root / "s.zarr"


def test_status_counts_the_sections_a_changed_constant_left_stale_as_the_summary_does(tmp_path):
    cruise, store = _processed_cruise(tmp_path)
    [dive] = json.loads(runner.invoke(app, ["status", "--store", str(store), "--json"]).output)["dives"]
    assert dive["stale_sections"] == 0 and all(c["stale"] == 0 for c in dive["stages"].values())
    summary = runner.invoke(app, ["summary", "--store", str(store)])
    assert summary.exit_code == 0 and "no crust ping to measure it on" in summary.output   # the cruise line
    toml = cruise / "cruise.toml"
    toml.write_text(toml.read_text() + "min_interface_snr = 5.0\n")        # an acoustic constant
    ingested = runner.invoke(app, ["ingest", str(cruise), "--store", str(store)])
    assert ingested.exit_code == 0 and "min_interface_snr: 6.0 -> 5.0" in ingested.output
    assert "`crustflow process` recomputes what reads them" in ingested.output
    result = runner.invoke(app, ["status", "--store", str(store), "--json"])
    [dive] = json.loads(result.output)["dives"]
    n = dive["sections"]
    assert result.exit_code == 0 and dive["stale_sections"] == n >= 1
    assert {stage: c["stale"] for stage, c in dive["stages"].items()} == {"visual": 0, "acoustic": n, "fusion": 0}
    summary = json.loads(runner.invoke(app, ["summary", "--store", str(store), "--json"]).output)
    stale = {m["section"] for m in summary["missing"] if m["what"] == "section stale"}
    assert len(stale) == dive["stale_sections"]                             # the one check, said by both
    table = runner.invoke(app, ["status", "--store", str(store)])
    assert f"{n} stale" in table.output and "run `crustflow process`" in " ".join(table.output.split())


def test_ingest_says_in_json_which_constants_changed(tmp_path):
    cruise = build_cruise(tmp_path / "in", seconds=60, points_per_tile=500, ping_files=1)
    store = str(tmp_path / "s.zarr")
    assert runner.invoke(app, ["ingest", str(cruise), "--store", store]).exit_code == 0
    toml = cruise / "cruise.toml"
    toml.write_text(toml.read_text() + "density_kg_m3 = 1950\n")
    [report] = json.loads(runner.invoke(app, ["ingest", str(cruise), "--store", store, "--json"]).output)
    assert report["constants_changed"] == {"density_kg_m3": [1920.0, 1950.0]}


def test_process_without_a_model_says_how_to_use_one_trained_elsewhere(tmp_path):
    cruise = build_cruise(tmp_path / "in", seconds=60, points_per_tile=500, ping_files=1)
    assert runner.invoke(app, ["ingest", str(cruise), "--store", str(tmp_path / "s.zarr")]).exit_code == 0
    result = runner.invoke(app, ["process", "--store", str(tmp_path / "s.zarr")])
    said = " ".join(result.output.split())
    assert result.exit_code == 3 and "no trained model; run `crustflow train` first" in said
    assert "or pass --model PATH to use a model trained elsewhere" in said


def test_the_cruise_line_says_how_many_crust_pings_the_thickness_stands_on():
    from crustflow.cli import cruise_line

    facts = {"area_m2": {"mean": 71.5}, "cover_pct": {"mean": 66.6}, "thickness_mm": {"mean": 80.3},
             "mass_t": {"value": 4.42, "uncertainty": 1.2},
             "pings": {"total": 9000, "on_crust": 6180, "with_thickness": 981, "unusable": 0}}
    assert cruise_line(facts) == ("cruise: 71.5 m2, cover 66.6 %, thickness 80.3 mm (measured on 981 of 6,180 crust "
                                  "pings, 16 %), 4.42 ± 1.20 t")
    assert "thickness – mm (no crust ping" in cruise_line({**facts, "thickness_mm": {"mean": None},
                                                           "pings": {"on_crust": 0, "with_thickness": 0}})


def test_the_summary_tables_say_an_unknown_value_as_a_dash_not_nan():
    from crustflow.cli import _pm, _share

    assert _pm(80.3, 4.9, 1) == "80.3 ± 4.9"
    assert _pm(None, float("nan"), 1) == "– ± –"
    assert _share(10.0, 27.2) == "± 2.72 (27.2 %)"
    assert _share(float("nan"), 27.2) == "± – (27.2 %)" and _share(None, None) == "± – (– %)"
