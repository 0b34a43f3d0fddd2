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
